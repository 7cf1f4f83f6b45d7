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
