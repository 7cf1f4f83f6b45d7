"""Executor sessions (``with executor:``): the worker processes outlive each ``map`` of the same configuration.

The worst-case search runs in one session: its journal holds, bit for bit, the values the same search gives with
a fresh pair of workers per generation, while two worker processes serve every generation. On the tiny
signal -> gain SSP: a worker killed while idle between two batches is replaced without losing a run, a ``map``
stopped early or another configuration starts fresh workers, a ``map`` inside another one gets workers of its own,
a worker that cannot load stops only that ``map``, a plain ``map`` still stops its own, a Ctrl-C stops the search
cleanly and it resumes, and closing a session leaves nothing in the temporary folder. (The Dask session:
``test_worstcase_dask.py``.)
"""

from __future__ import annotations

import json
import os
import signal
import time
from dataclasses import replace
from pathlib import Path

import pytest
from testkit.ctrlc import interrupt, start_cosim
from testkit.fixtures import signal_gain_ssd, write

from campaigns.errors import CampaignError
from campaigns.executor import LocalExecutor
from campaigns.worker import RunTask, WorkerConfig
from fmus.build import FMUS, pack_ssp
from orchestrator.cli import main
from studies.worstcase import Bound, SearchOptions, SearchSpec, de_plan, run_worstcase

SHORT = (  # 3 s runs: the pulses 0.5-2.5 s, the uncertainty from 1.5 s (the checkpoint at 1.499 s)
    ("command.phi_t_on", "0.5"),
    ("command.phi_t_off", "2.5"),
    ("command.theta_t_on", "0.5"),
    ("command.theta_t_off", "2.5"),
    ("plant.t_uncertainty", "1.5"),
)
SEARCH = SearchSpec(
    "peak_err_unc_deg",
    (Bound("plant.k_I", -0.3, 0.3), Bound("plant.k_C", -0.3, 0.3)),
    evaluations=12,  # de_plan(12, 2): 6 members, 2 generations; with the 4 corners, 3 batches
    seed=4,
    corners=True,
    params=(*SHORT, ("controller.law", "2")),
    stop_time=3.0,
    metrics="paper",
)
REPO = Path(__file__).resolve().parents[2]


def journal(folder) -> list[dict]:
    with open(folder / "journal.jsonl") as f:
        return [json.loads(line) for line in f if line.strip()]


def exact(records: list[dict]) -> dict[int, tuple]:
    """Point, status and value of each evaluation, floats as hex: equal only when bit-identical."""
    hexed = {}
    for r in records:
        value = None if r["value"] is None else float(r["value"]).hex()
        hexed[r["run_id"]] = (tuple(float(v).hex() for v in r["x"].values()), r["status"], value)
    return hexed


@pytest.fixture(scope="module")
def loop_ssp(build_fmu, tmp_path_factory):
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("session") / "models.ssp")


def test_a_search_in_one_session_journals_the_values_of_fresh_workers_per_generation(loop_ssp, tmp_path):
    batches: list[int] = []
    real_map = LocalExecutor.map

    def counted(self, config, tasks):
        batches.append(len(tasks))
        yield from real_map(self, config, tasks)

    options = SearchOptions(jobs=2)  # the default: from the shared-prefix checkpoint
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(LocalExecutor, "map", counted)
        session = run_worstcase(loop_ssp, SEARCH, tmp_path / "session", options)
        mp.setattr(LocalExecutor, "open", lambda self: self)  # no session: every map starts and stops its workers
        fresh = run_worstcase(loop_ssp, SEARCH, tmp_path / "fresh", options)
    popsize, maxiter = de_plan(SEARCH.evaluations, 2)
    assert batches == [4, *[popsize * 2] * (maxiter + 1)] * 2 == [4, 6, 6, 4, 6, 6]
    assert session.checkpoint.startswith("checkpoint at 1.499 s") and session.failed == 0
    a, b = journal(tmp_path / "session"), journal(tmp_path / "fresh")
    assert len(a) == len(b) == 16 and exact(a) == exact(b)
    assert (session.worst_index, session.worst_x) == (fresh.worst_index, fresh.worst_x)
    assert session.worst_value.hex() == fresh.worst_value.hex()
    assert len({r["worker"] for r in a}) == 2  # the same two processes for the corners and both generations
    assert len({r["worker"] for r in b}) > 2  # without the session: a new pair per batch


# ------------------------------------------------------------------------------ the session on a tiny SSP


@pytest.fixture(scope="module")
def tiny(test_fmus, tmp_path_factory) -> WorkerConfig:
    ssp = write(tmp_path_factory.mktemp("tiny"), signal_gain_ssd(), test_fmus, names=("signal", "gain"))
    return WorkerConfig(ssp=str(ssp), digest="", envelope_interval=None, metrics="generic")


def gain(i: int) -> float:
    return 0.5 + 0.25 * i  # within the test FMU's declared maximum 10


def batch(start: int, n: int) -> list[RunTask]:
    return [RunTask(i, {"gain.k": gain(i)}) for i in range(start, start + n)]


def by_id(results) -> dict[int, dict]:
    return {r["run_id"]: r for r in results}


def workers(results: dict[int, dict]) -> set[str]:
    return {r["worker"] for r in results.values()}


