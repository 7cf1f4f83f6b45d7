"""Response metrics against closed-form responses."""

import numpy as np
import pytest

from studies import metrics


def first_order_step(tau=0.5, h=1e-4, t_step=2.0, t_end=8.0):
    t = np.arange(0, round(t_end / h) + 1) * h
    y = np.where(t >= t_step, 1.0 - np.exp(-(t - t_step) / tau), 0.0)
    return t, y


def test_settling_time_of_first_order_lag_is_tau_ln50():
    tau, h = 0.5, 1e-4
    t, y = first_order_step(tau, h)
    ts = metrics.settling_time(t, y, 0.0, 1.0, 2.0, 8.0, band=0.02)
    # exact: exp(-ts/tau) = 0.02 -> ts = tau ln 50; sampled at h, so within one sample
    assert ts == pytest.approx(tau * np.log(50.0), abs=h)


def test_settling_time_inf_when_never_settles():
    t = np.linspace(0, 10, 1001)
    y = np.sin(t)
    assert metrics.settling_time(t, y, 0.0, 1.0, 0.0, 10.0) == np.inf


def test_steady_state_error_and_peaks():
    t = np.linspace(0.0, 1.0, 101)
    y = 0.5 * t
    r = np.zeros_like(t)
    assert metrics.steady_state_error(t, y, r, 0.5, 1.0) == pytest.approx(0.5 * 0.99, rel=1e-12)
    assert metrics.peak_abs(t, -y) == pytest.approx(0.5, rel=1e-12)
    assert metrics.peak_rate(t, y) == pytest.approx(0.5, rel=1e-9)


def test_time_at_limit_counts_saturated_intervals():
    t = np.linspace(0.0, 1.0, 1001)
    y = np.clip(4.0 * np.sin(2 * np.pi * t), -1.0, 1.0)
    # |4 sin| >= 1 on a fraction 1 - (2/pi) asin(1/4) of the period
    expected = 1.0 - 2.0 / np.pi * np.arcsin(0.25)
    assert metrics.time_at_limit(t, y, 1.0) == pytest.approx(expected, abs=3e-3)


def test_estimate_convergence_of_exponential_error():
    t = np.linspace(0.0, 5.0, 50001)
    x = np.sin(t)
    x_hat = x + np.exp(-4.0 * t)
    # |err| <= 0.01 from t = ln(100)/4
    assert metrics.estimate_convergence(t, x, x_hat, 0.0, 0.01) == pytest.approx(np.log(100) / 4, abs=2e-4)


def test_relative_rms_error_of_constant_offset():
    t = np.linspace(0.0, 2 * np.pi, 10001)
    x = np.sin(t)
    # rms of a constant 0.1 offset is 0.1; the peak-to-peak range of sin is 2
    assert metrics.relative_rms_error(x, x + 0.1) == pytest.approx(0.05, rel=1e-6)
