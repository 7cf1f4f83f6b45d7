"""Nonlinear ESO core: fal, the default tuning, and z3 -> D for known trajectories and disturbances.

The test builds x1(t) in closed form, picks D(t), and feeds the observer y = x1(t_k) and
a = x1''(t_k) - D(t_k) held over 1 ms steps, as a co-simulation master would. With the default gains the
observer error stays inside fal's linear zone after the start, so the linear observer's closed forms give the
expected z3 = w0^3/(s + w0)^3 D (triple pole at -w0 = -40 rad/s): a steady lag 3c/w0 on a ramp c t, and the
gain and phase of G(j omega) on a sine.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import observer as reference
from reference.fal import fal

from fmus.eso.observer import eso_gains, initial_state, rk4_channel, step_observer, substeps
from fmus.eso.params import OMEGA0_DEFAULT, EsoParams, bandwidth_gains, check_params, linear_gains

W0 = OMEGA0_DEFAULT
H = 1e-3  # communication step of the test loop [s]
# Bound on what the 1 ms zero-order hold of y and a adds to |z3 - D|: the pair (y_k, a_k) is exact at t_k and
# drifts by |x1'''| h and |a'| h over the step; with |x1'''|, |a'| <= 1 here, 2 (|x1'''| + |a'|) h = 4e-3.
HOLD_BOUND = 4e-3


def x1(t):
    return 0.1 * math.sin(2.0 * t) + 0.05 * t  # rad; x1' = 0.2 cos 2t + 0.05, |x1'''| <= 0.8


def x1_ddot(t):
    return -0.4 * math.sin(2.0 * t)


DEFAULTS = EsoParams()


def step_channel(z, y, a, h, g):
    """One channel over a communication step h with the FMU's integrator (as ``step_observer`` does)."""
    n = substeps(h, g.max_substep)
    return rk4_channel(z, y, a, n, h / n, g)


def run(D, T=2.0, p=DEFAULTS, h=H, x1=x1, x1_ddot=x1_ddot):
    """Times, z (N+1, 3) and D for the loop described in the module docstring."""
    g = eso_gains(p)
    n = int(round(T / h))
    z = np.empty((n + 1, 3))
    z[0] = (x1(0.0), 0.0, 0.0)
    state = tuple(z[0])
    for k in range(n):
        t = k * h
        state = step_channel(state, x1(t), x1_ddot(t) - D(t), h, g)
        z[k + 1] = state
    ts = np.arange(n + 1) * h
    return ts, z, np.array([D(t) for t in ts])


def test_default_gains_put_the_linear_zone_poles_at_minus_w0():
    l1, l2, l3 = linear_gains(EsoParams())
    np.testing.assert_allclose(np.roots([1.0, l1, l2, l3]), [-W0] * 3, rtol=1e-4)  # triple root: ~eps^(1/3)
    assert EsoParams().beta1 == pytest.approx(3 * W0)
    assert check_params(EsoParams()) == []


def test_constant_disturbance_is_estimated_within_half_a_second():
    ts, z, D = run(lambda t: 2.0)
    after = ts >= 0.5
    assert np.max(np.abs(z[after, 2] - D[after])) <= HOLD_BOUND
    # z1(t_k+1) was computed from y(t_k): it may lag x1 by up to |x1'| h = 0.25 rad/s * 1 ms
    assert np.max(np.abs(z[after, 0] - [x1(t) for t in ts[after]])) <= 0.25 * H


def test_ramp_disturbance_is_estimated_with_the_linear_lag_3c_over_w0():
    c = 1.0
    ts, z, D = run(lambda t: 0.5 + c * t)
    after = ts >= 0.5
    np.testing.assert_allclose(z[after, 2], D[after] - 3.0 * c / W0, atol=HOLD_BOUND)