def pid(worker: str) -> int:
    return int(worker.rpartition(":")[2])


def test_a_worker_killed_between_batches_is_replaced_and_no_run_is_lost(tiny, private_tmp):
    with LocalExecutor(2) as ex:
        first = by_id(ex.map(tiny, batch(0, 4)))
        assert all(r["status"] == "ok" for r in first.values())
        victim = min(workers(first))
        os.kill(pid(victim), signal.SIGKILL)  # idle: it holds no run
        time.sleep(0.2)
        later = [by_id(ex.map(tiny, batch(start, 4))) for start in (4, 8, 12)]
    for res in later:
        assert sorted(res) == sorted({r.run_id for r in batch(min(res), 4)})
        assert [r["status"] for r in res.values()] == ["ok"] * 4  # no run given to the dead worker
        for i, r in res.items():  # y = k (a + b t) at t = 1 s with a = 0, b = 1: gain.y = k
            assert abs(r["metrics"]["gain_y_final"] - gain(i)) <= 1e-12
    served = set().union(*map(workers, later))
    assert victim not in served and len(served) <= 2  # its replacement and the other one, for all three maps


def test_a_map_stopped_early_or_another_configuration_starts_fresh_workers(tiny, private_tmp):
    with LocalExecutor(2) as ex:
        results = ex.map(tiny, batch(0, 6))
        first = next(results)
        results.close()  # its consumer stops: the busy workers' answers would come to nobody
        again = [by_id(ex.map(tiny, batch(start, 2))) for start in (6, 8, 10)]
        assert all(r["status"] == "ok" for res in again for r in res.values())
        kept = set().union(*map(workers, again))
        assert first["worker"] not in kept and len(kept) <= 2  # fresh ones, then kept across the three maps
        other = by_id(ex.map(replace(tiny, stop_time=0.5), batch(12, 2)))
    assert not kept & workers(other)
    assert abs(other[12]["metrics"]["signal_y_final"] - 0.5) <= 1e-12  # y = t, stopped at 0.5 s


def test_a_map_inside_another_gets_workers_of_its_own(tiny, private_tmp):
    with LocalExecutor(1) as ex:
        outer, inner = {}, {}
        for r in ex.map(tiny, batch(0, 2)):
            outer[r["run_id"]] = r
            if not inner:
                inner = by_id(ex.map(tiny, batch(2, 2)))
        after = by_id(ex.map(tiny, batch(4, 1)))
    assert sorted(outer) == [0, 1] and sorted(inner) == [2, 3]
    assert all(r["status"] == "ok" for res in (outer, inner, after) for r in res.values())
    assert workers(outer) == workers(after) and not workers(inner) & workers(outer)


def test_a_worker_that_cannot_load_stops_the_map_and_the_session_goes_on(tiny, private_tmp):
    with LocalExecutor(2) as ex:
        with pytest.raises(CampaignError, match=r"^a worker could not load the SSP: .*nosuch"):
            list(ex.map(replace(tiny, metrics="nosuch_module:PLUGIN"), batch(0, 2)))
        res = by_id(ex.map(tiny, batch(2, 2)))
    assert [r["status"] for r in res.values()] == ["ok", "ok"]


def test_a_plain_map_stops_its_workers(tiny, private_tmp):
    used = workers(by_id(LocalExecutor(1).map(tiny, batch(0, 2))))
    assert len(used) == 1
    for w in used:
        with pytest.raises(ProcessLookupError):
            os.kill(pid(w), 0)  # gone, not waiting for a session that never opened


def test_ctrl_c_during_a_search_in_a_session_stops_it_cleanly_and_it_resumes(tiny, tmp_path, private_tmp):
    out = tmp_path / "w"
    argv = ["worstcase", tiny.ssp, "--maximize", "bowl", "--metrics", "testkit.worstkit:BOWL", "--over",
            "signal.a=-1,1", "--over", "gain.k=-2,2", "--evaluations", "90", "--seed", "2", "--jobs", "2",
            "--step", "0.0001", "-o", str(out), "-q"]  # fmt: skip
    # 90 evaluations: 15 generations of 6 runs of 10000 steps; the Ctrl-C follows the first journaled ones, so it
    # lands in the search however fast the machine is (with 30 shorter runs a fast machine finished first)
    proc = start_cosim(
        argv, REPO, dict(PYTHONPATH=os.pathsep.join((str(REPO), str(REPO / "tests"))), TMPDIR=str(private_tmp))
    )
    journal = out / "journal.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (journal.is_file() and journal.read_text().count("\n") >= 2):
        time.sleep(0.02)
    err = interrupt(proc)  # a Ctrl-C at the terminal: every process of the group, early in the search
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    done = journal.read_text().count("\n")
    assert 2 <= done < 90
    time.sleep(0.5)  # the workers end after the parent
    assert list(private_tmp.iterdir()) == []
    assert main([*argv, "--resume"]) == 0
    records = [json.loads(line) for line in journal.read_text().splitlines()]
    ids = sorted(r["run_id"] for r in records)
    assert len(ids) >= 90 and ids == list(range(len(ids)))  # the budget in whole generations; none run twice
