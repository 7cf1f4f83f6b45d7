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


def test_box_variants_are_the_three_laws_with_and_without_the_observer():
    from fmus.controller.params import LAW_NAMES
    from fmus.controller.surfaces import surface_gains

    labels = [v.label for v in box.BOX_VARIANTS]
    assert labels == ["IFNTSM-ESO", "IFNTSM", "FNTSM-ESO", "FNTSM", "NTSM-ESO", "NTSM"]
    for v in box.BOX_VARIANTS:
        p = dict(v.params)
        law = next(name for name, code in box.LAWS if code == p["controller.law"])
        assert v.label == box.variant_label(law, p["controller.use_eso"] == "true")
        assert LAW_NAMES[int(p["controller.law"])] == law
    # FNTSM, the controller's law 1: eq. (12) with the alpha term and without the gamma one
    sg = surface_gains(int(dict(box.BOX_VARIANTS[3].params)["controller.law"]), 1.0, 1.0, 1.0, 13, 11, 11, 9)
    assert sg.alpha == 1.0 and sg.gamma == 0.0 and sg.k_q3 == 0.0
    assert box.variants_tag() != box.variants_tag(box.BOX_VARIANTS[:4])  # a work folder of other laws is not reused


def test_planned_runs_of_the_default_study():
    from studies import robustness_report as rr

    n = rr.planned_runs(rr.Sizes())
    popsize, maxiter = de_plan(2000, 5)
    assert n["box"] == 6 * (32 + 100) == 792
    assert n["search"] == 32 + popsize * 5 * (maxiter + 1) == 2057
    assert n["single"] == 6 * 3 * (2 + 6) + 6 * 3 + 3 == 165
    assert rr.planned_runs(rr.Sizes(evaluations=0))["search"] == 0


def _six_laws(point, peaks, **x):
    """One box point's rows for the six variants, ``peaks``: label -> peak error (None: the run failed)."""
    out = []
    for v in box.BOX_VARIANTS:
        r = dict(_row(v.label, "interior-1", point, peaks.get(v.label, 1.0), **x), sample=str(point))
        if peaks.get(v.label, 1.0) is None:
            r.update(status="failed", peak_err_unc_deg="", error="plant: theta 90")
        out.append(r)
    return out


def test_law_section_places_fntsm_between_the_other_two():
    from studies import robustness_report as rr

    rows = _six_laws(0, {"IFNTSM": 1.0, "FNTSM": 2.0, "NTSM": 4.0, "IFNTSM-ESO": 0.1, "FNTSM-ESO": 0.3})
    rows += _six_laws(1, {"IFNTSM": 3.0, "FNTSM": 2.0, "NTSM": None, "IFNTSM-ESO": 0.2, "FNTSM-ESO": 0.1}, k_I=1)
    _, worst = rr.box_section(rows)
    delay = "delay margin (plant.delay_act)"
    ms = [margins.Margin(v, delay, d, d + 0.01, "s") for v, d in (("IFNTSM", 0.14), ("FNTSM", 0.12), ("NTSM", 0.08))]
    nominal = [{"law": law, "settling_theta": t} for law, t in (("NTSM", 3.0), ("FNTSM", 2.1), ("IFNTSM", 1.9))]
    text = "\n".join(rr.law_section(rows, worst, ms, nominal))
    assert "## How FNTSM compares" in text
    # without the observer: worst peaks 3 / 2 / 4 deg (FNTSM best), one NTSM run lost, delay margins in order
    peak_row = "| worst peak error after the uncertainty [deg], without the observer | 3 | 2 | 4 |"
    assert f"{peak_row} FNTSM, IFNTSM, NTSM |" in text
    assert "| runs that did not complete, without the observer | 0 | 0 | 1 | IFNTSM = FNTSM, NTSM |" in text
    assert "| delay margin [s], without the observer | 0.14 | 0.12 | 0.08 | IFNTSM, FNTSM, NTSM |" in text
    assert "| delay margin [s], with the observer | n/a | n/a | n/a | n/a |" in text
    assert "| settling, 2 % band, theta, nominal plant [s] | 1.9 | 2.1 | 3 | IFNTSM, FNTSM, NTSM |" in text
    # rows with every law known: the two peaks (without: FNTSM best; with: 0.2 < 0.3 < 1), the two failure counts
    # (ties), the delay margin and theta's settling
    assert "of the 6 rows where every law has a value, FNTSM lies between IFNTSM and NTSM (ties included) in 5," in text
    assert "does better than both in 1 (worst peak error after the uncertainty [deg], without the observer) " in text
    assert "and worse than both in 0." in text
    # point by point: without, only point 0 has all three (2 lies in [1, 4]); with, both points (0.3 lies in
    # [0.1, 1], 0.1 not in [0.2, 1]); medians of 0.3/0.1 and 0.1/0.2, of 1/0.3 and 1/0.1
    assert "(without the observer, 1 point where all three completed): FNTSM's peak error" in text
    assert "lies between IFNTSM's and NTSM's at 1; median ratio FNTSM / IFNTSM 2x, NTSM / FNTSM 2x." in text
    assert "(with the observer, 2 points where all three completed)" in text
    assert "at 1; median ratio FNTSM / IFNTSM 1.75x, NTSM / FNTSM 6.67x." in text


