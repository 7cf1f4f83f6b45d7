"""Control laws (15)/(20) against the attitude model (8), computed independently with numpy (``reference``).

The FMU's law is unrolled scalar code with the surface, the odd powers and the switching inlined; each piece is
checked here against its readable form in ``tests/reference/`` on random inputs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import controller as reference
from reference.kinematics import kinematic_matrix, kinematic_matrix_rate
from reference.surfaces import channel_law_odd, sliding_surface, surface_rate

from fmus.controller.law import (
    SingularAttitudeError,
    compute_control,
    control_acceleration,
    drift_moment,
    law_constants,
    wrap_angle,
)
from fmus.controller.params import ControllerParams
from fmus.controller.surfaces import channel_law, surface_gains

DEG = 180.0 / math.pi
angles = st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.0, 3.0))
rates = st.tuples(*[st.floats(-2.0, 2.0)] * 3)


def euler_acceleration(p, X, X_dot, U, d=(0.0, 0.0, 0.0)):
    """X'' of the rigid body with inertia I under moment U, eqs. (2) and (6).

    omega' = I^-1 (U - omega x I omega), X'' = P_X^-1 (omega' - P_X' X') (+ d).
    """
    P = np.array(kinematic_matrix(X[0], X[1]))
    P_dot = np.array(kinematic_matrix_rate(X[0], X[1], X_dot[0], X_dot[1]))
    w = P @ np.asarray(X_dot)
    I = reference.inertia(p)
    w_dot = np.linalg.solve(I, np.asarray(U) - np.cross(w, I @ w))
    return np.linalg.solve(P, w_dot - P_dot @ np.asarray(X_dot)) + np.asarray(d)


def desired_acceleration(c, e, e_dot, r_ddot):
    """r'' + e''_s / k: what the sliding law asks for, per channel."""
    return np.array(
        [r_ddot[i] + channel_law(c.k * e[i], c.k * e_dot[i], c.epsilon[i], c.sigma, c.sg)[1] / c.k for i in range(3)]
    )


@settings(max_examples=60, deadline=None)
@given(
    X=angles,
    X_dot=rates,
    r=angles,
    r_dot=rates,
    r_ddot=rates,
    law=st.sampled_from([0, 1, 2]),
    k=st.sampled_from([1.0, DEG]),
)
def test_law15_makes_the_nominal_model_follow_the_sliding_law(X, X_dot, r, r_dot, r_ddot, law, k):
    p = ControllerParams(law=law, error_scale=k)
    c = law_constants(p)
    w = tuple(np.array(kinematic_matrix(X[0], X[1])) @ np.asarray(X_dot))
    out = compute_control(X, X_dot, w, r, r_dot, r_ddot, (9.0, 9.0, 9.0), (0.0, 0.0, 0.0), c)
    e_dot = np.asarray(X_dot) - np.asarray(r_dot)
    want = desired_acceleration(c, out.e, e_dot, r_ddot)
    # solving the 3x3 systems in the test loses ~cond(I P_X) * 1e-16 relative; 1e-9 leaves room for |theta| =
    # 1.2
    np.testing.assert_allclose(euler_acceleration(p, X, X_dot, out.U_cmd), want, rtol=1e-9, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(X=angles, X_dot=rates, r=angles, d=rates)
def test_law20_with_the_true_D_follows_the_sliding_law(X, X_dot, r, d):
    """D = F x2 + d (Sect. 3.2): with z3 = D exactly, law (20) gives the closed loop of (15) without d."""
    p = ControllerParams(use_eso=True)
    c = law_constants(p)
    w = tuple(np.array(kinematic_matrix(X[0], X[1])) @ np.asarray(X_dot))
    D = reference.drift_acceleration(p, X, X_dot, w) + np.asarray(d)
    out = compute_control(X, X_dot, w, r, (0.0,) * 3, (0.0,) * 3, tuple(D), (0.0,) * 3, c)
    want = desired_acceleration(c, out.e, X_dot, (0.0,) * 3)
    got = euler_acceleration(p, X, X_dot, out.U_cmd, d=np.asarray(d))
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_F_and_B_are_eq8_matrices():
    """F x2 and B U against F = -(I P)^-1 (Omega I P + I P'), B = (I P)^-1 built with numpy from eq. (8).

    F x2 = -B (B^-1 F x2): the law's unrolled drift moment, mapped back through the law's B.
    """
    p = ControllerParams()
    c = law_constants(p)
    rng = np.random.default_rng(8)
    I = reference.inertia(p)
    for _ in range(20):
        X, X_dot, omega, U = (
            rng.uniform(-1, 1, 3),
            rng.uniform(-2, 2, 3),
            rng.uniform(-2, 2, 3),
            rng.normal(0, 1e6, 3),
        )
        P = np.array(kinematic_matrix(X[0], X[1]))
        P_dot = np.array(kinematic_matrix_rate(X[0], X[1], X_dot[0], X_dot[1]))
        Omega = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
        F = -np.linalg.solve(I @ P, Omega @ I @ P + I @ P_dot)
        M = drift_moment(tuple(X), tuple(X_dot), tuple(omega), c)
        np.testing.assert_allclose(
            control_acceleration((-M[0], -M[1], -M[2]), X[0], X[1], c), F @ X_dot, rtol=1e-10, atol=1e-12
        )
        np.testing.assert_allclose(
            control_acceleration(tuple(U), X[0], X[1], c), np.linalg.solve(I @ P, U), rtol=1e-10, atol=1e-12
        )


def test_kinematic_matrix_rate_is_the_time_derivative():
    X, X_dot, dt = np.array([0.3, -0.4, 1.0]), np.array([0.7, -0.2, 0.5]), 1e-6
    fd = (np.array(kinematic_matrix(*(X + dt * X_dot)[:2])) - np.array(kinematic_matrix(*(X - dt * X_dot)[:2]))) / (
        2 * dt
    )
    # central difference error ~ dt^2 |P'''| ~ 1e-12, rounding ~ 1e-16 / dt = 1e-10
    np.testing.assert_allclose(kinematic_matrix_rate(X[0], X[1], X_dot[0], X_dot[1]), fd, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    e=st.floats(-50.0, 50.0),
    e_dot=st.floats(-50.0, 50.0),
    law=st.sampled_from([0, 1, 2]),
    sigma=st.sampled_from([0.0, 0.8]),
)
def test_law_acceleration_realises_the_reaching_law14(e, e_dot, law, sigma):
    """Plugging the law's e'' into ds/dt gives -(h/(beta g)) Q1 epsilon sw(s): eq. (15) derived from (14)."""
    sg = surface_gains(law, 1.0, 1.0, 1.0, 13, 11, 11, 9)
    s, e_ddot = channel_law(e, e_dot, 20.0, sigma, sg)
    sw = s / (abs(s) + sigma) if sigma else float(np.sign(s))
    want = -sg.k_reach * abs(e_dot) ** (sg.p - 1.0) * 20.0 * sw
    scale = abs(e_dot) * (1 + sg.q * abs(e) ** (sg.q - 1) + sg.p * abs(e) ** (sg.p - 1)) + abs(want) + 1e-300
    assert surface_rate(e, e_dot, e_ddot, sg) == pytest.approx(want, abs=1e-12 * scale)


def test_law_matches_eq15_as_printed():
    """The derived law equals the bracket of (15) as printed (no factor missing or extra).

    Bracket: (beta g/h) e'^(2-h/g) + (beta gamma m/n) Q3 e'^(2-h/g) + alpha beta Q2 e'^(2-h/g) + eps sgn(s).
    """
    alpha, beta, gamma, h, g, m, n, eps = 0.7, 1.3, 0.4, 13, 11, 11, 9, 20.0
    sg = surface_gains(2, alpha, beta, gamma, h, g, m, n)
    for e, e_dot in [(0.3, -0.8), (-2.0, 1.5), (1.7, 0.0), (0.0, -3.0)]:
        q2, q3 = abs(e) ** (h / g - 1), abs(e) ** (m * h / (n * g) - 1)
        ed_pow = math.copysign(abs(e_dot) ** (2 - h / g), e_dot)
        s = sliding_surface(e, e_dot, sg)
        printed = (
            beta * g / h * ed_pow + beta * gamma * m / n * q3 * ed_pow + alpha * beta * q2 * ed_pow + eps * np.sign(s)
        )
        assert channel_law(e, e_dot, eps, 0.0, sg)[1] == pytest.approx(-printed, rel=1e-14, abs=1e-14)


def test_law_choice_drops_the_right_terms():
    e, e_dot = 0.4, -0.3
    base = {law: surface_gains(law, 1.0, 1.0, 1.0, 13, 11, 11, 9) for law in (0, 1, 2)}
    other = {law: surface_gains(law, 5.0, 1.0, 7.0, 13, 11, 11, 9) for law in (0, 1, 2)}
    assert channel_law(e, e_dot, 20, 0.8, base[0]) == channel_law(e, e_dot, 20, 0.8, other[0])  # NTSM: only beta
    fntsm_gamma = surface_gains(1, 1.0, 1.0, 7.0, 13, 11, 11, 9)
    assert channel_law(e, e_dot, 20, 0.8, base[1]) == channel_law(e, e_dot, 20, 0.8, fntsm_gamma)  # gamma = 0
    assert sliding_surface(e, e_dot, base[0]) == pytest.approx(e + math.copysign(abs(e_dot) ** (13 / 11), e_dot))


def test_error_scale_scales_the_surface_not_the_physics():
    """s is the surface of k e (k = error_scale); e is reported in rad; U follows r'' + e''_s/k."""
    X, X_dot, r = (0.05, 0.1, -0.02), (0.01, -0.03, 0.0), (0.0, 0.08, 0.0)
    for k in (1.0, DEG):
        c = law_constants(ControllerParams(error_scale=k))
        out = compute_control(X, X_dot, X_dot, r, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, c)
        np.testing.assert_allclose(out.e, np.subtract(X, r), atol=1e-16)
        for i in range(3):
            assert out.s[i] == pytest.approx(sliding_surface(k * (X[i] - r[i]), k * X_dot[i], c.sg), rel=1e-15)


def test_observer_acceleration_uses_achieved_or_commanded_moment():
    X, X_dot, r = (0.1, 0.05, 0.2), (0.02, -0.01, 0.03), (0.0, 0.1, 0.0)
    U_ach = (1.0e5, -2.0e5, 3.0e4)
    for measured in (True, False):
        c = law_constants(ControllerParams(eso_input_measured=measured))
        out = compute_control(X, X_dot, X_dot, r, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, U_ach, c)
        moment = U_ach if measured else out.U_cmd
        np.testing.assert_allclose(out.a, control_acceleration(moment, X[0], X[1], c), rtol=1e-15)


def test_errors_wrap_to_the_short_way_round():
    assert wrap_angle(3.1 - (-3.1)) == pytest.approx(6.2 - 2 * math.pi, abs=1e-15)
    assert wrap_angle(-0.2) == -0.2  # in range: untouched (no rounding of small errors near zero)
    assert wrap_angle(1e-300) == 1e-300
    c = law_constants(ControllerParams())
    out = compute_control(
        (0.0, 0.0, 3.1),
        (0.0,) * 3,
        (0.0,) * 3,
        (0.0, 0.0, -3.1),
        (0.0,) * 3,
        (0.0,) * 3,
        (0.0,) * 3,
        (0.0,) * 3,
        c,
    )
    assert out.e[2] == pytest.approx(6.2 - 2 * math.pi, abs=1e-12)


def test_theta_at_90_deg_is_reported_not_divided_by_zero():
    c = law_constants(ControllerParams())
    with pytest.raises(SingularAttitudeError, match="theta"):
        compute_control(
            (0.0, math.pi / 2, 0.0),
            (0.0,) * 3,
            (0.0,) * 3,
            (0.0,) * 3,
            (0.0,) * 3,
            (0.0,) * 3,
            (0.0,) * 3,
            (0.0,) * 3,
            c,
        )


def test_inlined_channel_law_is_the_paper_law_with_real_odd_powers():
    """``channel_law`` (surface, odd powers, switching and bracket inlined, exponents precomputed as floats) against
    ``reference.surfaces.channel_law_odd`` (every power through ``odd_pow``) on random errors and parameters.

    Tolerance: the two differ only in how each exponent is rounded (h/g - 1 vs (h-g)/g: one ulp), which moves
    |x|^p by |p ln|x|| ulp, at most ~1e-13 relative for the |x| in 1e-6..1e2 drawn here; the sums that form s can
    cancel, so s is compared relative to its largest term.
    """
    rng = np.random.default_rng(14)
    powers_choice = [(13, 11, 11, 9), (5, 3, 7, 5), (19, 17, 9, 7), (7, 5, 3, 1)]
    for _ in range(3000):
        law = int(rng.integers(0, 3))
        gains = tuple(float(v) for v in rng.uniform(0.1, 3.0, 3))
        powers = powers_choice[int(rng.integers(len(powers_choice)))]
        e, e_dot = (float(np.copysign(10.0 ** rng.uniform(-6, 2), rng.uniform(-1, 1))) for _ in range(2))
        eps, sigma = float(rng.uniform(0.0, 30.0)), float(rng.choice([0.0, 0.8]))
        sg = surface_gains(law, *gains, *powers)
        s, e_ddot = channel_law(e, e_dot, eps, sigma, sg)
        s_ref, e_ddot_ref = channel_law_odd(e, e_dot, eps, sigma, law, gains, powers)
        terms = abs(e) + abs(e) ** sg.q * gains[2] + abs(e) ** sg.p * gains[0] + abs(e_dot) ** sg.p / gains[1]
        assert s == pytest.approx(s_ref, rel=1e-12, abs=1e-13 * terms)
        if sigma == 0.0 and abs(s_ref) < 1e-12 * terms:
            continue  # sgn(s) of a cancelling sum: either sign is a correct rounding
        bracket = abs(e_ddot) + eps + abs(e_dot) ** sg.p_rate * (1.0 + sg.k_q2 + sg.k_q3) * 10.0
        assert e_ddot == pytest.approx(e_ddot_ref, rel=1e-12, abs=1e-13 * bracket)


@pytest.mark.parametrize("use_eso", [False, True])
def test_unrolled_law_is_the_matrix_law_of_eq8(use_eso):
    """``compute_control``'s U against ``reference.controller.control_moment``: B^-1 (X''_des - F x2) for law (15),
    B^-1 (X''_des - D_hat) for law (20), with X''_des = r'' + e''_s / k from the same channel law.

    Tolerance: numpy solves a 3x3 system with cond(I P_X) <= ~1e2 for |theta| <= 1.2 rad, so the matrix form
    carries ~1e-14 relative rounding of the moment's size (1e5..1e7 N m); 1e-10 of that bounds it with margin.
    """
    p = ControllerParams(use_eso=use_eso, eso_input_measured=False)  # a = B U_cmd, checked below
    c = law_constants(p)
    rng = np.random.default_rng(15 + use_eso)
    for _ in range(300):
        X = tuple(float(v) for v in rng.uniform(-1.2, 1.2, 3))
        X_dot, omega, r, r_dot, r_ddot, D_hat = (tuple(float(v) for v in rng.uniform(-2, 2, 3)) for _ in range(6))
        out = compute_control(X, X_dot, omega, r, r_dot, r_ddot, D_hat, (0.0,) * 3, c)
        e_dot = np.subtract(X_dot, r_dot)
        want = reference.control_moment(
            p, X, X_dot, omega, desired_acceleration(c, out.e, e_dot, r_ddot), D_hat if use_eso else None
        )
        scale = float(np.max(np.abs(want)))
        np.testing.assert_allclose(out.U_cmd, want, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(
            out.a, reference.control_acceleration(p, X, out.U_cmd), rtol=1e-10, atol=1e-12 * scale / p.Iz
        )
