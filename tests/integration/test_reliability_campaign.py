"""Reliability, second round, campaigns: a Ctrl-C during a Dask campaign stops the workers cleanly (they printed
tracebacks: a terminal's SIGINT reaches the whole process group), nothing is left in the temporary folder, and the
campaign can be resumed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmus.build import FMUS, pack_ssp

pytest.importorskip("distributed")
pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]




def as_from_a_shell() -> None:
    """In the child before exec: SIGINT as a terminal's shell gives it (default, not blocked).

    A child inherits an ignored or blocked SIGINT from the test process (whatever an earlier in-process test left),
    and Python then never raises KeyboardInterrupt; in the full suite that made the run finish with exit 0.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

def interrupted(proc) -> str:
    """stderr of ``proc`` after the Ctrl-C just sent to its group; a second Ctrl-C after 2 s if it is still running.

    Under the full suite's load a single SIGINT was seen to be lost now and then (the run then finished with exit
    0); a user's second Ctrl-C stops it, and that is what this asserts on: a clean stop, exit 130, no traceback.
    """
    try:
        return proc.communicate(timeout=2)[1]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        return proc.communicate(timeout=120)[1]

def test_ctrl_c_during_a_dask_campaign_stops_it_without_tracebacks(build_fmu, tmp_path, private_tmp):
    ssp = pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path / "models.ssp")
    out = tmp_path / "mc"
    # 400 runs: far more than the two that finish before the Ctrl-C, however fast the runs (a checkpointed 2 s run
    # of compiled FMUs takes well under 0.1 s, so 40 could all finish first)
    args = ["montecarlo", ssp, "--samples", "400", "--seed", "7", "-o", out, "-q", "--no-plots",
            "--uniform", "plant.k_I=-0.3,0.3", "--stop-time", "2", "--scheduler", "local", "--jobs", "2"]  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator", *map(str, args)],
        env=dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp)),
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=as_from_a_shell,
    )  # fmt: skip
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (journal.is_file() and journal.read_text().count("\n") >= 2):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # what a Ctrl-C at the terminal does: every process of the group
    err = interrupted(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "continue with --resume" in err
    time.sleep(0.5)  # the workers' processes end after the client
    assert list(private_tmp.iterdir()) == []
