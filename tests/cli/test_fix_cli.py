"""``cosim fmu fix``: a user's PID FMU built with stock pythonfmu 0.7 (``tests/testkit/fmus/user_pid.py``) gets
what ``cosim build`` gives the project's FMUs, and runs as before in fmpy (the C host runs it under ``env -i``
in ``tests/integration/test_c_host.py``)."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

import fmus.runtime
from fmus.elfpatch import disable_pythonfmu_exit_hook
from orchestrator.cli import main

STEPS, H = 300, 1e-2


def _names(fmu: Path) -> list[str]:
    with zipfile.ZipFile(fmu) as z:
        return z.namelist()


def _read(fmu: Path, name: str) -> bytes:
    with zipfile.ZipFile(fmu) as z:
        return z.read(name)


def _run_fmpy(fmu: Path, tmp: Path) -> np.ndarray:
    """u, integral, n_steps of 300 steps with a set point step at 0.5 s (r) and y held at 0.2."""
    md = read_model_description(str(fmu), validate=False)  # the stock FMU does not validate
    folder = extract(str(fmu), unzipdir=str(tmp))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["y"]], [0.2])
    slave.exitInitializationMode()
    rows = []
    for k in range(STEPS):
        slave.setReal([vr["r"]], [1.0 if k * H >= 0.5 else 0.0])
        slave.doStep(k * H, H)
        rows.append([*slave.getReal([vr["u"], vr["integral"]]), *slave.getInteger([vr["n_steps"]])])
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


@pytest.fixture
def stock_copy(stock_user_fmu, tmp_path) -> Path:
    return Path(shutil.copy(stock_user_fmu, tmp_path / stock_user_fmu.name))


def test_stock_fmu_has_the_flaws_fix_is_for(stock_user_fmu):
    """The test FMU really is a stock one: fmpy validate complains, the binary needs the host's libpython."""
    problems = validate_fmu(str(stock_user_fmu))
    assert len(problems) == 3 and "InitialUnknowns" in problems[-1], problems
    assert "binaries/linux64/pythonfmu/UserPid.so" not in _names(stock_user_fmu)
    binary = _read(stock_user_fmu, "binaries/linux64/UserPid.so")
    assert disable_pythonfmu_exit_hook(binary) != binary, "stock pythonfmu 0.7.0's exit hook is expected"


def test_fix_reports_what_it_fixed_and_what_it_could_not(stock_copy, tmp_path, capsys):
    out = tmp_path / "fixed" / "UserPid.fmu"
    assert main(["fmu", "fix", str(stock_copy), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    fixed = [x for x in lines if x.startswith("fixed: ")]
    not_fixed = [x for x in lines if x.startswith("not fixed: ")]
    for expected in ("'discrete'", "InitialUnknowns", "exit hook", "self-loading", "needsExecutionTool"):
        assert any(expected in x for x in fixed), f"no fix mentions {expected}: {fixed}"
    for expected in ("unit", "dependencies", "description"):
        assert any(expected in x for x in not_fixed), f"nothing reported about {expected}: {not_fixed}"
    assert lines[-1].startswith(f"ok: wrote {out}")
    assert validate_fmu(str(out)) == [], "the fixed FMU must be fmpy validate clean"


def test_fixed_fmu_is_self_loading_and_patched(fixed_user_fmu, stock_user_fmu):
    names = _names(fixed_user_fmu)
    linux = [n for n in names if n.startswith("binaries/linux64/") and n.count("/") == 2]
    assert linux == ["binaries/linux64/UserPid.so"], "exactly one .so where hosts look"
    original = _read(fixed_user_fmu, "binaries/linux64/pythonfmu/UserPid.so")
    assert disable_pythonfmu_exit_hook(original) == original, "the moved binary must be patched already"
    assert len(original) == len(_read(stock_user_fmu, "binaries/linux64/UserPid.so"))
    config = _read(fixed_user_fmu, "binaries/linux64/pythonfmu/selfload.cfg").decode()
    assert "needs=numpy" in config.splitlines() and "python=3.11" in config.splitlines()
    md_stock, md_fixed = (read_model_description(str(f), validate=False) for f in (stock_user_fmu, fixed_user_fmu))
    assert md_fixed.guid == md_stock.guid, "the model is the same: the guid stays"


def test_fix_is_idempotent_and_reproducible(fixed_user_fmu, stock_copy, tmp_path):
    again = tmp_path / "again.fmu"
    assert main(["fmu", "fix", str(fixed_user_fmu), "-o", str(again), "-q"]) == 0
    assert again.read_bytes() == fixed_user_fmu.read_bytes(), "fixing a fixed FMU must change nothing"
    assert main(["fmu", "fix", str(stock_copy), "-q"]) == 0  # in place, the default
    assert stock_copy.read_bytes() == fixed_user_fmu.read_bytes(), "the same input gives the same bytes"


def test_fixed_fmu_gives_the_stock_results_in_fmpy(stock_user_fmu, fixed_user_fmu, tmp_path):
    """Same model code, same pythonfmu binary behind the shim: bit-identical (u saturates at u_max = 10)."""
    stock = _run_fmpy(stock_user_fmu, tmp_path / "stock")
    fixed = _run_fmpy(fixed_user_fmu, tmp_path / "fixed")
    assert np.ptp(stock[:, 0]) > 1.0 and stock[:, 2][-1] == STEPS
    np.testing.assert_array_equal(fixed, stock)


def test_self_contained_calls_the_runtime_builder(stock_copy, tmp_path, monkeypatch):
    calls = []

    def fake(tree: Path, needs_numpy=None):
        calls.append((tree, needs_numpy))
        (tree / "binaries" / "linux64" / "python").mkdir()
        (tree / "binaries" / "linux64" / "python" / "marker").write_text("carried")

    monkeypatch.setattr(fmus.runtime, "make_self_contained", fake, raising=False)
    out = tmp_path / "contained.fmu"
    assert main(["fmu", "fix", str(stock_copy), "-o", str(out), "--self-contained", "-q"]) == 0
    assert len(calls) == 1 and calls[0][1] is True, "the model imports numpy"
    assert _read(out, "binaries/linux64/python/marker") == b"carried"


def test_self_contained_without_the_runtime_builder_is_one_error_line(stock_copy, tmp_path, monkeypatch, capsys):
    monkeypatch.delattr(fmus.runtime, "make_self_contained", raising=False)
    assert main(["fmu", "fix", str(stock_copy), "-o", str(tmp_path / "x.fmu"), "--self-contained"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--self-contained" in err[0] and "make_self_contained" in err[0], err


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "no such file"),
        (b"not a zip", "not a zip archive"),
        ({"modelDescription.xml": '<fmiModelDescription fmiVersion="3.0"/>'}, "handles FMI 2.0"),
        (
            {"modelDescription.xml": '<fmiModelDescription fmiVersion="2.0"><CoSimulation modelIdentifier="M"/>'
             "</fmiModelDescription>"},
            "not made by pythonfmu",
        ),
        ({"modelDescription.xml": "<fmiModelDescription"}, "not well-formed"),
        ({"../evil.txt": "x", "modelDescription.xml": "<a/>"}, "not a relative path"),
    ],
)  # fmt: skip
def test_files_that_are_not_fixable_give_one_error_line(content, message, tmp_path, capsys):
    path = tmp_path / "In.fmu"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, dict):
        with zipfile.ZipFile(path, "w") as z:
            for name, text in content.items():
                z.writestr(name, text)
    assert main(["fmu", "fix", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err


def test_usage_errors_exit_2(capsys):
    assert main(["fmu", "fix"]) == 2
    assert main(["fmu"]) == 2
