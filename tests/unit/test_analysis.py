"""Per-run metrics on synthetic closed-loop records with known answers."""

import math

import numpy as np
import pytest

from studies.analysis import CHANNELS, SURFACES, Timing, run_metrics, to_display


def synthetic_run(tau=0.3, h=1e-3, t_end=15.0, d_jump=0.5, lag=0.05):
    """First-order responses to the paper's pulses; D steps at 5 s, D_hat follows with a first-order lag."""
    t = np.arange(round(t_end / h) + 1) * h
    names = ["time"]
    names += [f"plant.{c}" for c in CHANNELS] + [f"command.{c}_ref" for c in CHANNELS]
    names += [f"plant.D_{c}" for c in CHANNELS] + [f"eso.D_hat_{c}" for c in CHANNELS]
    names += [f"plant.{s}" for s in SURFACES]
    data = np.zeros(t.size, dtype=[(n, float) for n in names])
    data["time"] = t
    on = (t >= 2.0) & (t < 8.0)
    for c, amp in zip(CHANNELS, (math.radians(5), math.radians(4), 0.0), strict=True):
        data[f"command.{c}_ref"] = np.where(on, amp, 0.0)
        rise = np.where(t >= 2.0, 1.0 - np.exp(-(t - 2.0) / tau), 0.0)
        fall = np.where(t >= 8.0, 1.0 - np.exp(-(t - 8.0) / tau), 0.0)
        data[f"plant.{c}"] = amp * (rise - fall)
        data[f"plant.D_{c}"] = np.where(t >= 5.0, d_jump, 0.0)
        data[f"eso.D_hat_{c}"] = np.where(t >= 5.0, d_jump * (1.0 - np.exp(-(t - 5.0) / lag)), 0.0)
    data["plant.delta_oe_l"] = math.radians(20.0) * on  # at its limit while the command is on
    return data


def test_metrics_of_a_synthetic_run_match_closed_form():
    data = synthetic_run()
    m = run_metrics(data, Timing())
    # 2 % settling of a first-order lag: tau ln 50 (one 1 ms sample of quantisation)
    assert m["settling_phi"] == pytest.approx(0.3 * math.log(50), abs=1e-3)
    assert m["settling_theta"] == pytest.approx(0.3 * math.log(50), abs=1e-3)
    assert "settling_psi" not in m  # no yaw command
    # the residual at t = 7 s is amp exp(-5/0.3), far below 1e-6 rad
    assert m["sse_theta"] < 1e-6
    assert m["peak_deflection"] == pytest.approx(math.radians(20.0))
    assert m["saturation_time"] == pytest.approx(6.0, abs=2e-3)
    # ESO: |err| = D exp(-(t-5)/lag) <= 0.1 D from lag ln 10
    assert m["eso_conv_theta"] == pytest.approx(0.05 * math.log(10), abs=1e-3)
    assert m["eso_rms_theta"] < 1e-3


def test_display_converts_angles_to_degrees_only():
    shown = to_display({"sse_theta": math.radians(1.0), "settling_theta": 2.0, "peak_rate": math.radians(100)})
    assert shown == pytest.approx({"sse_theta_deg": 1.0, "settling_theta": 2.0, "peak_rate_deg_s": 100.0})


def test_added_metrics_of_a_synthetic_run_match_closed_form():
    data = synthetic_run()
    m = run_metrics(data, Timing())
    # the step back at 8 s is the same first-order lag
    assert m["settling_off_phi"] == pytest.approx(0.3 * math.log(50), abs=1e-3)
    # error at the last sample before 8 s: amp exp(-(7.999 - 2)/0.3)
    assert m["err_end_theta"] == pytest.approx(math.radians(4) * math.exp(-5.999 / 0.3), rel=1e-9)
    assert m["peak_err_unc"] == max(m[f"peak_err_unc_{c}"] for c in CHANNELS)
    assert m["t_peak_yaw"] == 0.0  # no yaw motion: the first sample is a peak of zero
    # the estimate's lag is the same whether or not the window ends at 8 s
    assert m["eso_conv_hold_theta"] == pytest.approx(m["eso_conv_theta"], abs=1e-12)


def test_windows_without_samples_give_nan_not_an_error():
    short = synthetic_run(t_end=3.0)
    m = run_metrics(short, Timing())
    assert math.isnan(m["sse_theta"]) and math.isnan(m["err_end_theta"]) and math.isnan(m["peak_err_unc"])
    assert math.isnan(m["settling_off_theta"]) and math.isnan(m["eso_conv_theta"])
    # judged on [2, 3) s: at 3 s the lag is still exp(-1/0.3) = 3.6 % > 2 % away
    assert m["settling_theta"] == math.inf


def test_timing_from_parameters_reads_the_system_values():
    from studies.analysis import timing_from_parameters

    values = {
        ("command", "theta_t_on"): 1.0,
        ("command", "theta_t_off"): 4.0,
        ("plant", "t_uncertainty"): 3.0,
        ("plant", "delta_max_dr"): math.radians(15.0),
    }
    t = timing_from_parameters(values)
    assert (t.t_on, t.t_off, t.t_uncertainty) == (1.0, 4.0, 3.0)
    assert t.delta_max == pytest.approx(math.radians(15.0)) and t.rate_max == pytest.approx(math.radians(100.0))