def test_sine_disturbance_follows_the_linear_observer_response():
    A, omega = 1.0, math.pi  # 0.5 Hz
    ts, z, D = run(lambda t: A * math.sin(omega * t), T=4.0)
    G = W0**3 / (1j * omega + W0) ** 3
    expected = A * abs(G) * np.sin(omega * ts + np.angle(G))
    after = ts >= 0.5  # transient ~ (w0 t)^2/2 exp(-w0 t) = 4e-7 of the initial error at 0.5 s
    # the hold adds ~ A omega h to the phase error: A omega h = 3e-3 on top of HOLD_BOUND
    np.testing.assert_allclose(z[after, 2], expected[after], atol=HOLD_BOUND + A * omega * H)
    # and the estimate is that close to D only because 0.5 Hz is slow for w0: |1 - G| = 0.23
    rms = np.sqrt(np.mean((z[after, 2] - D[after]) ** 2) / np.mean(D[after] ** 2))
    assert rms == pytest.approx(abs(1 - G), rel=0.05)


@pytest.mark.parametrize("jump", [3.0, -30.0])
def test_disturbance_jump_is_caught_within_half_a_second(jump):
    """A jump in D as when the paper's uncertainties switch on (5 s there, 1 s here): 2% band within 0.5 s."""
    ts, z, D = run(lambda t: 0.2 + jump * (t >= 1.0), T=2.0)
    late = ts >= 1.5
    assert np.max(np.abs(z[late, 2] - D[late])) <= 0.02 * abs(jump)


def test_wrong_initial_rate_outside_the_linear_zone_converges():
    """x2(0) = 2 rad/s but z2(0) = 0: the error leaves fal's linear zone (|e| > delta); still < 0.5 s."""

    def x1_fast(t):
        return 2.0 * t

    ts, z, D = run(lambda t: 1.0, T=1.0, x1=x1_fast, x1_ddot=lambda t: 0.0)
    e = z[:, 0] - 2.0 * ts
    assert np.max(np.abs(e)) > EsoParams().delta2  # the nonlinear zone was exercised
    after = ts >= 0.5
    assert np.max(np.abs(z[after, 2] - 1.0)) <= 0.02
    assert np.max(np.abs(z[after, 1] - 2.0)) <= 1e-3


@given(e=st.floats(-1.0, 1.0), alpha=st.floats(0.05, 1.0), delta=st.floats(1e-4, 0.5))
def test_fal_is_odd_and_continuous_with_its_linear_zone(e, alpha, delta):
    assert fal(-e, alpha, delta) == -fal(e, alpha, delta)
    if abs(e) <= delta:
        assert fal(e, alpha, delta) == pytest.approx(e * delta ** (alpha - 1.0), rel=1e-14, abs=1e-300)
    else:
        assert fal(e, alpha, delta) == pytest.approx(math.copysign(abs(e) ** alpha, e), rel=1e-14)
    edge = delta * (1.0 + 1e-12)
    assert fal(edge, alpha, delta) == pytest.approx(fal(delta, alpha, delta), rel=1e-11)  # continuous at delta


@given(z=st.tuples(*[st.floats(-1.0, 1.0)] * 3), y=st.floats(-1.0, 1.0), a=st.floats(-5.0, 5.0))
def test_reference_derivatives_are_hans_observer(z, y, a):
    p = EsoParams()
    g = eso_gains(p)
    e = z[0] - y
    want = (
        z[1] - p.beta1 * e,
        z[2] - p.beta2 * fal(e, p.alpha2, p.delta2) + a,
        -p.beta3 * fal(e, p.alpha3, p.delta3),
    )
    assert reference.eso_derivatives(*z, y, a, g) == want


