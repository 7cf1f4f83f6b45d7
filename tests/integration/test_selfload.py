"""The self-loading layout (``fmus/selfload.py``, ``fmus/shim/``): what the build puts where, the shim's exports,
byte-reproducible output. That the FMUs then run under ``env -i`` is ``test_c_host.py``'s part."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import fmus.selfload as selfload
from fmus.build import FMUS, build_fmus
from fmus.elfpatch import disable_pythonfmu_exit_hook

FMI2_FUNCTIONS = 34  # FMI 2.0: every function a co-simulation binary exports


def _entries(fmu: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as z:
        return {n: z.read(n) for n in z.namelist() if not n.endswith("/")}


def _config(entries: dict[str, bytes]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in entries[f"{selfload.ORIGINAL_DIR}/{selfload.CONFIG_NAME}"].decode().splitlines():
        key, sep, value = line.partition("=")
        if sep and not line.startswith("#"):
            out.setdefault(key, []).append(value)
    return out


@pytest.mark.parametrize("name", sorted(FMUS))
def test_layout_one_shim_where_hosts_look_and_the_patched_original_behind_it(name, build_fmu):
    ident = FMUS[name].model_identifier
    entries = _entries(build_fmu(name))
    top = sorted(n for n in entries if n.startswith("binaries/linux64/") and n.count("/") == 2)
    assert top == [f"binaries/linux64/{ident}.so"], "exactly one .so at binaries/linux64 (hosts expect one)"
    original = entries[selfload.original_name(ident)]
    assert disable_pythonfmu_exit_hook(original) == original, "pythonfmu's binary is there, exit hook disabled"
    assert entries[f"binaries/linux64/{ident}.so"] == selfload.compile_shim(2), "the shim, the same in every FMU"
    assert entries[f"{selfload.ORIGINAL_DIR}/{selfload.BOOTSTRAP_NAME}"] == selfload.BOOTSTRAP_SOURCE.read_bytes()
    assert f"binaries/win64/{ident}.dll" in entries, "win64 stays as pythonfmu made it"


@pytest.mark.parametrize("name", sorted(FMUS))
def test_config_records_the_build_python_and_what_the_model_imports(name, build_fmu):
    config = _config(_entries(build_fmu(name)))
    assert config["python"] == [f"{sys.version_info[0]}.{sys.version_info[1]}"]
    (lib,), (home,) = config["libpython"], config["home"]
    assert Path(lib).is_file() and Path(home, "lib", f"python{config['python'][0]}", "os.py").is_file()
    needs = set(filter(None, config["needs"][0].split(",")))
    assert needs == ({"numpy"} if name in ("plant", "sensors") else set()), needs
    for folder in config.get("site", []):
        assert any((Path(folder) / m).is_dir() for m in needs), f"{folder} holds none of {needs}"


def test_shim_exports_exactly_the_fmi2_functions(tmp_path):
    if shutil.which("nm") is None:
        pytest.skip("nm (binutils) not found")
    path = tmp_path / "shim.so"
    path.write_bytes(selfload.compile_shim(2))
    done = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True)
    names = sorted(line.split()[-1] for line in done.stdout.splitlines() if line.strip())
    assert len(names) == FMI2_FUNCTIONS and all(n.startswith("fmi2") for n in names), names
    assert "fmi2Instantiate" in names and "fmi2GetTypesPlatform" in names


def test_shim_compiles_to_the_same_bytes():
    cc = selfload.c_compiler()
    digest = "test"
    first = selfload._compile.__wrapped__(cc, 2, digest)
    assert selfload._compile.__wrapped__(cc, 2, digest) == first


def test_no_compiler_is_one_clear_error(monkeypatch):
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(selfload.SelfLoadError, match="no C compiler found .*apt install gcc"):
        selfload.c_compiler()


def test_make_self_loading_on_a_tree_is_idempotent(build_fmu, tmp_path):
    """Applied to an unpacked self-loading FMU again: same files, pythonfmu's binary not replaced by the shim."""
    ident = FMUS["eso"].model_identifier
    with zipfile.ZipFile(build_fmu("eso")) as z:
        z.extractall(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    written = selfload.make_self_loading(tmp_path, ident)
    assert {p.relative_to(tmp_path).as_posix() for p in written} >= {selfload.original_name(ident)}
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before


def test_a_tree_without_a_linux_binary_is_refused(tmp_path):
    (tmp_path / "resources").mkdir()
    (tmp_path / "resources" / "slavemodule.txt").write_text("model")
    with pytest.raises(selfload.SelfLoadError, match="no binaries/linux64/M.so"):
        selfload.make_self_loading(tmp_path, "M")


def test_build_is_byte_reproducible(build_fmu, tmp_path):
    """Building again (another process, another folder) gives the same bytes, shim included."""
    again = build_fmus(tmp_path, ["command"])["command"]
    assert again.read_bytes() == build_fmu("command").read_bytes()
