"""The worst-case search (``studies.worstcase``) on a tiny SSP whose metric has a known maximum: it finds it, beats
the box corners, journals every evaluation and resumes an interrupted search to the same result."""

from __future__ import annotations

import json
import math

import pytest
from testkit.fixtures import signal_gain_ssd, write
from testkit.worstkit import A_MAX, K_MAX, bowl_exact

from campaigns.errors import CampaignError
from studies.worstcase import Bound, SearchOptions, SearchSpec, de_plan, run_worstcase

BOUNDS = (Bound("signal.a", -1.0, 1.0), Bound("gain.k", -2.0, 2.0))


@pytest.fixture(scope="module")
def ssp(test_fmus, tmp_path_factory):
    return write(tmp_path_factory.mktemp("worst"), signal_gain_ssd(), test_fmus, names=("signal", "gain"))


def spec(evaluations=240, **kw) -> SearchSpec:
    return SearchSpec("bowl", BOUNDS, evaluations=evaluations, seed=3, metrics="testkit.worstkit:BOWL", **kw)


@pytest.fixture(scope="module")
def searched(ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("search")
    return out, run_worstcase(ssp, spec(corners=True), out, SearchOptions(jobs=2))


def test_finds_the_known_maximum_and_beats_the_corners(searched):
    out, res = searched
    a, k = res.worst_x["signal.a"], res.worst_x["gain.k"]
    assert abs(a - A_MAX) < 0.05 and abs(k - K_MAX) < 0.1, res.worst_x
    assert math.isclose(res.worst_value, bowl_exact(a, k), rel_tol=1e-9, abs_tol=1e-12)
    assert res.worst_value > -2e-3
    # corners: (a, k) in {-1, 1} x {-2, 2}; the best is a = -1 (sy = 0): -(0.4**2) - 0.2**2 = -0.2
    assert math.isclose(res.corner_value, -0.2, abs_tol=1e-12)
    assert res.worst_value > res.corner_value
    assert res.failed == 0 and res.ran == res.evaluations
    popsize, maxiter = de_plan(240, 2)
    assert res.evaluations == 4 + popsize * 2 * (maxiter + 1)
    assert "worse than the corners" in res.text()
    lines = (out / "evaluations.csv").read_text().splitlines()
    assert len(lines) == 1 + res.evaluations and lines[0].startswith("evaluation,signal.a,gain.k,status")
    assert json.loads((out / "worst.json").read_text())["worst_index"] == res.worst_index


def test_an_interrupted_search_resumes_to_the_same_result(searched, ssp, tmp_path):
    out, full = searched
    journal = (out / "journal.jsonl").read_bytes().splitlines(keepends=True)
    keep = len(journal) // 2
    (tmp_path / "search.json").write_bytes((out / "search.json").read_bytes())
    (tmp_path / "journal.jsonl").write_bytes(b"".join(journal[:keep]) + journal[keep][:20])  # cut mid-line
    res = run_worstcase(ssp, spec(corners=True), tmp_path, SearchOptions(jobs=1, resume=True))
    assert res.ran == full.evaluations - keep
    assert (res.worst_x, res.worst_value, res.worst_index) == (full.worst_x, full.worst_value, full.worst_index)
    assert (tmp_path / "evaluations.csv").read_bytes() != b""
    with pytest.raises(CampaignError, match="different evaluations"):
        run_worstcase(ssp, spec(evaluations=60, corners=True), tmp_path, SearchOptions(jobs=1, resume=True))
    with pytest.raises(CampaignError, match="already holds a search"):
        run_worstcase(ssp, spec(corners=True), tmp_path, SearchOptions(jobs=1))


def test_compares_with_a_sampled_campaign(searched, ssp, tmp_path):
    out, _ = searched
    table = tmp_path / "runs.csv"
    table.write_text(
        "run_id,sample,variant,signal.a,gain.k,status,error,bowl\n0,0,default,0.0,1.0,ok,,-0.4\n"
        "1,1,default,-0.5,0.4,ok,,-0.0004\n2,2,default,0.1,0.1,failed,boom,\n"
    )
    res = run_worstcase(ssp, spec(evaluations=20), tmp_path / "s", SearchOptions(jobs=1, compare=str(tmp_path)))
    assert res.campaign_run == 1 and res.campaign_x == {"signal.a": -0.5, "gain.k": 0.4}
    assert math.isclose(res.campaign_value, -0.0004)


def test_bad_bounds_and_names_are_one_line_errors(ssp, tmp_path):
    with pytest.raises(CampaignError, match="lo < hi"):
        Bound("gain.k", 1.0, 1.0)
    with pytest.raises(CampaignError, match="nosuch"):
        run_worstcase(ssp, SearchSpec("bowl", (Bound("gain.nosuch", 0, 1),), metrics="testkit.worstkit:BOWL"), tmp_path)
