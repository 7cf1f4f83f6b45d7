"""Reliability, second round: an FMU that kills its process, signals during a step that never returns, torn and
shared results files (the supervisor, ``orchestrator.supervisor``; the status file, ``orchestrator.results``).

``cosim`` runs here as a separate process (``python -m orchestrator``, supervised as from a shell): the FMU's
crash must end the run's process, never the test's. Faulty FMU modes (tests/testkit/fmus/cosimtest_faulty.py):
7 blocks in a system call, 8 segfaults, 9 aborts, 10 calls ``os._exit(0)``, 11 sends itself SIGKILL.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import write

from orchestrator import IncompleteResultsError, read_results
from orchestrator.results import read_status

pytestmark = pytest.mark.usefixtures("private_tmp")

REPO = Path(__file__).resolve().parents[2]
BLOCK, SEGV, ABORT, EXIT, KILL = 7, 8, 9, 10, 11


def faulty_ssp(tmp_path: Path, fmus, mode: int, delay: float = 0.0, stop: float = 1.0) -> Path:
    """signal -> faulty, steps of 0.1 s; faulty fails in the step from t=0.5 s in the given mode."""
    values = {"mode": ("Integer", mode), "t_fault": ("Real", 0.5), "delay": ("Real", delay)}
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
        ],
        [k.connection("signal.y", "faulty.u")],
    )
    return write(tmp_path, k.ssd(root, stop=stop, step=0.1), fmus, ["signal", "faulty"], folder=f"faulty{mode}")


def cosim(private_tmp: Path, *args, env=None, **popen) -> subprocess.Popen:
    environment = dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp), **(env or {}))
    environment.pop("COSIM_NO_SUPERVISOR", None)
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator", *map(str, args)],
        env=environment,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(("error:", "interrupted:"))]


@pytest.mark.parametrize(
    ("mode", "how"),
    [
        (SEGV, "crashed (SIGSEGV)"),
        (ABORT, "crashed (SIGABRT)"),
        (EXIT, "exited (code 0) without finishing the run"),
        (KILL, "crashed (SIGKILL)"),
    ],  # fmt: skip
)
def test_an_fmu_that_ends_its_process_is_reported_and_never_passes_for_a_finished_run(
    tmp_path, test_fmus, private_tmp, mode, how
):
    csv = tmp_path / "crash.csv"
    # 0.2 s per step: the rows before the fault reach the disk (written at least every 0.4 s)
    proc = cosim(private_tmp, "run", faulty_ssp(tmp_path, test_fmus, mode, delay=0.2), "-o", csv)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    lines = error_lines(err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    m = re.fullmatch(
        re.escape(f"error: component 'faulty' {how} during the step from t=0.5 s; nothing was freed or finalized; ")
        + r"(\d) rows up to t=([0-9.]+) s kept in "
        + re.escape(str(csv)),
        lines[0],
    )
    assert m, lines[0]
    status = read_status(csv)
    assert status["status"] == "crashed" and "during the step from t=0.5 s" in status["message"]
    with pytest.raises(IncompleteResultsError, match=r"the run crashed"):
        read_results(csv)  # a crashed run's file is never taken for a complete one
    rows = read_results(csv, partial=True)
    assert 1 <= len(rows) == int(m.group(1)) <= 6
    np.testing.assert_allclose(rows["time"], np.arange(len(rows)) * 0.1, atol=1e-12)
    assert float(m.group(2)) == pytest.approx(rows["time"][-1])
    assert list(private_tmp.iterdir()) == []  # the parent removed the unpacked FMUs


def test_a_crash_in_cosim_simulate_names_the_fmu(tmp_path, test_fmus, private_tmp):
    csv = tmp_path / "sim.csv"
    args = ["simulate", test_fmus["faulty"], "--param", "mode=8", "--param", "t_fault=0.5", "--step", "0.1"]
    proc = cosim(private_tmp, *args, "-o", csv)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    (line,) = error_lines(err)
    assert line.startswith("error: component 'Faulty' crashed (SIGSEGV) during the step from t=0.5 s;"), line
    assert read_status(csv)["status"] == "crashed"
    assert list(private_tmp.iterdir()) == []


def test_sigterm_during_a_step_that_never_returns_ends_the_run_after_the_grace_period(tmp_path, test_fmus, private_tmp):
    """Mode 7 blocks in one system call from t=0.5 s: the child cannot stop on its own; the parent kills it
    after COSIM_STOP_GRACE (1 s here), closes the results as interrupted and exits 143."""
    csv = tmp_path / "hung.csv"
    proc = cosim(private_tmp, "run", faulty_ssp(tmp_path, test_fmus, BLOCK, delay=0.1), "-o", csv,
                 env={"COSIM_STOP_GRACE": "1"})  # fmt: skip
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (csv.exists() and csv.read_text().count("\n") >= 5):
        time.sleep(0.05)  # rows 0 .. 0.3 s on disk: the FMU is at or near its blocking step
    time.sleep(0.5)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 143, err
    (line,) = error_lines(err)
    assert line.startswith(
        "interrupted: interrupted by SIGTERM in the step from t=0.5 s; the run did not stop within 1 s and was "
        "ended (in component 'faulty'); "
    ), line
    assert line.endswith(f"kept in {csv}"), line
    assert 1.0 <= elapsed < 10.0, elapsed  # the grace period, then a kill; never the FMU's hour
    assert read_status(csv)["status"] == "interrupted"
    assert len(read_results(csv, partial=True)) >= 4
    assert list(private_tmp.iterdir()) == []


def test_a_second_signal_ends_the_run_at_once(tmp_path, test_fmus, private_tmp):
    csv = tmp_path / "hung2.csv"
    proc = cosim(private_tmp, "run", faulty_ssp(tmp_path, test_fmus, BLOCK, delay=0.1), "-o", csv,
                 env={"COSIM_STOP_GRACE": "60"})  # fmt: skip
    deadline = time.monotonic() + 60
    # 0.1 s of wall time per step: the 0.4 s flush puts rows 0 .. 0.3 s on disk before the step that blocks
    while time.monotonic() < deadline and not (csv.exists() and csv.read_text().count("\n") >= 5):
        time.sleep(0.05)
    time.sleep(0.6)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.monotonic() - t0 < 10
    assert error_lines(err)[0].startswith("interrupted: interrupted by SIGINT in the step from t=0.5 s")
    assert list(private_tmp.iterdir()) == []


def test_a_supervised_run_that_succeeds_is_complete(tmp_path, test_fmus, private_tmp):
    csv = tmp_path / "ok.csv"
    proc = cosim(private_tmp, "run", faulty_ssp(tmp_path, test_fmus, 0), "-o", csv)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert out.startswith("ok: 10 steps")
    assert read_status(csv)["status"] == "complete"
    assert len(read_results(csv)) == 11
    assert list(private_tmp.iterdir()) == []
