"""The paper's metrics on any results array: judged where the data suffice, "n/a" with the reason elsewhere;
names and labels that come from the values, not from a configuration's name."""

from __future__ import annotations

import math

import numpy as np
import pytest

from campaigns.metrics import GENERIC, UnknownMetric, check_metric_names
from orchestrator import did_you_mean
from studies import analysis
from studies.paper_metrics import PAPER
from studies.results_metrics import judge_metrics
from studies.scenarios import describe_loop

H = 0.01  # s, sample interval of the synthetic runs
STEP = 0.05  # rad, the pitch pulse


def _run(t_end: float, columns: tuple[str, ...] = ()) -> np.ndarray:
    """A first-order pitch response to the paper's pulse (on at 2 s, off at 8 s), time constant 0.2 s."""
    t = np.arange(round(t_end / H) + 1) * H
    ref = np.where((t >= 2.0) & (t < 8.0), STEP, 0.0)
    theta = np.zeros_like(t)
    for i in range(1, t.size):
        theta[i] = theta[i - 1] + (ref[i - 1] - theta[i - 1]) * (1.0 - math.exp(-H / 0.2))
    cols = {"time": t, "command.theta_ref": ref, "plant.theta": theta}
    for ch in ("phi", "psi"):
        cols[f"plant.{ch}"] = np.zeros_like(t)
        cols[f"command.{ch}_ref"] = np.zeros_like(t)
    for c in columns:
        cols[c] = np.zeros_like(t)
    out = np.zeros(t.size, dtype=[(n, float) for n in cols])
    for n, v in cols.items():
        out[n] = v
    return out


def test_a_long_enough_run_is_judged_like_run_metrics():
    data = _run(15.0)
    judged = judge_metrics(data, eso=False)
    # 2 % band of a first-order lag: t = tau ln(50) = 0.78 s; the sampled lag answers one sample late and the
    # settling time ends at the sample after the last one outside the band: within two samples
    for key in ("settling_theta", "settling_off_theta"):
        assert judged[key].ok and judged[key].value == pytest.approx(0.2 * math.log(50), abs=2 * H)
    assert judged["sse_theta"].value < 1e-6 * STEP  # e^(-5 s / 0.2 s) of the step by the last second


def test_settling_after_the_pulse_on_a_short_run_is_n_a_with_the_reason():
    judged = judge_metrics(_run(10.0), eso=False)
    j = judged["settling_off_theta"]
    assert math.isnan(j.value) and j.reason == (
        "judged over 6 s after the step back at 8 s: needs the run to reach 14 s; it ends at 10 s"
    )
    assert judged["settling_theta"].ok and judged["sse_theta"].ok  # the pulse itself is covered


def test_a_run_stopped_before_the_step_judges_nothing_that_needs_it():
    judged = judge_metrics(_run(1.0), eso=False)
    assert not judged["settling_theta"].ok and "needs the run to reach 8 s" in judged["settling_theta"].reason
    assert not judged["peak_err_unc_theta"].ok and judged["peak_yaw"].ok  # over the whole run: always judged


def test_missing_columns_make_a_family_n_a():
    judged = judge_metrics(_run(15.0))
    assert judged["peak_deflection"].reason.startswith("no column plant.delta_ie_l")
    assert judged["eso_rms_theta"].reason.startswith("no column plant.D_phi")
    assert judged["settling_theta"].ok


def test_labels_say_what_runs():
    values = {("controller", "law"): 2, ("controller", "use_eso"): True, ("controller", "error_scale"): 180 / math.pi}
    values |= {("plant", "k_I"): 0.3, ("plant", "k_C"): 0.3, ("plant", "t_uncertainty"): 5.0}
    label = describe_loop(lambda c, v: values.get((c, v)), "IfntsmController", ["controller.sigma=0.1"])
    assert label == "IFNTSM-ESO, e in degrees, +30 % uncertainty from 5 s, controller.sigma=0.1"
    pid = {("plant", "k_I"): -0.3, ("plant", "k_C"): 0.3, ("plant", "t_uncertainty"): 5.0}
    assert describe_loop(lambda c, v: pid.get((c, v)), "PidController") == (
        "controller PidController, k_I -30 %, k_C +30 % from 5 s"
    )
    assert describe_loop(lambda c, v: None) == "controller of the SSP, nominal plant"


def test_did_you_mean():
    assert did_you_mean("controler.law", ["controller.law", "plant.k_I"]) == " (did you mean 'controller.law'?)"
    assert did_you_mean("xyz", ["controller.law"]) == ""
    assert did_you_mean("PEAK_yaw_deg", ["peak_yaw_deg"]) == " (did you mean 'peak_yaw_deg'?)"  # case kept


def test_metric_names_are_checked_before_a_campaign_runs():
    check_metric_names(PAPER, [], [("--require", "settling_theta"), ("--worst-by", "peak_err_unc_deg")])
    with pytest.raises(UnknownMetric, match=r"--require: the 'paper' metrics have no 'peak_err' \(did you mean"):
        check_metric_names(PAPER, [], [("--require", "peak_err")])
    check_metric_names(GENERIC, ["gain.y"], [("--require", "gain_y_max")])
    with pytest.raises(UnknownMetric, match="they are: gain_y_final, gain_y_min, gain_y_max, gain_y_rms"):
        check_metric_names(GENERIC, ["gain.y"], [("--plot-metric", "gain_u_max")])


def test_the_paper_names_are_what_it_computes():
    """paper_names lists every key a full run gives (a name missing there would reject a valid --require)."""
    t = np.arange(1501) * 0.01
    cols = ["time", *(f"plant.{c}" for c in analysis.CHANNELS), *(f"command.{c}_ref" for c in analysis.CHANNELS)]
    cols += [f"plant.{s}" for s in analysis.SURFACES] + [f"plant.D_{c}" for c in ("phi", "theta", "psi")]
    cols += [f"eso.D_hat_{c}" for c in ("phi", "theta", "psi")]
    data = np.zeros(t.size, dtype=[(c, float) for c in cols])
    data["time"] = t
    for ch in ("phi", "theta", "psi"):
        data[f"command.{ch}_ref"] = np.where((t >= 2) & (t < 8), 0.01, 0.0)
        data[f"plant.D_{ch}"] = np.sin(t)
    computed = set(PAPER.compute(data, {}))
    assert computed <= set(PAPER.names([]))
