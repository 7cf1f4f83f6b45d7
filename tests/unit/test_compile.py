"""fmus.compile's decisions that need no compiler: when it declines, what its cache key depends on."""

from __future__ import annotations

from pathlib import Path

from fmus import compile as fc
from fmus.build import FMUS


def test_the_switch_and_a_missing_compiler_are_reasons_not_to_compile(monkeypatch):
    monkeypatch.setenv(fc.NO_COMPILE, "1")
    assert fc.NO_COMPILE in fc.toolchain_problem()
    monkeypatch.setenv(fc.NO_COMPILE, "0")
    monkeypatch.setattr(fc.shutil, "which", lambda name: None)
    assert "no C compiler" in fc.toolchain_problem()


def test_nothing_is_compiled_when_the_toolchain_is_missing(monkeypatch, tmp_path):
    monkeypatch.setenv(fc.NO_COMPILE, "1")
    (tmp_path / "ifntsm_eso").mkdir()
    (tmp_path / "ifntsm_eso" / "observer.py").write_text("x = 1\n")
    assert fc.compile_core("eso", tmp_path / "ifntsm_eso") == []
    assert [p.name for p in (tmp_path / "ifntsm_eso").iterdir()] == ["observer.py"]


def test_the_cache_key_changes_with_the_source_the_package_and_the_declarations(tmp_path):
    pxd = tmp_path / "observer.pxd"
    pxd.write_text("cpdef f(double x)\n")
    src, other = b"def f(x): return x\n", b"def f(x): return -x\n"
    key = fc.module_key(b"tool", "ifntsm_eso", "observer.py", src, {"observer.pxd": pxd})
    assert key == fc.module_key(b"tool", "ifntsm_eso", "observer.py", src, {"observer.pxd": pxd})
    assert key != fc.module_key(b"tool", "ifntsm_eso", "observer.py", other, {"observer.pxd": pxd})
    assert key != fc.module_key(b"tool", "ifntsm_eso_fmi3", "observer.py", src, {"observer.pxd": pxd})
    assert key != fc.module_key(b"tool2", "ifntsm_eso", "observer.py", src, {"observer.pxd": pxd})
    pxd.write_text("cpdef f(x)\n")
    assert key != fc.module_key(b"tool", "ifntsm_eso", "observer.py", src, {"observer.pxd": pxd})


def test_every_compiled_module_is_one_the_fmu_carries():
    for name, spec in FMUS.items():
        carried = set(spec.modules) | set(spec.shared)
        assert set(fc.COMPILED[spec.folder]) <= carried, name
        for pxd in fc.declarations(spec.folder, sorted(carried)).values():
            assert Path(pxd).with_suffix(".py").is_file(), f"{pxd}: declares a module that does not exist"
