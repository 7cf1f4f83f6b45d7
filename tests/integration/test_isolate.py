"""``cosim run --isolate`` (``orchestrator.isolate``): each FMU instance in a process of its own.

The runs here are in the test's own process (``main(argv)``, not supervised): an FMU that segfaults, aborts,
exits or is killed under ``--isolate`` ends only its own process, so the test process going on is part of what
is tested. The closed loop of ``models.ssp`` gives the same CSV, byte for byte, with and without isolation.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import write

from fmus.build import FMUS, pack_ssp
from orchestrator import CosimError, read_results
from orchestrator.cli import main
from orchestrator.errors import IncompleteResultsError
from orchestrator.results import ResultWriter, close_inherited_files, read_status

pytestmark = pytest.mark.usefixtures("private_tmp")

BLOCK, SEGV, ABORT, EXIT, KILL = 7, 8, 9, 10, 11


def faulty_ssp(tmp_path, fmus, mode: int):
    """signal -> faulty, steps of 0.1 s to 1 s; faulty fails in the step from t=0.5 s in the given mode."""
    values = {"mode": ("Integer", mode), "t_fault": ("Real", 0.5)}
    faulty = k.component(
        "faulty", "Faulty.fmu", [k.connector("u", "input"), k.connector("y", "output")], [k.inline_values(values)]
    )
    root = k.system(
        "root",
        [k.component("signal", "Signal.fmu", [k.connector("y", "output")]), faulty],
        [k.connection("signal.y", "faulty.u")],
    )
    return write(tmp_path, k.ssd(root, stop=1.0, step=0.1), fmus, ["signal", "faulty"], folder=f"faulty{mode}")


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("error:")]


@pytest.mark.parametrize(
    ("mode", "how"),
    [(SEGV, "crashed (SIGSEGV)"), (ABORT, "crashed (SIGABRT)"), (EXIT, "exited (code 0)"), (KILL, "crashed (SIGKILL)")],
)
def test_a_crashing_fmu_ends_only_its_own_process(tmp_path, test_fmus, private_tmp, capsys, mode, how):
    csv = tmp_path / "r.csv"
    code = main(["run", str(faulty_ssp(tmp_path, test_fmus, mode)), "--isolate", "-o", str(csv)])
    err = capsys.readouterr().err
    assert code == 1, err
    (line,) = _errors(err)
    assert line.startswith(
        f"error: component 'faulty' {how} during the step from t=0.5 s (in its own process: the master and the "
        "other FMUs were not affected)"
    ), line
    assert "Traceback" not in err
    # the master lived on: every row up to the failed step is on disk, the file closed as failed (not crashed)
    status = read_status(csv)
    assert status["status"] == "failed" and f"component 'faulty' {how} during the step" in status["message"]
    with pytest.raises(IncompleteResultsError):
        read_results(csv)
    rows = read_results(csv, partial=True)
    np.testing.assert_allclose(rows["time"], np.arange(6) * 0.1, atol=1e-12)
    assert list(private_tmp.iterdir()) == []  # the workspace removed by the master


def test_a_hung_fmu_is_killed_and_the_master_goes_on(tmp_path, test_fmus, private_tmp, capsys):
    """Blocked in a system call, nothing in its process can reach it; the isolated master times the step out,
    kills the FMU's process and closes the run as after any failure (without isolation it must end itself)."""
    csv = tmp_path / "r.csv"
    t0 = time.monotonic()
    argv = ["run", str(faulty_ssp(tmp_path, test_fmus, BLOCK)), "--isolate", "--step-timeout", "0.5", "-o", str(csv)]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1 and time.monotonic() - t0 < 30, err
    (line,) = _errors(err)
    assert "faulty" in line and "0.5 s" in line and "t=0.5 s" in line, line
    assert read_status(csv)["status"] == "failed"
    assert len(read_results(csv, partial=True)) == 6
    assert list(private_tmp.iterdir()) == []


@pytest.fixture(scope="module")
def models_ssp(build_fmu, tmp_path_factory):
    return pack_ssp({name: build_fmu(name) for name in FMUS}, tmp_path_factory.mktemp("iso") / "models.ssp")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_closed_loop_gives_the_same_bytes_isolated(models_ssp, tmp_path, capsys, algorithm):
    out = {}
    for isolate in (False, True):
        csv = tmp_path / f"{isolate}.csv"
        argv = ["run", str(models_ssp), "--stop-time", "0.25", "--algorithm", algorithm, "-q", "-o", str(csv)]
        assert main(argv + (["--isolate"] if isolate else [])) == 0, capsys.readouterr().err
        out[isolate] = csv.read_bytes()
    assert out[True] == out[False] and out[True].count(b"\n") == 252


def test_an_fmu_process_holds_no_copy_of_the_results_file(tmp_path):
    """The forked child closes its copy of the master's open CSV; the master's lock and writes are unaffected."""
    csv = tmp_path / "r.csv"
    w = ResultWriter(["x"], ["Real"], 0, csv, keep=False)
    fd = w._file.fd
    pid = os.fork()
    if pid == 0:
        close_inherited_files()
        try:
            os.fstat(fd)
            os._exit(3)  # still open here
        except OSError:
            os._exit(0)
    assert os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0
    w.append(np.array([0.0, 1.5]))
    with pytest.raises(CosimError, match="another run"):
        ResultWriter(["x"], ["Real"], 0, csv, keep=False)  # the lock is the master's still
    w.close()
    assert read_results(csv)["x"].tolist() == [1.5]
