"""``cosim export DIR``: the four FMUs, models.ssp, requirements.txt and README.txt for other tools."""

from __future__ import annotations

import os
import platform
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from packaging.requirements import Requirement

import fmus.export as export
from fmus.build import FMUS
from orchestrator import load_ssp
from orchestrator.cli import main

FILES = {f"{spec.model_identifier}.fmu" for spec in FMUS.values()} | {"models.ssp", "requirements.txt", "README.txt"}


@pytest.fixture(scope="module")
def built(build_fmu) -> Path:
    """The folder holding the four FMUs built for this test session."""
    paths = {build_fmu(name) for name in FMUS}
    (folder,) = {p.parent for p in paths}
    return folder


def _requirements(path: Path) -> list[Requirement]:
    lines = [line.split("#")[0].strip() for line in path.read_text().splitlines()]
    return [Requirement(line) for line in lines if line]


def test_export_writes_the_fmus_the_ssp_and_what_they_need(built, tmp_path, capsys):
    out = tmp_path / "dist" / "fmus"  # created, parents too
    assert main(["export", str(out), "--fmus", str(built)]) == 0
    assert f"ok: exported 5 FMUs, models.ssp, requirements.txt and README.txt to {out}" in capsys.readouterr().out
    assert {p.name for p in out.iterdir()} == FILES
    for spec in FMUS.values():
        fmu = out / f"{spec.model_identifier}.fmu"
        assert fmu.read_bytes() == (built / fmu.name).read_bytes()
        assert validate_fmu(str(fmu)) == [], fmu.name
    with zipfile.ZipFile(out / "models.ssp") as zf:
        names = set(zf.namelist())
        assert {"SystemStructure.ssd", "resources/scenario.ssv", "resources/aircraft.ssv"} <= names
        for spec in FMUS.values():
            assert (
                zf.read(f"resources/{spec.model_identifier}.fmu") == (out / f"{spec.model_identifier}.fmu").read_bytes()
            )
    with load_ssp(out / "models.ssp") as system:  # the exported SSP loads and wires all four FMUs
        assert sorted(c.name for c in system.components) == sorted(FMUS)
        assert len(system.links) == 42


def test_requirements_name_numpy_in_a_range_holding_the_installed_version(built, tmp_path):
    out = tmp_path / "out"
    assert main(["export", str(out), "--fmus", str(built), "-q"]) == 0
    text = (out / "requirements.txt").read_text()
    reqs = _requirements(out / "requirements.txt")
    # only the plant imports something outside the standard library (numpy); pythonfmu is bundled in each FMU
    assert [r.name for r in reqs] == ["numpy"]
    assert np.__version__ in reqs[0].specifier
    assert reqs[0].specifier.contains("3.0") is False  # an upper bound: the next major is not promised
    assert f"tested with numpy {np.__version__}" in text
    assert "needed by BwbAircraft" in text
    assert platform.python_version() in text  # the Python the FMUs were exported (here: built) with
    # what the FMUs need, as measured (docs/other-tools.md): any patch release of that major.minor, no exact pin
    version = f"{sys.version_info[0]}.{sys.version_info[1]}"
    assert f"any CPython {version} (every {version}.x patch release)" in text
    assert "must embed this Python version" not in text


def test_readme_lists_every_file_and_the_host_recipe(built, tmp_path):
    out = tmp_path / "out"
    assert main(["export", str(out), "--fmus", str(built), "-q"]) == 0
    readme = (out / "README.txt").read_text()
    for name in FILES - {"README.txt"}:
        assert name in readme
    for needed in ("libpython3.11", "COSIM_LIBPYTHON", "env -i", "file:///", "loggingOn", "docs/other-tools.md"):
        assert needed in readme
    assert "LD_PRELOAD=/path" not in readme, "the self-loading FMUs need no preloaded libpython"


def test_runtime_imports_follow_the_code_bundled_in_each_fmu(built):
    found = {
        name: export.third_party(export.runtime_imports(built / f"{s.model_identifier}.fmu"))
        for name, s in FMUS.items()
    }
    assert found == {"plant": {"numpy"}, "controller": set(), "eso": set(), "command": set(), "sensors": {"numpy"}}


