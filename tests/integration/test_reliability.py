"""Issue 8, what the other orchestrator tests leave out: a hung FMU (the step time limit), XML tricks in an .ssm
and through XInclude, archive limits from the CLI.

Faulty FMU modes used here (tests/testkit/fmus/cosimtest_faulty.py): 6 loops forever in Python code (the
watchdog can interrupt it), 7 blocks in one long system call as a hung native FMU would (nothing in the process
can; the watchdog ends the process).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator import CosimError, Simulation, SspError, ValidationError, load_ssp, read_results
from orchestrator import fmi as _fmi
from orchestrator.cli import main
from orchestrator.errors import StepTimeoutError

pytestmark = pytest.mark.usefixtures("private_tmp")

REPO = Path(__file__).resolve().parents[2]
HANG, BLOCK = 6, 7
WATCHDOG = "cosim-step-watchdog"


def hanging_ssp(tmp_path: Path, fmus, mode: int, t_fault: float = 0.5, delay: float = 0.0) -> Path:
    """signal -> faulty -> gain, 1 s in steps of 0.1 s; faulty hangs in the step from t_fault."""
    values = {"mode": ("Integer", mode), "t_fault": ("Real", t_fault), "delay": ("Real", delay)}
    root = k.system(
        "root",
        [
            k.component("signal", "Signal.fmu", [k.connector("y", "output")]),
            k.component(
                "faulty",
                "Faulty.fmu",
                [k.connector("u", "input"), k.connector("y", "output")],
                [k.inline_values(values)],
            ),
            k.component("gain", "Gain.fmu", [k.connector("u", "input"), k.connector("y", "output")]),
        ],
        [k.connection("signal.y", "faulty.u"), k.connection("faulty.y", "gain.u")],
    )
    return write(tmp_path, k.ssd(root, stop=1.0, step=0.1), fmus, ["signal", "faulty", "gain"], folder=f"hang{mode}")


def _watchdogs_gone(timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(t.name == WATCHDOG for t in threading.enumerate()):
            return True
        time.sleep(0.01)
    return False


# --------------------------------------------------------------------------------- step time limit


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_hung_python_fmu_is_stopped_and_the_run_fails_like_any_fault(tmp_path, test_fmus, algorithm):
    ssp = hanging_ssp(tmp_path, test_fmus, HANG)
    csv = tmp_path / "partial.csv"
    live_before = set(_fmi._LIVE)
    with load_ssp(ssp) as system:
        sim = Simulation(system)
        t0 = time.perf_counter()
        with pytest.raises(
            StepTimeoutError,
            match=r"^faulty: fmi2DoStep did not return within the step time limit of 0\.5 s at t=0\.5 s$",
        ) as info:
            sim.run(output=csv, step_timeout=0.5, algorithm=algorithm)
        elapsed = time.perf_counter() - t0
        assert sim._instances is None
        # every instance freed, except the interrupted one: it returned fmi2Fatal and is abandoned (docs)
        assert {_fmi._LIVE[e].name for e in set(_fmi._LIVE) - live_before} == {"faulty"}
        r = sim.run(params={"faulty.mode": 0}, step_timeout=0.5)  # the Simulation is still usable
        assert len(r) == 11
    err = info.value
    assert (err.component, err.call, err.status, err.limit) == ("faulty", "fmi2DoStep", "timeout", 0.5)
    assert err.time == pytest.approx(0.5, abs=1e-12)
    # fires after the limit, at most one poll (limit/10) plus scheduling later; the run (instantiation and
    # 5 steps) adds ~0.05 s; the bound leaves room for a loaded CI machine
    assert 0.5 <= elapsed < 2.0, elapsed
    on_disk = read_results(csv, partial=True)
    np.testing.assert_allclose(on_disk["time"], np.arange(6) * 0.1, atol=1e-12)
    assert np.array_equal(on_disk["faulty.y"], err.results["faulty.y"])
    assert _watchdogs_gone()


@pytest.mark.parametrize("t_slow", [0.3, 0.9])  # a middle step, the last step
def test_a_timeout_whose_exception_is_swallowed_still_stops_the_run(tmp_path, test_fmus, monkeypatch, t_slow):
    """The asynchronous exception can land in Python code called back from C (the FMU's logger), where ctypes
    swallows it; a step that then returns late must still end the run with the timeout (here: gain's doStep
    takes 0.6 s at t_slow and swallows everything, with a limit of 0.2 s)."""
    import orchestrator.plan as plan

    original = plan.Unit.__init__

    def slow_step(real, c, t, h, flag):
        end = time.monotonic() + (0.6 if abs(t.value - t_slow) < 1e-9 else 0.0)  # t: c_double
        while True:
            try:
                while time.monotonic() < end:
                    time.sleep(0.001)
                return real(c, t, h, flag)
            except BaseException:  # what a ctypes callback does to an exception: print and drop it
                pass

    def patched(self, name, inst, check_finite):
        original(self, name, inst, check_finite)
        if name == "gain":
            real = self.do_step
            self.do_step = lambda c, t, h, flag: slow_step(real, c, t, h, flag)

    monkeypatch.setattr(plan.Unit, "__init__", patched)
    with load_ssp(write(tmp_path, signal_gain_ssd(stop=1.0, step=0.1), test_fmus)) as system:
        sim = Simulation(system)
        with pytest.raises(StepTimeoutError, match=rf"^gain: fmi2DoStep did not return .* of 0\.2 s at t={t_slow} s$"):
            sim.run(step_timeout=0.2)
        assert sim._instances is None
    assert _watchdogs_gone()


def test_a_slow_fmu_that_keeps_stepping_is_not_stopped(tmp_path, test_fmus):
    # 20 ms per step, limit 0.3 s: the limit is per FMU step, not per run (the run takes 0.2 s in all)
    ssp = hanging_ssp(tmp_path, test_fmus, 0, delay=0.02)
    with load_ssp(ssp) as system, Simulation(system) as sim:
        r = sim.run(step_timeout=0.3)
    assert len(r) == 11 and np.all(np.isfinite(r["gain.y"]))
    assert _watchdogs_gone()


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), "soon"])
def test_the_step_timeout_must_be_a_positive_number(tmp_path, test_fmus, value):
    with load_ssp(write(tmp_path, signal_gain_ssd(), test_fmus)) as system, Simulation(system) as sim:
        with pytest.raises(CosimError, match=r"^step timeout .* s must be a positive number of seconds$"):
            sim.run(step_timeout=value)
    assert sim.info.steps == 0


def test_cli_step_timeout_on_a_hung_python_fmu(tmp_path, test_fmus, capsys):
    out = tmp_path / "hang.csv"
    code = main(["run", str(hanging_ssp(tmp_path, test_fmus, HANG)), "-o", str(out), "--step-timeout", "0.5"])
    assert code == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert err == [
        "error: faulty: fmi2DoStep did not return within the step time limit of 0.5 s at t=0.5 s "
        f"(results up to the failure in {out})"
    ]
    assert len(read_results(out, partial=True)) == 6


def test_cli_step_timeout_usage_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "x.ssp"), "--step-timeout", "soon"]) == 2
    assert "--step-timeout: 'soon' is not a number" in capsys.readouterr().err


def test_an_uninterruptible_fmu_ends_the_process_after_cleaning_up(tmp_path, test_fmus, private_tmp):
    """Mode 7 blocks in a system call: the watchdog keeps the results, removes the temp dir and exits 1."""
    ssp = k.zip_dir(hanging_ssp(tmp_path, test_fmus, BLOCK), tmp_path / "block.ssp")
    csv = tmp_path / "block.csv"
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp))
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "run", str(ssp), "-o", str(csv), "--step-timeout", "1"],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    elapsed = time.monotonic() - t0
    assert proc.returncode == 1, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert errors == [
        "error: faulty: fmi2DoStep did not return within the step time limit of 1 s at t=0.5 s; it cannot be "
        "interrupted (native code or a blocking call): ending the process without freeing the FMU instance; "
        f"results up to the failure in {csv}"
    ]
    assert "Traceback" not in proc.stderr
    r = read_results(csv, partial=True)  # flushed and complete up to the hung step
    np.testing.assert_allclose(r["time"], np.arange(6) * 0.1, atol=1e-12)
    assert list(private_tmp.iterdir()) == []  # the unpacked SSP and FMUs are gone although the FMU never returned
    # limit 1 s + one poll (0.1 s) + 2 s grace + interpreter start; the FMU itself would block for an hour
    assert elapsed < 30, elapsed


# ------------------------------------------------------------------------- models.ssp's own parameters


def test_a_parameter_the_fmu_itself_rejects_names_the_problem(tmp_path, build_fmu, private_tmp):
    """A value inside the declared min/max that the model still refuses (beta = 0: FMI's bounds are inclusive,
    the surface divides by beta): the controller checks it itself in exitInitializationMode and logs the reason
    before failing. (Values outside min/max are refused before the run: tests/fmu/test_declared_limits.py.)"""
    from fmus.build import FMUS

    folder = tmp_path / "models"
    shutil.copytree(REPO / "ssp", folder)
    for name in FMUS:
        shutil.copy2(build_fmu(name), folder / "resources")
    csv = tmp_path / "bad.csv"
    env = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp))
    argv = ["run", str(folder), "--param", "controller.beta=0", "--stop-time", "0.01", "-o", str(csv)]
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", *argv], env=env, cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.splitlines()
    why = "beta = 0 is not allowed: the surface divides by beta (eqs. 11-12)"
    # the FMU's own reason, not pythonfmu's generic "Fatal py exception encountered" line that follows it; said
    # once (the console drops the FMU's held message that the error line repeats); no row was written at t0
    assert lines == [
        "error: controller: fmi2ExitInitializationMode returned fatal at t=0 s: controller: invalid parameters: "
        f"{why}"
    ], lines
    assert list(private_tmp.iterdir()) == []


# ----------------------------------------------------------------------------------------- XML tricks


def test_ssm_with_a_doctype_is_refused(tmp_path, test_fmus):
    xxe = '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY s SYSTEM "file:///etc/passwd">]>\n'
    files = {
        "resources/factor.ssv": k.parameter_set({"gain_factor": ("Real", 2.0)}),
        "resources/map.ssm": k.parameter_mapping([("gain_factor", "k")]).replace(
            '<?xml version="1.0" encoding="UTF-8"?>\n', xxe
        ),
    }
    binds = [k.file_binding("resources/factor.ssv", mapping="resources/map.ssm")]
    ssp = write(tmp_path, signal_gain_ssd(gain_binds=binds), test_fmus, files=files)
    with pytest.raises(CosimError, match=r"resources/map\.ssm: document has a DOCTYPE declaration; refused"):
        load_ssp(ssp)


def test_xinclude_is_not_resolved(tmp_path, test_fmus):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT")
    include = f'<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="{secret.as_uri()}" parse="text"/>'
    text = signal_gain_ssd().replace("<ssd:Elements>", "<ssd:Elements>" + include, 1)
    with pytest.raises(ValidationError, match="is not valid against the SSP 1.0 schema") as info:
        load_ssp(write(tmp_path, text, test_fmus))
    assert "xi:include" in str(info.value) or "XInclude" in str(info.value)
    assert "TOP-SECRET-CONTENT" not in str(info.value)


# ------------------------------------------------------------------------------------------- archives


def test_cli_archive_size_limit(tmp_path, test_fmus, capsys):
    folder = write(tmp_path, signal_gain_ssd(), test_fmus)
    (folder / "resources" / "zeros.bin").write_bytes(bytes(3 * 2**20))
    ssp = k.zip_dir(folder, tmp_path / "big.ssp")
    assert main(["check", str(ssp), "--max-unpacked-mb", "2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert re.fullmatch(
        re.escape(f"error: {ssp}: would unpack to ")
        + r"\d\.\d MiB, over the limit of 2\.0 MiB; refused \(possible zip bomb; raise the limit if it is genuine\)",
        err[0],
    ), err


def test_missing_ssd_named_explicitly(tmp_path, test_fmus):
    with pytest.raises(SspError, match=r"no Variant\.ssd in the SSP"):
        load_ssp(write(tmp_path, signal_gain_ssd(), test_fmus), ssd="Variant.ssd")
