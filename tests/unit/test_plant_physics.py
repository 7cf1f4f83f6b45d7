"""Physics invariants of the plant core: eq. (1) as printed, its classic limit, conservation, eqs. (6)-(8)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from reference.kinematics import euler_rates
from reference.kinematics import kinematic_matrix as euler_matrix
from reference.plant import derivatives_composed, euler_accelerations, forces_moments, outputs_dict

from fmus.plant.dynamics import derivatives, make_dynamics_constants, skew
from fmus.plant.model import build_model, rk4_step
from fmus.plant.params import AircraftParams, inertia_tensor


def random_state(rng, model) -> list[float]:
    """A flying state near trim with sizeable angles and rates (theta well inside +/-90 deg)."""
    from fmus.plant.model import initial_state

    x = list(initial_state(model).x)
    x[0] += rng.uniform(-20, 20)
    x[1] = rng.uniform(-10, 10)
    x[2] += rng.uniform(-8, 8)
    x[3:6] = rng.uniform(-0.5, 0.5, 3)
    x[6] = rng.uniform(-1.0, 1.0)
    x[7] = rng.uniform(-0.8, 0.8)
    x[8] = rng.uniform(-3, 3)
    x[11] += rng.uniform(-500, 500)
    return x


def random_deflections(rng) -> list[float]:
    return list(rng.uniform(-0.3, 0.3, 6))


@pytest.fixture(scope="module")
def uncertain_params():
    # Section 4's uncertainty at its boundary values, acting from t = 0
    return AircraftParams(k_I=0.3, k_C=-0.3, dx_cg=0.78, dy_cg=0.156, dz_cg=0.156, t_uncertainty=0.0)


def test_derivatives_reproduce_eq1_as_printed(uncertain_params):
    """Eq. (1): [V_dot; w_dot] = M^-1 ({F; M} - [[m W, -m W D], [m W D, W I - m V D]] [V; w]), W = Omega."""
    p = uncertain_params
    model = build_model(p)
    k = model.uncertain
    rng = np.random.default_rng(1)
    m = p.m
    D = np.array(skew((p.dx_cg, p.dy_cg, p.dz_cg)))
    inertia = np.array(inertia_tensor(p, 1.0 + p.k_I))
    mass = np.block([[m * np.eye(3), -m * D], [m * D, inertia]])
    for _ in range(20):
        x, d = random_state(rng, model), random_deflections(rng)
        Vb, w = np.array(x[0:3]), np.array(x[3:6])
        Om, Vs = np.array(skew(w)), np.array(skew(Vb))
        coupling = np.block([[m * Om, -m * Om @ D], [m * Om @ D, Om @ inertia - m * Vs @ D]])
        FM = np.array(forces_moments(x, d, k))
        expected = np.linalg.solve(mass, FM - coupling @ np.concatenate([Vb, w]))
        got = np.array(derivatives(0.0, x, d, k)[0:6])
        # both sides are O(1..10) m/s^2 and rad/s^2 computed in different orders: rounding ~1e-13
        assert_allclose(got, expected, rtol=1e-10, atol=1e-11)


def test_gravity_acts_at_the_true_cg(uncertain_params):
    """With aero and thrust off, the moment about the reference point is r x m g_b (r: CG offset)."""
    p = AircraftParams(
        aero_on=False, thrust_on=False, dx_cg=0.78, dy_cg=0.156, dz_cg=0.156, t_uncertainty=0.0
    )
    k = build_model(p).uncertain
    x = [170.0, 0.0, 10.0, 0.0, 0.0, 0.0, 0.2, 0.1, 0.0, 0.0, 0.0, 12000.0]
    F = np.array(forces_moments(x, [0.0] * 6, k))
    phi, theta = 0.2, 0.1
    g_b = p.g_0 * np.array([-np.sin(theta), np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)])
    assert_allclose(F[:3], p.m * g_b, rtol=1e-14)
    assert_allclose(F[3:], np.cross([p.dx_cg, p.dy_cg, p.dz_cg], p.m * g_b), rtol=1e-14)


def test_zero_cg_offset_gives_classic_decoupled_equations():
    """r = 0: V_dot = F/m - w x V and w_dot = I^-1 (M - w x I w) (Euler's equations), all forces on."""
    p = AircraftParams()
    model = build_model(p)
    k = model.nominal
    inertia = np.array(inertia_tensor(p))
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, d = random_state(rng, model), random_deflections(rng)
        V, w = np.array(x[0:3]), np.array(x[3:6])
        FM = np.array(forces_moments(x, d, k))
        V_dot = FM[:3] / p.m - np.cross(w, V)
        w_dot = np.linalg.solve(inertia, FM[3:] - np.cross(w, inertia @ w))
        got = derivatives(0.0, x, d, k)
        assert_allclose(got[0:3], V_dot, rtol=1e-10, atol=1e-11)
        assert_allclose(got[3:6], w_dot, rtol=1e-10, atol=1e-12)


def _body_to_ned(phi, theta, psi) -> np.ndarray:
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )


def _invariants(x, p, r, inertia):
    """Inertial linear momentum, angular momentum about the inertial origin, kinetic energy of a free body."""
    V, w = np.array(x[0:3]), np.array(x[3:6])
    R = _body_to_ned(*x[6:9])
    pos = np.array([x[9], x[10], -x[11]])
    P_b = p.m * (V - np.cross(r, w))
    H_b = inertia @ w + p.m * np.cross(r, V)
    P = R @ P_b
    H = R @ H_b + np.cross(pos, P)
    D = np.array(skew(r))
    mass = np.block([[p.m * np.eye(3), -p.m * D], [p.m * D, inertia]])
    z = np.concatenate([V, w])
    return P, H, 0.5 * z @ mass @ z


@pytest.mark.parametrize("r_cg", [(0.0, 0.0, 0.0), (0.78, 0.156, 0.156)], ids=["no_offset", "cg_offset"])
def test_torque_free_motion_conserves_momentum_and_energy(r_cg):
    """Aero, gravity, thrust off: P, H (inertial) and kinetic energy stay constant over 10 s (RK4, 1 ms)."""
    p = AircraftParams(
        aero_on=False, gravity_on=False, thrust_on=False, dx_cg=r_cg[0], dy_cg=r_cg[1], dz_cg=r_cg[2],
        I_xy=20000.0, I_yz=-15000.0, t_uncertainty=0.0,
    )  # fmt: skip
    k = make_dynamics_constants(p, thrust=0.0, uncertain=True)
    inertia = np.array(k.inertia)
    # rates that tumble the body (all three axes, intermediate axis included) while |theta| stays < 80 deg
    x = [150.0, 5.0, 10.0, 0.25, 0.08, -0.12, 0.1, 0.2, 0.3, 0.0, 0.0, 12000.0]
    d = [0.0] * 6
    P0, H0, E0 = _invariants(x, p, np.array(r_cg), inertia)
    w0 = np.array(x[3:6])
    theta_max = 0.0
    for i in range(10000):
        x = rk4_step(i * 1e-3, x, 1e-3, d, d, d, k)
        theta_max = max(theta_max, abs(x[7]))
    P1, H1, E1 = _invariants(x, p, np.array(r_cg), inertia)
    assert theta_max < np.radians(80)  # Euler angles (and so position) stay well-conditioned
    # the conservation criterion is 1e-6 relative; RK4 at 1 ms on 0.3 rad/s rotation is ~1e-12, so 1e-6 has margin
    assert abs(E1 - E0) <= 1e-6 * E0
    assert np.linalg.norm(P1 - P0) <= 1e-6 * np.linalg.norm(P0)
    assert np.linalg.norm(H1 - H0) <= 1e-6 * np.linalg.norm(H0)
    # not trivially constant: the body rates (body-frame momentum) change substantially meanwhile
    assert np.linalg.norm(np.array(x[3:6]) - w0) > 0.05