def _fake_fmu(path: Path, files: dict[str, str]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("resources/slavemodule.txt", "slave")
        for name, text in files.items():
            zf.writestr(f"resources/{name}", text)
    return path


def test_runtime_imports_see_lazy_relative_and_transitive_imports(tmp_path):
    fmu = _fake_fmu(
        tmp_path / "Fake.fmu",
        {
            "slave.py": "from __future__ import annotations\nfrom core import model\nimport json\n",
            "core/__init__.py": "",
            "core/model.py": "from . import helpers\nfrom .sub.deep import x\n",
            "core/helpers.py": "def f():\n    import scipy.linalg\n    return scipy\n",
            "core/sub/__init__.py": "",
            "core/sub/deep.py": "import pandas as pd\nx = 1\n",
            "unused.py": "import torch\n",  # bundled but never imported: not a runtime need
        },
    )
    assert export.runtime_imports(fmu) == {"json", "scipy", "pandas"}
    assert export.third_party({"json", "scipy", "pandas", "math"}) == {"scipy", "pandas"}


def _copy_built(built: Path, dest: Path) -> Path:
    dest.mkdir()
    for spec in FMUS.values():
        (dest / f"{spec.model_identifier}.fmu").write_bytes((built / f"{spec.model_identifier}.fmu").read_bytes())
    return dest


def test_a_missing_or_older_fmu_is_stale(built, tmp_path):
    build_dir = _copy_built(built, tmp_path / "b")  # copies are newer than every source
    assert export.stale_fmus(build_dir) == []
    old = min(p.stat().st_mtime for p in export.fmu_sources(FMUS["eso"])) - 10
    os.utime(build_dir / "NonlinearEso.fmu", (old, old))
    (build_dir / "AttitudeCommand.fmu").unlink()
    assert export.stale_fmus(build_dir) == ["eso", "command"]


def test_default_source_rebuilds_only_stale_fmus(built, tmp_path, monkeypatch):
    build_dir = _copy_built(built, tmp_path / "b")
    old = min(p.stat().st_mtime for p in export.fmu_sources(FMUS["plant"])) - 10
    os.utime(build_dir / "BwbAircraft.fmu", (old, old))
    calls = []

    def fake_build(dest, names):
        calls.append((Path(dest), list(names)))
        for n in names:  # "rebuild": make the FMU fresh again
            os.utime(Path(dest) / f"{FMUS[n].model_identifier}.fmu")

    monkeypatch.setattr(export, "build_fmus", fake_build)
    messages = []
    fmus, rebuilt = export.locate_fmus(None, False, messages.append, build_dir=build_dir)
    assert rebuilt and calls == [(build_dir, ["plant"])] and messages == [f"building plant into {build_dir}"]
    assert set(fmus) == set(FMUS)
    calls.clear()
    assert export.locate_fmus(None, False, messages.append, build_dir=build_dir)[1] is False and calls == []
    assert export.locate_fmus(None, True, messages.append, build_dir=build_dir)[1] is True
    assert calls == [(build_dir, list(FMUS))]


def test_missing_fmus_folder_is_one_error_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["export", str(tmp_path / "out"), "--fmus", str(empty)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"error: {empty}: missing BwbAircraft.fmu, IfntsmController.fmu")
    assert "python -m fmus.build" in err[-1]
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_destination_that_is_a_file_is_refused(built, tmp_path, capsys):
    target = tmp_path / "file.txt"
    target.write_text("x")
    assert main(["export", str(target), "--fmus", str(built)]) == 1
    assert "exists and is not a directory" in capsys.readouterr().err


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["export"]) == 2
    assert main(["export", str(tmp_path), "--fmus", str(tmp_path), "--rebuild"]) == 2
    capsys.readouterr()
    assert main(["export", "--help"]) == 0
    assert "example:" in capsys.readouterr().out