@settings(max_examples=300, deadline=None)
@given(
    z=st.tuples(st.floats(-1.0, 1.0), st.floats(-20.0, 20.0), st.floats(-50.0, 50.0)),
    y=st.floats(-1.0, 1.0),
    a=st.floats(-5.0, 5.0),
    h=st.sampled_from([1e-3, 2.5e-3, 1e-2]),
    alphas=st.sampled_from([(0.5, 0.25), (1.0, 1.0), (0.75, 0.5)]),
    delta=st.sampled_from([0.01, 0.2]),
)
def test_unrolled_rk4_is_rk4_over_the_reference_observer(z, y, a, h, alphas, delta):
    """The FMU's unrolled RK4 (fal and eq. 17 inlined) against a textbook RK4 over ``reference.eso_derivatives``.

    Both perform the same floating-point operations in the same order (the inlined fal uses the precomputed
    slope delta^(alpha-1), which fal computes the same way), so they agree to the last bit; any other result
    means the fast path no longer computes Han's observer.
    """
    p = EsoParams(alpha2=alphas[0], alpha3=alphas[1], delta2=delta, delta3=delta)
    g = eso_gains(p)
    assert step_channel(z, y, a, h, g) == reference.step_channel(z, y, a, h, g)


def test_sub_steps_make_the_result_independent_of_how_the_step_is_cut():
    g = eso_gains(EsoParams(max_substep=1e-3))
    z0, y, a = (0.01, 0.3, -0.5), 0.02, 1.5
    one = step_channel(z0, y, a, 1e-2, g)
    ten = z0
    for _ in range(10):
        ten = step_channel(ten, y, a, 1e-3, g)
    np.testing.assert_allclose(one, ten, rtol=1e-12)  # same 1 ms RK4 sub-steps, rounding only
    assert substeps(1e-3, 1e-3) == 1 and substeps(1e-2, 1e-3) == 10 and substeps(1.5e-3, 1e-3) == 2


def test_default_sub_step_is_converged():
    """RK4 at the 1 ms default vs 10 us: the integration error is far below the hold error HOLD_BOUND."""
    D = lambda t: 3.0 * (t >= 0.3)  # noqa: E731
    _, coarse, _ = run(D, T=1.0)
    _, fine, _ = run(D, T=1.0, p=EsoParams(max_substep=1e-5))
    assert np.max(np.abs(coarse[:, 2] - fine[:, 2])) <= 1e-2 * HOLD_BOUND


def test_three_channels_are_independent():
    g = eso_gains(EsoParams())
    z = initial_state((0.1, 0.2, 0.3))
    assert z == [(0.1, 0.0, 0.0), (0.2, 0.0, 0.0), (0.3, 0.0, 0.0)]
    z1 = step_observer(z, (0.11, 0.2, 0.3), (1.0, 0.0, 0.0), H, g)
    assert z1[1] == z[1] and z1[2] == z[2] and z1[0] != z[0]


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"beta1": 0.0}, "beta1 = 0.0 must be > 0"),
        ({"beta3": -1.0}, "beta3 = -1.0 must be > 0"),
        ({"alpha2": 0.0}, "alpha2 = 0.0 must satisfy 0 < alpha2 <= 1"),
        ({"alpha3": 1.5}, "alpha3 = 1.5"),
        ({"delta2": 0.0}, "delta2 = 0.0 must be > 0"),
        ({"max_substep": 0.0}, "max_substep = 0.0 must be > 0"),
        ({"beta3": 1e6}, "unstable near zero error"),
        ({"beta1": float("inf")}, "beta1 = inf is not finite"),
    ],
)
def test_bad_parameter_is_named(changes, needle):
    problems = check_params(dataclasses.replace(EsoParams(), **changes))
    assert any(needle in msg for msg in problems), problems


def test_bandwidth_gains_are_the_documented_formula():
    b1, b2, b3 = bandwidth_gains(40.0, 0.5, 0.25, 0.01, 0.01)
    assert (b1, b2, b3) == pytest.approx((120.0, 3 * 1600 * 0.1, 64000 * 0.01**0.75), rel=1e-15)


def test_check_params_refuses_alpha3_above_alpha2():
    """Regression: alpha2 = 0.25, alpha3 = 1 passed the linear-zone check but diverged (test_core_properties)."""
    from fmus.eso.params import EsoParams, check_params

    problems = check_params(EsoParams(alpha2=0.25, alpha3=1.0))
    assert any("alpha3 = 1.0 must be <= alpha2 = 0.25" in p for p in problems), problems
