"""The reproduction criteria as data (``studies.claims``): each verdict flips exactly at its threshold.

Metrics are made up (no run, no FMI): the runs the criteria read are given values just inside and just outside
each threshold, and a missing or failed run must give "no data" (``holds is None``), never a verdict.
"""

from __future__ import annotations

import math

import pytest

from studies import claims
from studies.analysis import CHANNELS, Timing
from studies.reproduce import Outcome
from studies.scenarios import Run

DEG = math.pi / 180.0


def outcome(name: str, **metrics: float) -> Outcome:
    return Outcome(Run(name), metrics=dict(metrics))


def measured(*outcomes: Outcome) -> claims.Measured:
    return claims.Measured({o.run.name: o for o in outcomes})


def uncertain_pair(plant: str, without: float, with_eso: float) -> list[Outcome]:
    """IFNTSM with and without the ESO on ``plant``: peak attitude errors [rad] after the uncertainty."""
    per = {f"peak_err_unc_{c}": with_eso for c in CHANNELS}
    per_without = {f"peak_err_unc_{c}": without for c in CHANNELS}
    return [
        outcome(f"ifntsm-{plant}", peak_err_unc=without, **per_without),
        outcome(f"ifntsm-eso-{plant}", peak_err_unc=with_eso, **per),
    ]


@pytest.mark.parametrize("ratio, holds", [(claims.RATIO_MIN, True), (claims.RATIO_MIN * (1 - 1e-9), False)])
def test_eso_ratio_criterion_flips_at_5x(ratio, holds):
    m = measured(*uncertain_pair("plus", ratio * 1e-3, 1e-3), *uncertain_pair("minus", 20e-3, 1e-3))
    verdict = claims.claim_eso_ratio(m, rad=False)
    assert verdict.holds is holds
    assert f">= {claims.RATIO_MIN:g}x smaller" in verdict.topic and verdict.reading == "e in degrees"


def test_a_missing_run_gives_no_verdict():
    m = measured(*uncertain_pair("plus", 10e-3, 1e-3))  # the -30 % runs are missing
    assert claims.claim_eso_ratio(m, rad=False).holds is None


def test_a_failed_run_counts_as_missing():
    runs = uncertain_pair("plus", 10e-3, 1e-3) + uncertain_pair("minus", 10e-3, 1e-3)
    runs[3].error = "fmi2Fatal"
    assert claims.Measured({o.run.name: o for o in runs})("ifntsm-eso-minus", "peak_err_unc") != 0.0
    assert claims.claim_eso_ratio(measured(*runs), rad=False).holds is None


def nominal_laws(sse_deg: float) -> list[Outcome]:
    metrics = {f"sse_{ch}": 0.5 * sse_deg * DEG for ch in ("theta", "phi")}
    metrics.update({f"err_end_{ch}": 0.0 for ch in ("theta", "phi")})
    out = [outcome(f"{law}-nominal", **metrics) for law in ("ntsm", "fntsm")]
    worst = dict(metrics, sse_phi=sse_deg * DEG)
    return out + [outcome("ifntsm-nominal", **worst)]


@pytest.mark.parametrize("sse_deg, holds", [(0.0099, True), (0.0101, False)])
def test_steady_state_error_criterion_is_strictly_below_001_deg(sse_deg, holds):
    verdict = claims.claim_sse(measured(*nominal_laws(sse_deg)), rad=False)
    assert verdict.holds is holds
    assert "IFNTSM roll" in verdict.measured
    assert ("not below 0.01 deg" in verdict.measured) is (not holds)


@pytest.mark.parametrize("scale, holds", [(1.0, True), (1.0 + 1e-6, False)])
def test_limit_criterion_allows_only_rounding(scale, holds):
    t = Timing()
    m = measured(outcome("a", peak_deflection=t.delta_max * scale, peak_rate=t.rate_max, saturation_time=0.0))
    assert claims.claim_limits(m, t.delta_max, t.rate_max).holds is holds


def test_evaluate_claims_lists_the_five_reproduction_criteria_first():
    default, fragile = claims.evaluate_claims(measured(outcome("x", peak_deflection=0.0, peak_rate=0.0,
                                                               saturation_time=0.0)), Timing())  # fmt: skip
    assert [c.topic.split(" ")[0] for c in default] == ["settling", "steady-state", "IFNTSM-ESO", "ESO", "no"]
    assert all(c.holds is None for c in default[:4]) and default[4].holds is True
    assert len(fragile) == 18 and all(c.holds is None or isinstance(c.holds, bool) for c in fragile)
