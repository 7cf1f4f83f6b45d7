"""Finite-time convergence (T_N after eq. 11, T_IFN after eq. 13) and Theorem 1's s s' <= 0, on a loop.

The plant is a unit-inertia rigid body rolling about x only (theta = psi = 0, p = phi'), i.e. the double
integrator phi'' = L + d; the loop is integrated by the test with RK4, evaluating the controller core at every
stage (continuous feedback), so what is measured is the law itself, not a sampling effect.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference.surfaces import sliding_surface, surface_rate
from scipy.integrate import quad

from fmus.controller.law import compute_control, law_constants
from fmus.controller.params import ControllerParams

ZERO = (0.0, 0.0, 0.0)
DEG = 180.0 / math.pi
H, G, M, N = 13, 11, 11, 9
ALPHA = BETA = GAMMA = 1.0  # Table 3
THRESHOLD = 1e-14  # "reached zero": |e| <= THRESHOLD |e0|


def unit_double_integrator(law: int, k: float, sigma: float = 0.8, epsilon: float = 20.0):
    return law_constants(
        ControllerParams(law=law, error_scale=k, sigma=sigma, epsilon_phi=epsilon, Ix=1.0, Iy=1.0, Iz=1.0, Ixz=0.0)
    )


def roll_acceleration(c, x: float, v: float, d: float = 0.0) -> float:
    """phi'' of the unit-inertia roll axis under the controller (reference 0) plus d [rad/s^2]."""
    return compute_control((x, 0.0, 0.0), (v, 0.0, 0.0), (v, 0.0, 0.0), ZERO, ZERO, ZERO, ZERO, ZERO, c).U_cmd[0] + d


def rate_on_surface(e_s: float, sg) -> float:
    """Scaled e_dot that puts (e_s, e_dot) on s = 0.

    (1/beta) e_dot^(h/g) = -(e + gamma e^(mh/ng) + alpha e^(h/g)), solved with the odd root.
    """
    rest = e_s + math.copysign(sg.gamma * abs(e_s) ** sg.q, e_s) + math.copysign(sg.alpha * abs(e_s) ** sg.p, e_s)
    return -math.copysign(abs(rest / sg.inv_beta) ** (1.0 / sg.p), rest)


def time_to_reach_zero(c, e0: float, dt: float, t_end: float) -> float:
    """First time [s] with |e| <= THRESHOLD |e0|, from the surface at e0 [rad]; RK4, law at every stage."""
    x, v = e0, rate_on_surface(c.k * e0, c.sg) / c.k
    for i in range(int(t_end / dt)):
        k1x, k1v = v, roll_acceleration(c, x, v)
        k2x, k2v = v + 0.5 * dt * k1v, roll_acceleration(c, x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, roll_acceleration(c, x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, roll_acceleration(c, x + dt * k3x, v + dt * k3v)
        x += dt / 6.0 * (k1x + 2.0 * (k2x + k3x) + k4x)
        v += dt / 6.0 * (k1v + 2.0 * (k2v + k3v) + k4v)
        if abs(x) <= THRESHOLD * abs(e0):
            return (i + 1) * dt
    raise AssertionError(f"|e| did not reach {THRESHOLD} |e0| within {t_end} s")


def t_n(e0_s: float) -> float:
    """Paper's closed form after eq. (11): |e(0)|^(1-g/h) / (beta^(g/h) (1 - g/h)), e in scaled units."""
    return abs(e0_s) ** (1.0 - G / H) / (BETA ** (G / H) * (1.0 - G / H))


def t_ifn(e_from: float, e_to: float, alpha: float = ALPHA, gamma: float = GAMMA) -> float:
    """The paper's T_IFN integral (after eq. 13) from e_from to e_to (scaled errors, >= 0).

    T_IFN = integral of de / (beta e + alpha beta e^(h/g) + beta gamma e^(mh/ng))^(g/h). The integrand is
    singular like e^(-g/h) at 0; with w = e^(1-g/h) (de = h/(h-g) w^(g/(h-g)) dw) it becomes the bounded
    h/(h-g) (beta + alpha beta e^(h/g-1) + beta gamma e^(mh/ng-1))^(-g/h), which quad integrates to 1e-10.
    """
    r = H / (H - G)

    def integrand(w):
        e = w**r
        return r * (BETA + alpha * BETA * e ** (H / G - 1.0) + BETA * gamma * e ** (M * H / (N * G) - 1.0)) ** (-G / H)

    value, abserr = quad(integrand, e_from ** (1.0 / r), e_to ** (1.0 / r), epsabs=1e-12, epsrel=1e-12)
    assert abserr < 1e-8
    return value


@pytest.mark.parametrize("k, e0", [(1.0, 1.0), (DEG, math.radians(5.0))], ids=["radians", "degrees"])
def test_ntsm_reaches_zero_at_paper_finite_time(k, e0):
    c = unit_double_integrator(0, k)
    measured = time_to_reach_zero(c, e0, dt=1e-3, t_end=1.2 * t_n(k * e0))
    T = t_n(k * e0)
    # on s = 0, |e|^(1-g/h) falls linearly to 0 at T, so |e| <= 1e-14 |e0| happens 1e-14^(2/13) = 0.7% before
    # T: within the 2% criterion of T, and within 0.1% of the closed-form time to that threshold
    assert abs(measured - T) <= 0.02 * T
    assert measured == pytest.approx(T * (1.0 - THRESHOLD ** (1.0 - G / H)), rel=1e-3)


