"""Pure parts of the robustness study: the search budget, corners, the box's worst-case tables, the bisection, the
Theorem 1 and settling-band metrics on synthetic runs (no FMI)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from campaigns.errors import CampaignError
from campaigns.spec import Variant
from studies import box, margins
from studies.analysis import SURFACES, Timing
from studies.robustness_metrics import settling_bands, surface_rate_rms, theorem_metrics
from studies.worstcase import Bound, SearchSpec, corners, de_plan


@given(st.integers(1, 5000), st.integers(1, 8))
def test_de_plan_spends_the_budget_within_one_generation_and_has_five_members(evals, n):
    popsize, maxiter = de_plan(evals, n)
    assert popsize * n >= 5
    total = popsize * n * (maxiter + 1)
    assert evals <= total < evals + popsize * n


def test_corners_and_spec_round_trip():
    b = (Bound("a", -1, 1), Bound("b", 0, 2))
    assert corners(b) == [[-1.0, 0.0], [-1.0, 2.0], [1.0, 0.0], [1.0, 2.0]]
    s = SearchSpec("m", b, evaluations=10, params=(("x.y", "1"),))
    assert SearchSpec.from_json(s.to_json()) == s
    with pytest.raises(CampaignError, match="at most"):
        corners(tuple(Bound(f"p{i}", 0, 1) for i in range(11)))


def _row(variant, design, run_id, peak, **x):
    where = {n: str(x.get(n.split(".")[1], 0.0) * h) for n, h in box.HALF_RANGES.items()}
    return {
        "variant": variant,
        "design": design,
        "run_id": str(run_id),
        "status": "ok",
        "peak_err_unc_deg": str(peak),
        **where,
    }


def test_worst_cases_report_value_location_and_corner_worst():
    rows = [
        _row("IFNTSM-ESO", "corners", 0, 0.5, k_I=1, k_C=-1, dx_cg=1, dy_cg=1, dz_cg=-1),
        _row("IFNTSM-ESO", "interior", 1, 0.7, k_I=0.5, k_C=-0.2),
        _row("IFNTSM-ESO", "interior", 2, float("nan")),
    ]
    (w,) = box.worst_cases(rows, "peak_err_unc_deg")
    assert w.value == pytest.approx(0.7) and w.run_id == 1 and not w.on_corner
    assert w.where["plant.k_I"] == pytest.approx(0.5) and w.corner_worst == pytest.approx(0.5)
    (w,) = box.worst_cases(rows[:1], "peak_err_unc_deg")
    assert w.on_corner


class _FakeRuns:
    """Passes while the parameter is below ``limit`` (per variant label's law)."""

    def __init__(self, limits):
        self.limits = limits

    def run(self, params):
        out = []
        for p in params:
            x = p.get("plant.delay_act", 0.0)
            ok = x < self.limits[p["controller.law"]]
            out.append({"status": "ok", "metrics": {"peak_err_unc_deg": 0.1 if ok else 50.0, "settling_theta": 1.0}})
        return out


def test_bisection_brackets_each_variant_limit():
    runs = _FakeRuns({"2": 0.0731, "0": 0.5})
    vs = [Variant("A", (("controller.law", "2"),)), Variant("B", (("controller.law", "0"),))]
    (pa, fa), (pb, fb) = margins.bisect(runs, vs, margins.delay, 0.0, 0.2, 8)
    assert pa < 0.0731 <= fa and fa - pa == pytest.approx(0.2 / 2**8)
    assert pb == 0.2 and fb is None  # passes over the whole range: the far end is the margin, no failing value


def test_theorem_ratio_and_noise_on_a_synthetic_run():
    t = np.arange(0.0, 10.0, 0.001)
    dt = [("time", float)] + [(f"plant.D_{c}", float) for c in "phi theta psi".split()]
    dt += [(f"eso.D_hat_{c}", float) for c in "phi theta psi".split()]
    data = np.zeros(t.size, dtype=dt)
    data["time"] = t
    data["plant.D_theta"] = 0.5 * np.sin(t)  # |D| <= 0.5 rad/s2 -> 28.6 deg/s2 against epsilon 20: violated
    data["eso.D_hat_theta"] = data["plant.D_theta"] + 0.001
    m = theorem_metrics(data, {("controller", "error_scale"): 180 / math.pi}, eso=True)
    assert m["D_max_theta"] == pytest.approx(0.5, rel=1e-6)
    assert m["thm1_ratio"] == pytest.approx(0.5 * 180 / math.pi / 20, rel=1e-6)
    assert m["thm2_ratio_theta"] == pytest.approx(0.001 * 180 / math.pi / 20, rel=1e-6)
    assert m["eso_noise_theta"] == pytest.approx(0.001, rel=1e-6)


def test_settling_bands_of_a_first_order_step():
    tau, t = 0.5, np.arange(0.0, 8.0, 0.001)
    names = ["time", "plant.phi", "plant.theta", "command.phi_ref", "command.theta_ref"]
    data = np.zeros(t.size, dtype=[(n, float) for n in names])
    data["time"] = t
    on = t >= 2.0 - 1e-12
    data["command.theta_ref"] = np.where(on, 1.0, 0.0)
    data["plant.theta"] = np.where(on, 1.0 - np.exp(-(t - 2.0) / tau), 0.0)
    timing = Timing(t_off=7.0)
    s5 = settling_bands(data, timing, 0.05)["settling_5pct_theta"]
    s2 = settling_bands(data, timing, 0.02)["settling_2pct_theta"]
    assert s5 == pytest.approx(tau * math.log(20), abs=2e-3) and s2 == pytest.approx(tau * math.log(50), abs=2e-3)
    assert "settling_5pct_phi" not in settling_bands(data, timing, 0.05)  # no step in roll


def test_surface_rate_rms_of_a_ramp():
    t = np.arange(0.0, 2.0, 0.01)
    data = np.zeros(t.size, dtype=[("time", float)] + [(f"plant.{s}", float) for s in SURFACES])
    data["time"] = t
    data["plant.delta_ie_l"] = 0.3 * t  # one surface at 0.3 rad/s, five still: RMS 0.3/sqrt(6)
    assert surface_rate_rms(data, 0.0) == pytest.approx(0.3 / math.sqrt(6), rel=1e-9)


def test_report_sections_and_readme_table(tmp_path):
    from studies import robustness_report as rr

    rows = [
        dict(
            _row("IFNTSM-ESO", "corners-10s", 0, 0.5, k_I=1, k_C=1, dx_cg=1, dy_cg=1, dz_cg=1),
            thm1_ratio="1.7",
            thm2_ratio="0.2",
            peak_deflection_deg="20.0",
            saturation_time="0.1",
        ),
        dict(
            _row("IFNTSM-ESO", "interior-1", 1, 0.4, k_I=0.1),
            thm1_ratio="0.5",
            thm2_ratio="",
            peak_deflection_deg="3.0",
            saturation_time="0.0",
        ),
    ]
    lines, worst = rr.box_section(rows)
    text = "\n".join(lines)
    assert "| IFNTSM-ESO | 0.5 | k_I +1.00, k_C +1.00, dx +1.00, dy +1.00, dz +1.00 | 0.5 | yes |" in text
    thm = "\n".join(rr.theorem_section(rows))
    assert "| IFNTSM-ESO | 2 | 1 / 2 | 1.7 | 1 / 1 | 0.2 |" in thm
    ms = [margins.Margin("IFNTSM-ESO", "delay margin (plant.delay_act)", 0.05, 0.053, "s")]
    table = rr.readme_table(worst, None, ms, rows)
    assert "| IFNTSM-ESO | 2 | 0 | 0.5 | yes | 0.05 |" in table
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{rr.README_BEGIN}\nold\n{rr.README_END}\n\nrest\n")
    rr.update_readme(readme, table)
    out = readme.read_text()
    assert "old" not in out and out.endswith("rest\n")
    readme.write_text("no markers\n")
    with pytest.raises(FileNotFoundError, match="marker"):
        rr.update_readme(readme, table)


def test_claims_section_pairs_runs_on_the_same_box_point():
    from studies import robustness_report as rr

    def r(variant, sample, peak, k_c):
        return dict(_row(variant, "interior-1", sample, peak, k_I=1, k_C=k_c), sample=str(sample))

    rows = [r("IFNTSM", 0, 1.0, -1), r("IFNTSM-ESO", 0, 0.1, -1), r("IFNTSM", 1, 0.6, 1), r("IFNTSM-ESO", 1, 0.2, 1)]
    _, worst = rr.box_section(rows)
    text = "\n".join(rr.claims_section(rows, worst))
    assert "smallest 3x, median 6.5x over 2 points" in text and "holds at 1 of them" in text
    assert "IFNTSM-ESO: the worst peak error after the uncertainty, 0.2 deg" in text and "the same sign" in text
    assert "IFNTSM: the worst peak error after the uncertainty, 1 deg" in text and "opposite signs" in text


def test_bisection_reports_a_law_failing_at_the_nominal_value_and_failed_box_runs():
    runs = _FakeRuns({"2": -1.0})  # fails everywhere, delay 0 included
    ((p, f),) = margins.bisect(runs, [Variant("A", (("controller.law", "2"),))], margins.delay, 0.0, 0.2, 4)
    assert p is None and f == 0.2
    from studies import robustness_report as rr

    bad = dict(_row("NTSM", "interior-1", 7, float("nan"), dx_cg=-0.5), status="failed", error="plant: theta 90; x")
    lines, _ = rr.box_section([bad])
    assert "| NTSM | k_I +0.00, k_C +0.00, dx -0.50, dy +0.00, dz +0.00 | plant: theta 90 |" in "\n".join(lines)
