"""The reproduction criteria of Section 4 under the default reading (surface error in degrees, observer fed the
achieved moment), measured on ``models.ssp`` packed from this checkout's sources.

Seven 15 s runs in two worker processes (``studies.reproduce.execute_runs``, what ``cosim reproduce`` uses);
each test checks one criterion on their metrics (``studies.analysis``) with its threshold (``studies.claims``:
steady-state error < 0.01 deg, ESO peak-error reduction >= 5x, ESO convergence <= 0.5 s and RMS <= 10 %).
"""

from __future__ import annotations

import math

import pytest

from fmus.build import FMUS, pack_ssp
from studies import claims, report
from studies.reproduce import Outcome, claim_runs, execute_runs
from studies.scenarios import Run

DEG = math.pi / 180.0
CHANNELS = ("phi", "theta", "psi")
LIMIT_RTOL = 1e-9  # the actuators clip exactly at the limits: only rounding may show


@pytest.fixture(scope="module")
def ssp(build_fmu, tmp_path_factory):
    built = {name: build_fmu(name) for name in FMUS}
    return pack_ssp(built, tmp_path_factory.mktemp("ssp") / "models.ssp")


@pytest.fixture(scope="module")
def outcomes(ssp) -> dict[str, Outcome]:
    out = execute_runs(ssp, claim_runs(), jobs=2)
    failed = {name: o.error for name, o in out.items() if not o.ok}
    assert not failed, failed
    return out


@pytest.fixture(scope="module")
def m(outcomes) -> dict[str, dict[str, float]]:
    return {name: o.metrics for name, o in outcomes.items()}


@pytest.mark.parametrize("ch", ["theta", "phi"])
def test_settling_ifntsm_before_fntsm_before_ntsm(m, ch):
    t = {law: m[f"{law}-nominal"][f"settling_{ch}"] for law in ("ntsm", "fntsm", "ifntsm")}
    assert all(math.isfinite(v) for v in t.values()), t
    assert t["ifntsm"] < t["fntsm"] < t["ntsm"], t


NTSM_ROLL_SLOW = pytest.mark.xfail(
    strict=True,
    reason="measured 0.0183 deg over 7-8 s (0.0034 deg at 8 s): with e in degrees NTSM is still converging in roll "
    "one second before the pulse ends (settling 3.94 s, |e| ~ (T - t)^6.5 on the surface); see docs/reproduction.md",
)


@pytest.mark.parametrize(
    "law, ch",
    [
        ("ifntsm", "theta"),
        ("ifntsm", "phi"),
        ("fntsm", "theta"),
        ("fntsm", "phi"),
        ("ntsm", "theta"),
        pytest.param("ntsm", "phi", marks=NTSM_ROLL_SLOW),
    ],
)
def test_steady_state_error_below_001_deg(m, law, ch):
    assert m[f"{law}-nominal"][f"sse_{ch}"] < 0.01 * DEG


@pytest.mark.parametrize("plant", ["plus", "minus"])
def test_eso_makes_the_peak_attitude_error_after_the_uncertainty_5x_smaller(m, plant):
    without, with_eso = m[f"ifntsm-{plant}"]["peak_err_unc"], m[f"ifntsm-eso-{plant}"]["peak_err_unc"]
    assert with_eso > 0.0
    assert without / with_eso >= 5.0, (without / DEG, with_eso / DEG)


@pytest.mark.parametrize("plant", ["plus", "minus"])
@pytest.mark.parametrize("ch", CHANNELS)
def test_eso_estimate_converges_in_05_s_and_tracks_within_10_percent(m, plant, ch):
    metrics = m[f"ifntsm-eso-{plant}"]
    assert metrics[f"eso_conv_{ch}"] <= 0.5
    assert metrics[f"eso_rms_{ch}"] <= 0.10


def test_no_surface_exceeds_its_deflection_or_rate_limit(m):
    for name, metrics in m.items():
        assert metrics["peak_deflection"] <= 20.0 * DEG * (1 + LIMIT_RTOL), name
        assert metrics["peak_rate"] <= 100.0 * DEG * (1 + LIMIT_RTOL), name


def test_report_renders_with_runs_missing(outcomes):
    """The report of a partial set of runs says n/a where a run is missing and still judges the claims it can."""
    text = report.render(outcomes, {}, report.Meta("cosim reproduce", 2, 2, 1.0, 2.0, 15.0))
    assert "## Table 4 and Figs. 2-4" in text and "## Readings of the paper's ambiguities" in text
    default, _ = claims.evaluate_claims(claims.Measured(outcomes), claims.analysis.Timing())
    settling = default[0]
    assert settling.holds is True and "IFNTSM / FNTSM / NTSM" in settling.measured
    assert "n/a" in text  # e.g. the radian runs were not made


def test_a_failing_run_is_a_result_not_a_crash(ssp, tmp_path):
    bad_h = Run("bad-h", (("controller.h", 12),), (), "h = 12 is even: refused at initialization (fmi2Fatal)")
    bad_name = Run("bad-name", (("controller.no_such", 1.0),), (), "no such parameter: refused before instantiation")
    good = Run("good", (), ("nominal",), "runs after the failures in the same worker")
    out = execute_runs(ssp, [bad_h, bad_name, good], jobs=1, csv_dir=tmp_path, stop_time=0.1)
    assert not out["bad-h"].ok and "controller" in out["bad-h"].error and out["bad-h"].metrics == {}
    assert not out["bad-name"].ok and "no_such" in out["bad-name"].error
    assert out["good"].ok and (tmp_path / "good.csv").is_file()