def test_the_report_renders_every_law_and_states_its_sizes(tmp_path, monkeypatch):
    """``run_report`` end to end on made-up campaign tables (no FMI): FNTSM in every table, the run counts and
    CPU time in the header."""
    import csv

    from studies import robustness_report as rr

    def fake_box(ssp, out, spec, jobs, progress=None):
        out.mkdir(parents=True)
        rows = _six_laws(0, {"FNTSM": 2.0, "NTSM": None}, k_I=1) if out.name.startswith("corners") else []
        rows += [] if out.name.startswith("corners") else _six_laws(1, {"FNTSM": 0.5}, k_I=0.5)
        names = ["run_id", "sample", "variant", "status", "error", "peak_err_unc_deg", "thm1_ratio", *box.HALF_RANGES]
        with open(out / "runs.csv", "w", newline="") as f:
            w = csv.DictWriter(f, names, extrasaction="ignore")
            w.writeheader()
            w.writerows({"thm1_ratio": "0.5", "error": "", **r} for r in rows)
        (out / "timings.csv").write_text("run_id,status,wall_time,cpu_time,worker\n" + "0,ok,2.0,1.5,w\n" * len(rows))

    ms = [margins.Margin(v.label, "delay margin (plant.delay_act)", 0.1, 0.11, "s") for v in box.BOX_VARIANTS]
    nominal = [{"law": name, "key": key, "settling_theta": 2.0} for name, _, key in rr.LAWS_T4]
    monkeypatch.setattr(rr.box, "run_box", fake_box)
    monkeypatch.setattr(rr, "single_runs", lambda ssp, work, sizes: (ms, [], nominal, {"runs": 3, "cpu_time": 3.0}))
    monkeypatch.setattr(rr, "inputs_digest", lambda ssp: "0" * 64)
    out = rr.run_report("models.ssp", tmp_path / "work", tmp_path / "docs", rr.Sizes(samples=1, evaluations=0))
    text = out.read_text()
    assert "Runs: 12 in the box (6 variants x (32 corners + 1 interior samples)), 0 of the worst-case search, " in text
    assert "3 single runs (margins, noise, settling); they took 21 s of CPU in all, 1.40 s of CPU per run" in text
    assert "| FNTSM-ESO | 1 | k_I +1.00" in text and "| FNTSM | 2 | k_I +1.00" in text  # worst-case tables
    assert "| FNTSM-ESO | 2 | 2 / 2 |" in text and "(FNTSM / FNTSM-ESO, same box point)" in text
    peak_row = "| worst peak error after the uncertainty [deg], without the observer | 1 | 2 | 1 |"
    assert f"{peak_row} IFNTSM = NTSM, FNTSM |" in text
    assert (tmp_path / "docs" / "figures" / "robustness" / "box_peak_error.png").stat().st_size > 0