@pytest.mark.parametrize("k, e0", [(1.0, 1.0), (DEG, math.radians(5.0))], ids=["radians", "degrees"])
def test_ifntsm_reaches_zero_earlier_as_t_ifn_predicts(k, e0):
    e0_s = k * e0
    measured_n = time_to_reach_zero(unit_double_integrator(0, k), e0, dt=1e-3, t_end=1.2 * t_n(e0_s))
    measured_f = time_to_reach_zero(unit_double_integrator(1, k), e0, dt=1e-3, t_end=1.2 * t_n(e0_s))
    measured_i = time_to_reach_zero(unit_double_integrator(2, k), e0, dt=1e-3, t_end=1.2 * t_n(e0_s))
    T_ifn, T_fn = t_ifn(0.0, e0_s), t_ifn(0.0, e0_s, gamma=0.0)
    assert T_ifn < T_fn < t_n(e0_s)  # the paper's claim T_IFN < T_N, with FNTSM in between
    assert abs(measured_i - T_ifn) <= 0.02 * T_ifn
    # sharper: the integral from the threshold up, to the accuracy of the RK4 loop at 1 ms (0.1%)
    assert measured_i == pytest.approx(t_ifn(THRESHOLD * e0_s, e0_s), rel=1e-3)
    assert measured_f == pytest.approx(t_ifn(THRESHOLD * e0_s, e0_s, gamma=0.0), rel=1e-3)
    assert measured_i < measured_f < measured_n


@settings(max_examples=40, deadline=None)
@given(
    e0=st.floats(min_value=-2.0, max_value=2.0),
    v0=st.floats(min_value=-3.0, max_value=3.0),
    d_frac=st.floats(min_value=-0.99, max_value=0.99),
    omega_d=st.floats(min_value=0.0, max_value=20.0),
    law=st.sampled_from([0, 1, 2]),
    k=st.sampled_from([1.0, DEG]),
)
def test_theorem1_lyapunov_derivative_is_non_positive(e0, v0, d_frac, omega_d, law, k):
    """Theorem 1 with sgn(s) (sigma = 0): |d| < epsilon (scaled) gives V' = s s' <= 0 along trajectories."""
    epsilon = 20.0
    c = unit_double_integrator(law, k, sigma=0.0, epsilon=epsilon)
    d_max = d_frac * epsilon / k  # physical bound: k |d| < epsilon

    def disturbance(t):
        return d_max * math.cos(omega_d * t)

    x, v, dt = e0, v0, 1e-3
    for i in range(400):
        d = disturbance(i * dt)
        a = roll_acceleration(c, x, v, d)
        s = sliding_surface(k * x, k * v, c.sg)
        s_dot = surface_rate(k * x, k * v, k * a, c.sg)
        # s s' = -(h/(beta g)) |s| Q1 (epsilon - k d sgn(s)): exact zero or negative; rounding of the terms of
        # s' (each up to |k a| Q1 h/(beta g) in size) is the only way it can come out positive
        scale = abs(s) * (abs(k * v) * 10.0 + c.sg.k_reach * abs(k * v) ** (c.sg.p - 1.0) * abs(k * a))
        assert s * s_dot <= 1e-12 * scale
        x, v = x + dt * v, v + dt * a  # explicit Euler: any trajectory will do, the property is pointwise


@settings(max_examples=30, deadline=None)
@given(
    e=st.floats(-3.0, 3.0),
    v=st.floats(-3.0, 3.0),
    d_frac=st.floats(-0.95, 0.95),
    law=st.sampled_from([0, 1, 2]),
)
def test_boundary_layer_law_decreases_v_outside_the_layer(e, v, d_frac, law):
    """With s/(|s|+sigma) the sign of s s' is only guaranteed outside |s| <= sigma |d| / (epsilon - |d|)."""
    epsilon, sigma = 20.0, 0.8
    c = unit_double_integrator(law, 1.0, sigma=sigma, epsilon=epsilon)
    d = d_frac * epsilon
    s = sliding_surface(e, v, c.sg)
    s_dot = surface_rate(e, v, roll_acceleration(c, e, v, d), c.sg)
    if abs(s) > sigma * abs(d) / (epsilon - abs(d)) * (1 + 1e-9):
        assert s * s_dot <= 1e-9 * abs(s) * (1.0 + abs(s_dot))


def test_surface_is_invariant_from_any_start_on_it():
    """Started on s = 0 the loop stays there (the law solves s' = reaching law exactly)."""
    c = unit_double_integrator(2, DEG)
    rng = np.random.default_rng(3)
    for e0 in rng.uniform(-0.2, 0.2, size=3):
        x, v = e0, rate_on_surface(DEG * e0, c.sg) / DEG
        dt = 1e-4
        for _ in range(2000):  # 0.2 s, RK2 is enough to show it
            a1 = roll_acceleration(c, x, v)
            xm, vm = x + 0.5 * dt * v, v + 0.5 * dt * a1
            x, v = x + dt * vm, v + dt * roll_acceleration(c, xm, vm)
        assert abs(sliding_surface(DEG * x, DEG * v, c.sg)) < 1e-6  # local RK2 error ~ dt^3 per step, in degrees
