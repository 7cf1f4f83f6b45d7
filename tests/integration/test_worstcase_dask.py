"""The Dask path of the worst-case search (``cosim worstcase --scheduler local``): on a Dask LocalCluster the search
evaluates the same points and journals the same values, bit for bit, as on the local worker processes for the same
seed, and an interrupted Dask search resumes on Dask to the same result, running only what its journal lacks.

The objective is the closed-form bowl of :mod:`testkit.worstkit` on the tiny signal -> gain SSP, with a small
population (6 members, 2 generations: the second generation's points are made from the first one's values, so
equal points there mean equal values fed back); one more test makes a few real evaluations of the closed loop
with the default options (from the shared-prefix checkpoint where the FMUs allow one). A search is one executor
session: one LocalCluster serves all its generations (the file starts three in all).
"""

from __future__ import annotations

import importlib.util
import json

import pytest
from testkit.fixtures import signal_gain_ssd, write
from testkit.worstkit import bowl_exact

from fmus.build import FMUS, pack_ssp
from studies.worstcase import Bound, SearchOptions, SearchSpec, de_plan, run_worstcase

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None, reason="Dask distributed not installed (pip install '.[cluster]')"
)

BOUNDS = (Bound("signal.a", -1.0, 1.0), Bound("gain.k", -2.0, 2.0))
EVALUATIONS = 12  # de_plan(12, 2): 6 members, 2 generations


def spec() -> SearchSpec:
    return SearchSpec("bowl", BOUNDS, evaluations=EVALUATIONS, seed=5, metrics="testkit.worstkit:BOWL")


def journal(folder) -> dict[int, dict]:
    """The journal's records by evaluation index, without what depends on the host (times, worker names)."""
    out = {}
    for line in (folder / "journal.jsonl").read_text().splitlines():
        rec = json.loads(line)
        out[rec["run_id"]] = {k: rec[k] for k in ("x", "status", "error", "value")}
    return out


def exact_bits(records: dict[int, dict]) -> dict[int, tuple]:
    """Each record's point and value as the hex of its float: equal only when bit-identical."""
    out = {}
    for i, r in records.items():
        value = None if r["value"] is None else r["value"].hex()
        out[i] = (tuple(float(v).hex() for v in r["x"].values()), r["status"], value)
    return out


@pytest.fixture(scope="module")
def ssp(test_fmus, tmp_path_factory):
    return write(tmp_path_factory.mktemp("worstdask"), signal_gain_ssd(), test_fmus, names=("signal", "gain"))


@pytest.fixture(scope="module")
def local(ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return out, run_worstcase(ssp, spec(), out, SearchOptions(jobs=2))


def dask_search(ssp, out, resume: bool = False):
    """``run_worstcase`` on a 2-worker LocalCluster; also the batch sizes the Dask executor was given and, in order,
    each time it connected (started a LocalCluster) and scattered the SSP."""
    from distributed import Client

    from campaigns.cluster import DaskExecutor

    batches, events = [], []
    real_map, real_connect, real_scatter = DaskExecutor.map, DaskExecutor._connect, Client.scatter

    def spy(self, config, tasks):
        batches.append(len(tasks))
        yield from real_map(self, config, tasks)

    def connect(self, scratch):
        events.append("connect")
        return real_connect(self, scratch)

    def scatter(self, *args, **kwargs):
        events.append("scatter")
        return real_scatter(self, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DaskExecutor, "map", spy)
        mp.setattr(DaskExecutor, "_connect", connect)
        mp.setattr(Client, "scatter", scatter)
        res = run_worstcase(ssp, spec(), out, SearchOptions(jobs=2, scheduler="local", resume=resume))
    return res, batches, events


@pytest.fixture(scope="module")
def on_dask(ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("dask")
    return (out, *dask_search(ssp, out))


def test_a_dask_search_journals_the_same_values_as_the_local_one(local, on_dask):
    (ref_dir, ref), (out, res, batches, events) = local, on_dask
    popsize, maxiter = de_plan(EVALUATIONS, len(BOUNDS))
    assert batches == [popsize * len(BOUNDS)] * (maxiter + 1) == [6, 6]  # each generation mapped on Dask
    assert events == ["connect", "scatter"]  # one session: one LocalCluster and SSP serve both generations
    assert res.evaluations == popsize * len(BOUNDS) * (maxiter + 1) == ref.evaluations
    assert res.failed == 0 and res.ran == res.evaluations
    assert exact_bits(journal(out)) == exact_bits(journal(ref_dir))
    assert (res.worst_index, res.worst_x) == (ref.worst_index, ref.worst_x)
    assert res.worst_value.hex() == ref.worst_value.hex()
    a, k = res.worst_x["signal.a"], res.worst_x["gain.k"]
    assert abs(res.worst_value - bowl_exact(a, k)) <= 1e-12  # the metric is the closed form at the point
    rows = (out / "evaluations.csv").read_text().splitlines()
    assert len(rows) == 1 + res.evaluations  # rebuilt from the journal, one row per evaluation


def test_an_interrupted_dask_search_resumes_on_dask_to_the_same_result(ssp, local, on_dask, tmp_path):
    (ref_dir, ref), (out, *_) = local, on_dask
    lines = (out / "journal.jsonl").read_bytes().splitlines(keepends=True)
    keep = 8  # the first generation (6) and two of the second: one generation left to map, on one LocalCluster
    (tmp_path / "search.json").write_bytes((out / "search.json").read_bytes())
    (tmp_path / "journal.jsonl").write_bytes(b"".join(lines[:keep]) + lines[keep][:15])  # cut mid-line
    res, batches, events = dask_search(ssp, tmp_path, resume=True)
    # the journaled evaluations are not run again: the first generation maps nothing (no cluster started yet), the
    # second only what is missing
    assert batches == [0, ref.evaluations - keep] and res.ran == ref.evaluations - keep
    assert events == ["connect", "scatter"]
    assert exact_bits(journal(tmp_path)) == exact_bits(journal(ref_dir))
    assert (res.worst_index, res.worst_x) == (ref.worst_index, ref.worst_x)
    assert res.worst_value.hex() == ref.worst_value.hex()


SHORT = (  # 3 s runs: the pulses 0.5-2.5 s, the uncertainty from 1.5 s
    ("command.phi_t_on", "0.5"),
    ("command.phi_t_off", "2.5"),
    ("command.theta_t_on", "0.5"),
    ("command.theta_t_off", "2.5"),
    ("plant.t_uncertainty", "1.5"),
)


@pytest.fixture(scope="module")
def loop_ssp(build_fmu, tmp_path_factory):
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("loop") / "models.ssp")


def test_real_evaluations_of_the_closed_loop_are_the_same_on_dask(loop_ssp, tmp_path):
    spec = SearchSpec(
        "peak_err_unc_deg",
        (Bound("plant.k_I", -0.3, 0.3),),
        evaluations=5,  # de_plan(5, 1): one generation of 5 members
        seed=2,
        params=(*SHORT, ("controller.law", "2")),
        stop_time=3.0,
    )
    ref = run_worstcase(loop_ssp, spec, tmp_path / "local", SearchOptions(jobs=2))
    res = run_worstcase(loop_ssp, spec, tmp_path / "dask", SearchOptions(jobs=2, scheduler="local"))
    assert ref.evaluations == res.evaluations == 5 and ref.failed == res.failed == 0
    assert exact_bits(journal(tmp_path / "dask")) == exact_bits(journal(tmp_path / "local"))
    assert 0.0 < res.worst_value < 5.0  # deg: a real error, and IFNTSM-ESO keeps the loop (the margins' bound)
