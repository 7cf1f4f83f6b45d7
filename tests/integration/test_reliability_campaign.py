"""Reliability, second round, campaigns: a Ctrl-C during a Dask campaign stops the workers cleanly (they printed
tracebacks: a terminal's SIGINT reaches the whole process group), nothing is left in the temporary folder, and the
campaign can be resumed."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from testkit.ctrlc import interrupt, start_cosim

from fmus.build import FMUS, pack_ssp

pytest.importorskip("distributed")
pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]


def test_ctrl_c_during_a_dask_campaign_stops_it_without_tracebacks(build_fmu, tmp_path, private_tmp):
    ssp = pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path / "models.ssp")
    out = tmp_path / "mc"
    # 400 runs: far more than the two that finish before the Ctrl-C, however fast the runs (a checkpointed 2 s run
    # of compiled FMUs takes well under 0.1 s, so 40 could all finish first)
    args = ["montecarlo", ssp, "--samples", "400", "--seed", "7", "-o", out, "-q", "--no-plots",
            "--uniform", "plant.k_I=-0.3,0.3", "--stop-time", "2", "--scheduler", "local", "--jobs", "2"]  # fmt: skip
    proc = start_cosim(args, REPO, dict(PYTHONPATH=str(REPO), TMPDIR=str(private_tmp)))
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (journal.is_file() and journal.read_text().count("\n") >= 2):
        time.sleep(0.1)
    err = interrupt(proc)  # what a Ctrl-C at the terminal does: every process of the group
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "continue with --resume" in err
    time.sleep(0.5)  # the workers' processes end after the client
    assert list(private_tmp.iterdir()) == []
