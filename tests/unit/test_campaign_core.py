"""Campaign specs, sampling, requirements and the campaign folder's journal: pure Python, no FMI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from campaigns.spec import (
    CampaignError,
    CampaignSpec,
    Distribution,
    GridAxis,
    Variant,
    design_csv,
    format_value,
    parse_distribution,
    parse_grid,
    parse_requirement,
    parse_variant,
    qualify,
    unit_samples,
)
from campaigns.store import CampaignFolder

KNOWN = {"plant.k_I": "Real", "plant.m": "Real", "controller.m": "Integer", "controller.law": "Integer"}


def test_grid_range_includes_both_ends_and_lists_keep_their_order():
    assert_allclose(parse_grid("plant.k_I=-0.3:0.3:7").values, np.linspace(-0.3, 0.3, 7), rtol=0, atol=0)
    assert parse_grid("plant.k_C=0.3,0,-0.3").values == (0.3, 0.0, -0.3)


@pytest.mark.parametrize(
    "text, message",
    [
        ("plant.k_I", "expected NAME=VALUES"),
        ("plant.k_I=0:1", "LO:HI:N"),
        ("plant.k_I=0:1:x", "whole number"),
        ("plant.k_I=0:1:1", "must be >= 2"),
        ("plant.k_I=0,a", "'a' is not a number"),
        ("plant.k_I=0,nan", "finite"),
        ("plant.k_I=1,1", "repeat"),
    ],
)
def test_bad_grids_say_what_is_wrong(text, message):
    with pytest.raises(ValueError, match=message):
        parse_grid(text)


def test_distributions_and_variants_parse_and_check_their_arguments():
    assert parse_distribution("uniform", "plant.dx_cg=0,0.78") == Distribution("plant.dx_cg", "uniform", 0.0, 0.78)
    with pytest.raises(ValueError, match="must be < HI"):
        parse_distribution("uniform", "plant.k_I=0.3,-0.3")
    with pytest.raises(ValueError, match="STD = 0 must be > 0"):
        parse_distribution("normal", "plant.k_I=0,0")
    assert parse_variant("law=0") == Variant("law=0", (("law", "0"),))
    v = parse_variant("NTSM-ESO:controller.law=0,controller.use_eso=1")
    assert v.label == "NTSM-ESO" and dict(v.params) == {"controller.law": "0", "controller.use_eso": "1"}
    with pytest.raises(ValueError, match="each name once"):
        parse_variant("x:law=0,law=1")


def test_bare_names_resolve_only_when_unambiguous():
    assert qualify("k_I", KNOWN) == "plant.k_I"
    assert qualify("controller.m", KNOWN) == "controller.m"
    with pytest.raises(CampaignError, match=r"ambiguous \(controller.m, plant.m\)"):
        qualify("m", KNOWN)
    with pytest.raises(CampaignError, match="did you mean plant.k_I"):
        qualify("kI", KNOWN)


def test_requirements_parse_every_operator_and_never_pass_missing_values():
    assert [parse_requirement(t).op for t in ("a<1", "a <= 1", "a>1", "a>=1")] == ["<", "<=", ">", ">="]
    q = parse_requirement("settling_theta<3")
    assert q.met(2.9) and not q.met(3.0) and not q.met(float("inf"))
    assert not q.met(None) and not q.met(float("nan"))
    with pytest.raises(ValueError, match="METRIC<VALUE"):
        parse_requirement("settling_theta=3")


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), d=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_latin_hypercube_puts_one_point_in_each_stratum(n, d, seed):
    u = unit_samples(n, d, seed, "lhs")
    assert u.shape == (n, d) and np.all((u >= 0) & (u < 1))
    for j in range(d):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_samples_depend_on_the_seed_only():
    a, b, c = unit_samples(50, 3, 1), unit_samples(50, 3, 1), unit_samples(50, 3, 2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_normal_samples_have_the_asked_moments():
    spec = CampaignSpec("montecarlo", distributions=(Distribution("p.x", "normal", 2.0, 0.5),), samples=4000, seed=3)
    x = np.array([s["p.x"] for s in spec.sample_values()])
    # standard errors with n = 4000: mean 0.5/sqrt(n) = 0.008, std about 0.5/sqrt(2n) = 0.0056; 4 sigma margins
    assert abs(x.mean() - 2.0) < 0.032 and abs(x.std() - 0.5) < 0.023


def test_runs_cross_every_sample_with_every_variant_in_run_id_order():
    spec = CampaignSpec(
        "sweep",
        grid=(GridAxis("p.a", (1.0, 2.0)), GridAxis("p.n", (3.0, 4.6))),
        variants=(Variant("A", (("q.law", "0"),)), Variant("B", (("q.law", "2"),))),
        types=(("p.a", "Real"), ("p.n", "Integer")),
    )
    runs = spec.runs()
    assert [r.run_id for r in runs] == list(range(8)) and spec.n_runs == 8
    assert [(r.sample, r.variant) for r in runs[:3]] == [(0, "A"), (0, "B"), (1, "A")]
    assert [r.values for r in runs[::2]] == [
        {"p.a": 1.0, "p.n": 3},
        {"p.a": 1.0, "p.n": 5},
        {"p.a": 2.0, "p.n": 3},
        {"p.a": 2.0, "p.n": 5},
    ]  # first axis slowest; Integer values rounded
    assert runs[1].params({"r.t": "1"}) == {"r.t": "1", "q.law": "2", "p.a": 1.0, "p.n": 3}


def test_spec_round_trips_through_json_and_names_its_differences():
    spec = CampaignSpec(
        "montecarlo", distributions=(Distribution("p.x", "uniform", 0, 1),), samples=5, seed=9, params=(("a.b", "1"),)
    )
    back = CampaignSpec.from_json(spec.to_json())
    assert back == spec and design_csv(back) == design_csv(spec)
    assert spec.differences(CampaignSpec.from_json(spec.to_json().replace('"seed": 9', '"seed": 10'))) == ["seed"]


def test_table_cells_round_trip_exactly():
    x = 0.1 + 0.2
    assert float(format_value(np.float64(x))) == x and format_value(np.float64(x)) == repr(x)
    assert [format_value(v) for v in (None, True, 3, float("inf"), "a")] == ["", "1", "3", "inf", "a"]


def _spec():
    return CampaignSpec("sweep", grid=(GridAxis("p.a", (1.0, 2.0, 3.0)),))


def test_journal_drops_a_line_torn_by_a_kill_and_goes_on_appending(tmp_path):
    folder = CampaignFolder(tmp_path)
    folder.create(_spec())
    for i in (0, 1):
        folder.record({"run_id": i, "status": "ok", "error": "", "metrics": {"m": 0.5 * i}}, None)
    folder.close()
    with open(folder.journal_path, "a") as f:
        f.write('{"run_id": 2, "status": "o')  # killed mid-write
    assert sorted(folder.read_journal()) == [0, 1]
    folder.record({"run_id": 2, "status": "failed", "error": "x", "metrics": {}}, None)
    folder.close()
    records = folder.read_journal()
    assert sorted(records) == [0, 1, 2] and records[2]["status"] == "failed"
    assert all(json.loads(line) for line in folder.journal_path.read_text().splitlines())


def test_a_corrupt_line_inside_the_journal_is_an_error(tmp_path):
    folder = CampaignFolder(tmp_path)
    folder.create(_spec())
    folder.journal_path.write_text('{"run_id": 0, "status": "ok"}\nnot json\n{"run_id": 1, "status": "ok"}\n')
    with pytest.raises(CampaignError, match="line 2 is corrupt"):
        folder.read_journal()


def test_table_is_sorted_by_run_id_whatever_the_completion_order(tmp_path):
    spec = _spec()
    texts = []
    for order in ((2, 0, 1), (0, 1, 2)):
        folder = CampaignFolder(tmp_path / "".join(map(str, order)))
        folder.create(spec)
        for i in order:
            m = {"peak": 0.1 * i, "settling": float("inf")} if i != 1 else {}
            folder.record({"run_id": i, "status": "ok" if i != 1 else "failed", "error": "", "metrics": m}, None)
        folder.close()
        folder.write_table(spec, spec.runs(), folder.read_journal())
        texts.append(folder.table_path.read_text())
    assert texts[0] == texts[1]
    lines = texts[0].splitlines()
    assert lines[0] == "run_id,sample,variant,p.a,status,error,peak,settling"
    assert lines[1:] == ["0,0,default,1.0,ok,,0.0,inf", "1,1,default,2.0,failed,,,", "2,2,default,3.0,ok,,0.2,inf"]


def test_a_folder_with_a_campaign_is_not_reused_by_accident(tmp_path):
    folder = CampaignFolder(tmp_path)
    folder.create(_spec())
    with pytest.raises(CampaignError, match="already holds a campaign: continue it with --resume"):
        CampaignFolder(tmp_path).create(_spec())
    other = CampaignSpec("sweep", grid=(GridAxis("p.a", (1.0, 2.0)),))
    with pytest.raises(CampaignError, match="a different --grid"):
        CampaignFolder(tmp_path).reopen(other)
    CampaignFolder(tmp_path).create(other, overwrite=True)
    CampaignFolder(tmp_path).reopen(other)