def test_euler_kinematics_eq6():
    """omega = P_X X_dot (eq. 6) and X_ddot solves omega_dot = P_X_dot X_dot + P_X X_ddot."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        phi, theta = rng.uniform(-1.5, 1.5), rng.uniform(-1.4, 1.4)
        w, w_dot = rng.normal(size=3), rng.normal(size=3)
        X_dot = np.array(euler_rates(phi, theta, *w))
        assert_allclose(np.array(euler_matrix(phi, theta)) @ X_dot, w, rtol=1e-12, atol=1e-12)
        X_ddot = np.array(euler_accelerations(phi, theta, *X_dot, w_dot))
        # P_X_dot by central differences along the motion (step 1e-6 s: error ~1e-11)
        eps = 1e-6
        P_plus = np.array(euler_matrix(phi + eps * X_dot[0], theta + eps * X_dot[1]))
        P_minus = np.array(euler_matrix(phi - eps * X_dot[0], theta - eps * X_dot[1]))
        P_dot = (P_plus - P_minus) / (2 * eps)
        assert_allclose(
            P_dot @ X_dot + np.array(euler_matrix(phi, theta)) @ X_ddot, w_dot, rtol=1e-7, atol=1e-7
        )


def _F_matrix(phi, theta, X_dot, inertia):
    """F = -(I P_X)^-1 (Omega I P_X + I P_X_dot), eq. (8), by numpy."""
    P = np.array(euler_matrix(phi, theta))
    w = P @ X_dot
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    pd, td = X_dot[0], X_dot[1]
    P_dot = np.array(
        [
            [0, 0, -ct * td],
            [0, -sf * pd, -st * td * sf + ct * cf * pd],
            [0, -cf * pd, -st * td * cf - ct * sf * pd],
        ]
    )
    IP = inertia @ P
    return -np.linalg.solve(IP, np.array(skew(w)) @ IP + inertia @ P_dot), IP


def test_lumped_disturbance_is_F_xdot_without_uncertainty():
    """No uncertainty and U_ach = actual moment: D = F X_dot exactly (eqs. 8 and 16: D = F x2 + d, d = 0)."""
    model = build_model(AircraftParams())
    inertia = np.array(model.nominal.inertia)
    rng = np.random.default_rng(4)
    from fmus.plant.model import PlantState

    for _ in range(20):
        x, d = random_state(rng, model), random_deflections(rng)
        out = outputs_dict(model, PlantState(tuple(x), tuple(d)), 0.0)
        X_dot = np.array([out["phi_dot"], out["theta_dot"], out["psi_dot"]])
        F, _ = _F_matrix(x[6], x[7], X_dot, inertia)
        D = np.array([out["D_phi"], out["D_theta"], out["D_psi"]])
        assert_allclose(D, F @ X_dot, rtol=1e-9, atol=1e-10)


def test_lumped_disturbance_matches_d_of_eq8(uncertain_params):
    """With k_I, k_C and the CG offset: D - F X_dot is d(t) of eq. (8) with U = U_ach, Delta U = M_true - U.

    d = (I P_X)^-1 [dU - k_I/(1+k_I) (U + dU) - (m Omega D)^T V_b/(1+k_I) - m D V_dot/(1+k_I)], nominal I.
    """
    p = uncertain_params
    model = build_model(p)
    inertia = np.array(model.nominal.inertia)
    D_cg = np.array(skew((p.dx_cg, p.dy_cg, p.dz_cg)))
    rng = np.random.default_rng(5)
    from fmus.plant.model import PlantState

    for _ in range(20):
        x, d = random_state(rng, model), random_deflections(rng)
        out = outputs_dict(model, PlantState(tuple(x), tuple(d)), 1.0)
        X_dot = np.array([out["phi_dot"], out["theta_dot"], out["psi_dot"]])
        F, IP = _F_matrix(x[6], x[7], X_dot, inertia)
        U = np.array([out["L_ach"], out["M_ach"], out["N_ach"]])
        M_true = np.array(forces_moments(x, d, model.uncertain)[3:])
        dU = M_true - U
        V_b = np.array(x[0:3])
        V_dot = np.array(derivatives(1.0, x, d, model.uncertain)[0:3])
        Om = np.array(skew(x[3:6]))
        kI = p.k_I
        bracket = (
            dU
            - kI / (1 + kI) * (U + dU)
            - (p.m * Om @ D_cg).T @ V_b / (1 + kI)
            - p.m * D_cg @ V_dot / (1 + kI)
        )
        d_eq8 = np.linalg.solve(IP, bracket)
        D = np.array([out["D_phi"], out["D_theta"], out["D_psi"]])
        assert_allclose(D - F @ X_dot, d_eq8, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("variant", ["nominal", "uncertain", "aero_off"])
def test_inlined_derivatives_are_the_composed_physics(variant, uncertain_params):
    """``derivatives`` (forces, moments, coefficients and the 6x6 product inlined) against
    ``reference.plant.derivatives_composed`` (``forces_moments``, numpy M^-1 f, P_X^-1 of eq. 6) on random states.

    Tolerance: the two group the same products differently (QS b k_C Cl vs QS (b (k_C Cl)), numpy's dot for the
    6x6 product); every term is a few ulp off, and the accelerations are differences of forces ~1e5 N over
    masses ~1e5 kg, so 1e-12 of the largest derivative of each state bounds the rounding.
    """
    p = {"nominal": AircraftParams(), "uncertain": uncertain_params}.get(variant)
    model = build_model(p or AircraftParams(aero_on=False, thrust_on=False))
    k = model.uncertain if variant == "uncertain" else model.nominal
    rng = np.random.default_rng(21)
    got, want = [], []
    for _ in range(200):
        x, d = random_state(rng, model), random_deflections(rng)
        got.append(derivatives(0.0, x, d, k))
        want.append(derivatives_composed(0.0, x, d, k))
    got, want = np.array(got), np.array(want)
    assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want), axis=0).max())


def test_unrolled_rk4_is_the_textbook_rk4():
    """``model.rk4_step`` unrolls the 12-state RK4 update; the same operations in the same order as
    ``reference.plant.rk4_step``'s loop, so equal to the last bit."""
    from reference.plant import rk4_step as rk4_reference

    model = build_model(AircraftParams())
    rng = np.random.default_rng(22)
    for _ in range(50):
        x, d0, d1 = random_state(rng, model), random_deflections(rng), random_deflections(rng)
        d_mid = [0.5 * (a + b) for a, b in zip(d0, d1, strict=True)]
        h = float(rng.uniform(1e-4, 1e-2))
        k = model.nominal
        assert rk4_step(0.3, x, h, d0, d_mid, d1, k) == rk4_reference(0.3, x, h, d0, d_mid, d1, k)
