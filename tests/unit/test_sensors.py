"""Sensor core (fmus/sensors): identity defaults, exact delay line, exact lag, counter-based noise, quantization."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmus.sensors.params import GROUPS, SIGNALS, SensorParams, check_params, is_identity
from fmus.sensors.suite import BLOCK, NoiseSource, initial_state, make_constants, measure, sample

H = 1e-3
rows = st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=9, max_size=9)


def run(params: SensorParams, inputs, h: float = H) -> np.ndarray:
    """Measurements of ``inputs`` (rows of 9, the first at t0) as the slave produces them, shape (n, 9)."""
    noise = NoiseSource(params.seed)
    c0 = make_constants(params, math.inf)
    state = initial_state(inputs[0], c0)
    out = [measure(state, c0, noise)]
    c = make_constants(params, h)
    for u in inputs[1:]:
        state = sample(state, u, c)
        out.append(measure(state, c, noise))
    return np.array(out)


def with_group(group: str, **values) -> SensorParams:
    return SensorParams(**{f"{group}_{k}": v for k, v in values.items()})


@settings(max_examples=100)
@given(st.lists(rows, min_size=1, max_size=30))
def test_defaults_are_the_identity_bit_for_bit(inputs):
    assert is_identity(SensorParams())
    out = run(SensorParams(), inputs)
    assert np.array_equal(out, np.array(inputs, dtype=float))


def test_delay_of_whole_steps_is_an_exact_shift():
    rng = np.random.default_rng(1)
    u = rng.normal(size=(50, 9))
    out = run(with_group("angle_rate", delay=7 * H), u)
    cols = [SIGNALS.index(s) for s in GROUPS["angle_rate"]]
    other = [i for i in range(9) if i not in cols]
    np.testing.assert_array_equal(out[7:, cols], u[:-7, cols])  # 7 ms ago, exactly
    np.testing.assert_array_equal(out[:7, cols], np.repeat(u[:1, cols], 7, axis=0))  # the t0 sample held
    np.testing.assert_array_equal(out[:, other], u[:, other])  # the other groups untouched


def test_fractional_delay_interpolates_linearly():
    """A ramp delayed by 2.5 steps is the ramp 2.5 h earlier (linear interpolation is exact on a ramp)."""
    t = np.arange(40) * H
    u = np.repeat((3.0 * t + 0.1)[:, None], 9, axis=1)
    out = run(with_group("angle", delay=2.5 * H), u)
    np.testing.assert_allclose(out[3:, 0], 3.0 * (t[3:] - 2.5 * H) + 0.1, rtol=0, atol=1e-14)


def test_lag_step_response_is_the_exact_first_order_solution():
    tau = 0.02
    u = np.zeros((200, 9))
    u[1:] = 1.0  # the input steps to 1 right after t0
    out = run(with_group("body_rate", tau=tau), u)
    k = np.arange(200)
    expected = np.where(k == 0, 0.0, -np.expm1(-k * H / tau))
    np.testing.assert_allclose(out[:, SIGNALS.index("q")], expected, rtol=0, atol=1e-15)


def test_noise_has_the_asked_deviation_and_is_reproducible():
    n = 20000
    std, psd = 0.002, 4e-9  # sigma = sqrt(std^2 + psd / h) = 0.002828...
    p = dataclasses.replace(with_group("angle", noise_std=std, noise_psd=psd), seed=7)
    out = run(p, np.zeros((n, 9)))
    sigma = math.sqrt(std**2 + psd / H)
    a = out[1:, :3]  # from the first step on (at t0 the PSD term needs a step size)
    # the sample std of 20000 normals is within 1.5 % of sigma with probability > 0.999 (se = sigma / sqrt(2n))
    np.testing.assert_allclose(a.std(axis=0), sigma, rtol=0.015)
    assert np.all(np.abs(a.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.05  # independent signals
    assert np.array_equal(out, run(p, np.zeros((n, 9))))
    assert not np.array_equal(out, run(dataclasses.replace(p, seed=8), np.zeros((n, 9))))
    assert np.all(out[:, 3:] == 0.0)


def test_noise_depends_on_the_sample_index_only():
    """Samples across a block boundary are the same whichever block a source generated first (restore)."""
    first, second = NoiseSource(3), NoiseSource(3)
    rows_a = [first.row(j) for j in range(BLOCK - 5, BLOCK + 5)]
    second.row(5 * BLOCK)
    rows_b = [second.row(j) for j in reversed(range(BLOCK - 5, BLOCK + 5))][::-1]
    assert rows_a == rows_b


def test_quantization_rounds_to_the_nearest_step_after_the_bias():
    rng = np.random.default_rng(2)
    u = rng.uniform(-0.3, 0.3, size=(100, 9))
    q, bias = 1e-3, 0.25e-3
    p = dataclasses.replace(with_group("angle", quantum=q), theta_bias=bias)
    out = run(p, u)
    np.testing.assert_allclose(out[:, :3] / q, np.round(out[:, :3] / q), rtol=0, atol=1e-9)
    assert np.all(np.abs(out[:, 1] - (u[:, 1] + bias)) <= q / 2 + 1e-15)
    np.testing.assert_array_equal(out[:, 3:], u[:, 3:])


def test_bias_is_added_to_its_signal_only():
    u = np.ones((5, 9))
    out = run(SensorParams(r_bias=0.01), u)
    assert np.all(out[:, SIGNALS.index("r")] == 1.01)
    assert np.all(np.delete(out, SIGNALS.index("r"), axis=1) == 1.0)


def test_check_params_names_every_problem():
    problems = check_params(SensorParams(angle_delay=-1.0, body_rate_noise_std=math.nan, seed=-3))
    text = "; ".join(problems)
    assert len(problems) == 3 and "angle_delay" in text and "body_rate_noise_std" in text and "seed" in text
    assert check_params(SensorParams(phi_bias=-0.1)) == []  # a bias may have either sign


def test_too_long_delay_is_refused():
    with pytest.raises(ValueError, match="angle_delay"):
        make_constants(SensorParams(angle_delay=1e3), 1e-3)
