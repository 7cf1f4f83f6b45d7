"""The plant's physics composed from separate functions: the reference for the inlined ``fmus.plant`` code.

The FMU runs ``fmus.plant.dynamics.derivatives``, ``fmus.plant.model.outputs`` and
``fmus.plant.allocation.allocate_moments`` with the aerodynamic coefficients, forces and moments, air data,
Euler accelerations and the lumped disturbance inlined for speed, so it ships none of those as functions.
Here they are separate, readable functions (:func:`aero_coefficients`, :func:`forces_moments`,
:func:`derivatives_composed`, :func:`air_data`, :func:`bare_moment_coefficients`,
:func:`surface_moment_coefficients`, :func:`euler_accelerations`, :func:`lumped_disturbance`), composed
into :func:`outputs_composed` and :func:`allocate_composed` as the FMU's code was written before the
inlining. ``tests/unit/test_plant_physics.py``, ``test_plant_aero.py``, ``test_plant_allocation.py`` and
``tests/integration/test_golden_trajectory.py`` hold the FMU's code to them. Eqs. (1)-(8) and (16) of the
paper; the coefficients and conventions are in ``docs/aircraft-data.md``.
"""

from __future__ import annotations

import math

import numpy as np

from fmus.plant.aero import AeroConstants
from fmus.plant.allocation import AllocatorTables, allocation_bounds, redistribute_passes, surfaces_from_virtual
from fmus.plant.atmosphere import density
from fmus.plant.dynamics import DynamicsConstants, derivatives
from fmus.plant.kinematics import euler_rates, rate_product
from fmus.plant.model import OUTPUT_NAMES, PlantModel, PlantState, constants_at, outputs

from .kinematics import kinematic_matrix_inverse

_sin, _cos, _sqrt, _atan2, _asin = math.sin, math.cos, math.sqrt, math.atan2, math.asin


def aero_coefficients(alpha, beta, p_hat, q_hat, r_hat, d, a: AeroConstants):
    """All six coefficients (C_L, C_D, C_Y, Cl, Cm, Cn) at one state; moments include ``a.moment_scale``.

    C_L = C_L0 + C_Lalpha alpha + C_Lq q_hat + sum C_L,i d_i;
    C_D = C_D0 + K_D C_L^2 + CD_dr (|d_drl| + |d_drr|);  C_Y = CY_beta beta + CY_p p_hat + CY_r r_hat;
    moments = bare + surfaces (:func:`bare_moment_coefficients` and :func:`surface_moment_coefficients` in one
    sum, as ``fmus.plant.dynamics.derivatives`` inlines them: a unit test keeps them equal).
    """
    (
        _,
        _,
        _,
        C_L0,
        C_Lalpha,
        C_Lq,
        C_D0,
        K_D,
        CY_beta,
        CY_p,
        CY_r,
        Cl_beta,
        Cl_p,
        Cl_r,
        Cm_0,
        Cm_alpha,
        Cm_q,
        Cn_beta,
        Cn_p,
        Cn_r,
        CL_ie,
        CL_oe,
        Cm_ie,
        Cm_oe,
        Cl_ie,
        Cl_oe,
        Cn_ie,
        Cn_oe,
        Cl_dr,
        Cn_dr,
        CD_dr,
        k,
    ) = a
    ie_l, ie_r, oe_l, oe_r, dr_l, dr_r = d
    sym_ie, sym_oe = ie_l + ie_r, oe_l + oe_r
    dif_ie, dif_oe = ie_l - ie_r, oe_l - oe_r
    open_l, open_r = abs(dr_l), abs(dr_r)
    dr = open_l - open_r
    CL = C_L0 + C_Lalpha * alpha + C_Lq * q_hat + CL_ie * sym_ie + CL_oe * sym_oe
    CD = C_D0 + K_D * CL * CL + CD_dr * (open_l + open_r)
    CY = CY_beta * beta + CY_p * p_hat + CY_r * r_hat
    Cl = k * (Cl_beta * beta + Cl_p * p_hat + Cl_r * r_hat + Cl_ie * dif_ie + Cl_oe * dif_oe + Cl_dr * dr)
    Cm = k * (Cm_0 + Cm_alpha * alpha + Cm_q * q_hat + Cm_ie * sym_ie + Cm_oe * sym_oe)
    Cn = k * (Cn_beta * beta + Cn_p * p_hat + Cn_r * r_hat + Cn_ie * dif_ie + Cn_oe * dif_oe + Cn_dr * dr)
    return CL, CD, CY, Cl, Cm, Cn


def forces_moments(x, d, k: DynamicsConstants) -> tuple[float, float, float, float, float, float]:
    """External force F (body axes, N) and moment M_O about the body-axes origin (N.m): aero, thrust, gravity.

    Aerodynamic force: drag along -V, lift normal to V in the body x-z plane, side force along body y.
    """
    u, v, w, p, q, r, phi, theta = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    Fx = k.thrust
    Fy = Fz = L = M = N = 0.0
    if k.aero_on:
        a = k.aero
        vxz2 = u * u + w * w
        V2 = vxz2 + v * v
        V = _sqrt(V2)
        vxz = _sqrt(vxz2)
        half = 0.5 / V
        CL, CD, CY, Cl, Cm, Cn = aero_coefficients(
            _atan2(w, u), _asin(v / V), p * a.b * half, q * a.c_A * half, r * a.b * half, d, a
        )
        QS = 0.5 * density(x[11]) * V2 * a.S
        ca, sa, cb, sb = u / vxz, w / vxz, vxz / V, v / V
        Fx += QS * (CL * sa - CD * ca * cb)
        Fy = QS * (CY - CD * sb)
        Fz = QS * (-CL * ca - CD * sa * cb)
        L, M, N = QS * a.b * Cl, QS * a.c_A * Cm, QS * a.b * Cn
    if k.g:
        mg = k.m * k.g
        cth = _cos(theta)
        gx, gy, gz = -mg * _sin(theta), mg * _sin(phi) * cth, mg * _cos(phi) * cth
        Fx += gx
        Fy += gy
        Fz += gz
        dx, dy, dz = k.r_cg
        L += dy * gz - dz * gy
        M += dz * gx - dx * gz
        N += dx * gy - dy * gx
    return Fx, Fy, Fz, L, M, N


def derivatives_composed(t: float, x, d, k: DynamicsConstants) -> np.ndarray:
    """dx/dt of eq. (1) and eq. (6), shape (12,), composed: :func:`forces_moments`, M^-1 f, P_X^-1 omega.

    Same state, deflections and constants as ``fmus.plant.dynamics.derivatives`` (see its docstring); with the
    CG offset r, P = m (V - r x omega), H = I omega + m r x V and f = [F - omega x P; M_O - omega x H - V x P].
    """
    x = np.asarray(x, dtype=float)
    V, w, r = x[0:3], x[3:6], np.asarray(k.r_cg)
    FM = np.array(forces_moments(x, d, k))
    P = k.m * (V - np.cross(r, w))
    H = np.array(k.inertia) @ w + k.m * np.cross(r, V)
    f = np.concatenate([FM[:3] - np.cross(w, P), FM[3:] - np.cross(w, H) - np.cross(V, P)])
    acc = np.array(k.mass_matrix_inv) @ f
    phi, theta, psi = x[6:9]
    X_dot = np.array(kinematic_matrix_inverse(phi, theta)) @ w
    cf, sf, ct, st, cp, sp = _cos(phi), _sin(phi), _cos(theta), _sin(theta), _cos(psi), _sin(psi)
    body_to_ned = np.array(
        [
            [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
            [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
            [-st, sf * ct, cf * ct],
        ]
    )
    v_ned = body_to_ned @ V
    return np.concatenate([acc, X_dot, v_ned[:2], [-v_ned[2]]])


# ------------------------------------------------------- the small functions the FMU's hot paths inline
# Moved here from fmus/plant (the FMU never called them as functions); their operations and their order are
# exactly those of the inlined code, so the compositions below equal it to the last bit.


def air_data(x) -> tuple[float, float, float, float]:
    """Airspeed V [m/s], angle of attack alpha and sideslip beta [rad], dynamic pressure Q [Pa] (no wind).

    x : sequence of 12 floats, the state (``fmus.plant.dynamics.STATE_NAMES``).
    """
    u, v, w = x[0], x[1], x[2]
    V2 = u * u + v * v + w * w
    V = _sqrt(V2)
    return V, _atan2(w, u), _asin(v / V), 0.5 * density(x[11]) * V2


def bare_moment_coefficients(alpha, beta, p_hat, q_hat, r_hat, a: AeroConstants) -> tuple[float, float, float]:
    """Bare-airframe (surfaces at zero) moment coefficients (Cl, Cm, Cn), times ``a.moment_scale``, eqs. (3)-(4).

    alpha, beta [rad]; p_hat = p b/2V, q_hat = q c_A/2V, r_hat = r b/2V [rad].
    """
    k = a.moment_scale
    return (
        k * (a.Cl_beta * beta + a.Cl_p * p_hat + a.Cl_r * r_hat),
        k * (a.Cm_0 + a.Cm_alpha * alpha + a.Cm_q * q_hat),
        k * (a.Cn_beta * beta + a.Cn_p * p_hat + a.Cn_r * r_hat),
    )


def surface_moment_coefficients(d, a: AeroConstants) -> tuple[float, float, float]:
    """Moment coefficients (Cl, Cm, Cn) of the six surfaces ``d`` [rad] (``SURFACES``), times moment_scale."""
    ie_l, ie_r, oe_l, oe_r, dr_l, dr_r = d
    dr = abs(dr_l) - abs(dr_r)
    k = a.moment_scale
    return (
        k * (a.Cl_ie * (ie_l - ie_r) + a.Cl_oe * (oe_l - oe_r) + a.Cl_dr * dr),
        k * (a.Cm_ie * (ie_l + ie_r) + a.Cm_oe * (oe_l + oe_r)),
        k * (a.Cn_ie * (ie_l - ie_r) + a.Cn_oe * (oe_l - oe_r) + a.Cn_dr * dr),
    )


def euler_accelerations(phi, theta, phi_dot, theta_dot, psi_dot, omega_dot) -> tuple[float, float, float]:
    """X_ddot = P_X^-1 (omega_dot - P_X_dot X_dot), from differentiating eq. (6) [rad/s^2].

    phi, theta [rad]; phi_dot, theta_dot, psi_dot [rad/s]; omega_dot : 3 floats, body accelerations [rad/s^2].
    """
    sphi, cphi, sth, cth = _sin(phi), _cos(phi), _sin(theta), _cos(theta)
    b1, b2, b3 = rate_product(sphi, cphi, sth, cth, phi_dot, theta_dot, psi_dot)
    return euler_rates(sphi, cphi, sth, cth, omega_dot[0] - b1, omega_dot[1] - b2, omega_dot[2] - b3)


def lumped_disturbance(x, X_ddot, moment_nominal, inertia_inv_nominal) -> tuple[float, float, float]:
    """True lumped disturbance D = X_ddot - B U, eq. (16), with B = (I_nom P_X)^-1 (eq. 8) [rad/s^2].

    ``moment_nominal`` is U [N.m]: the total moment of the *nominal* model (what the allocator and a flight
    computer know), here evaluated at the measured surface positions (``docs/prototype.md``: U_ach, not U_cmd);
    ``inertia_inv_nominal`` the (3, 3) nested tuples I_nom^-1 [1/(kg m^2)].
    """
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = inertia_inv_nominal
    U1, U2, U3 = moment_nominal
    w1 = j11 * U1 + j12 * U2 + j13 * U3
    w2 = j21 * U1 + j22 * U2 + j23 * U3
    w3 = j31 * U1 + j32 * U2 + j33 * U3
    phi, theta = x[6], x[7]
    b1, b2, b3 = euler_rates(_sin(phi), _cos(phi), _sin(theta), _cos(theta), w1, w2, w3)
    return X_ddot[0] - b1, X_ddot[1] - b2, X_ddot[2] - b3


def aero_moments(x, d, a: AeroConstants) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Bare-airframe and surface moments [N.m] about O at state ``x``, deflections ``d``: ((L, M, N),) * 2.

    With the nominal constants this is the allocator's model; with the true ones, L_ctrl etc. of the FMU.
    """
    V, alpha, beta, Q = air_data(x)
    half = 0.5 / V
    bare = bare_moment_coefficients(alpha, beta, x[3] * a.b * half, x[4] * a.c_A * half, x[5] * a.b * half, a)
    surf = surface_moment_coefficients(d, a)
    Sb, Sc = Q * a.S * a.b, Q * a.S * a.c_A
    return (Sb * bare[0], Sc * bare[1], Sb * bare[2]), (Sb * surf[0], Sc * surf[1], Sb * surf[2])


def outputs_composed(model: PlantModel, state: PlantState, t: float) -> tuple[float, ...]:
    """``fmus.plant.model.outputs`` as written before the inlining: the functions above composed.

    Same arguments and result (``OUTPUT_NAMES`` order, SI units); ``outputs`` must equal it bit for bit.
    """
    x, d = state.x, state.delta
    k = constants_at(model, t)
    xd = derivatives(t, x, d, k)
    X_ddot = euler_accelerations(x[6], x[7], xd[6], xd[7], xd[8], xd[3:6])
    V, alpha, beta, Q = air_data(x)
    u_ach = ctrl = (0.0, 0.0, 0.0)
    if model.nominal.aero_on:
        a = model.nominal.aero
        half = 0.5 / V
        bare = bare_moment_coefficients(alpha, beta, x[3] * a.b * half, x[4] * a.c_A * half, x[5] * a.b * half, a)
        surf = surface_moment_coefficients(d, a)
        Sb, Sc = Q * a.S * a.b, Q * a.S * a.c_A
        u_ach = (Sb * (bare[0] + surf[0]), Sc * (bare[1] + surf[1]), Sb * (bare[2] + surf[2]))
        kc = k.aero.moment_scale / a.moment_scale  # the true model differs from the nominal only by 1 + k_C
        ctrl = (kc * Sb * surf[0], kc * Sc * surf[1], kc * Sb * surf[2])
    D = lumped_disturbance(x, X_ddot, u_ach, model.nominal.inertia_inv)
    return (x[6], x[7], x[8], x[3], x[4], x[5], xd[6], xd[7], xd[8], x[0], x[1], x[2], V, alpha, beta, x[11],
            *d, *ctrl, *u_ach, *D, model.nominal.thrust, model.trim.delta_e)  # fmt: skip


def allocate_composed(moment_cmd, x, d_now, tab: AllocatorTables, h: float) -> tuple[float, ...]:
    """``fmus.plant.allocation.allocate_moments`` as written before the inlining (aero on).

    Air data and the bare-airframe moment as functions, and the redistribution from its first pass
    (``redistribute_passes``) where the FMU unrolls that pass; ``allocate_moments`` must equal it bit for bit.
    """
    a = tab.aero
    V, alpha, beta, Q = air_data(x)
    half = 0.5 / V
    bare = bare_moment_coefficients(alpha, beta, x[3] * a.b * half, x[4] * a.c_A * half, x[5] * a.b * half, a)
    QS = Q * a.S
    m = (moment_cmd[0] - QS * a.b * bare[0], moment_cmd[1] - QS * a.c_A * bare[1], moment_cmd[2] - QS * a.b * bare[2])
    e = [(j1 * m[0] + j2 * m[1] + j3 * m[2]) / Q - ti for (j1, j2, j3), ti in zip(tab.inertia_inv, tab.A_v_trim)]  # noqa: B905
    lo, hi = allocation_bounds(d_now, tab, h)
    return surfaces_from_virtual(redistribute_passes(*e, lo, hi, tab))


def outputs_dict(model: PlantModel, state: PlantState, t: float) -> dict[str, float]:
    """``fmus.plant.model.outputs`` as a name -> value dict."""
    return dict(zip(OUTPUT_NAMES, outputs(model, state, t), strict=True))


def rk4_step(t: float, x, h: float, d0, d_mid, d1, k: DynamicsConstants) -> tuple[float, ...]:
    """Classic RK4 of ``fmus.plant.dynamics.derivatives`` over [t, t + h] [s], deflections d0, d_mid, d1 at t,
    t + h/2, t + h: the textbook loop that ``fmus.plant.model.rk4_step`` unrolls over the 12 states."""

    def stage(c: float, kk) -> list[float]:
        return [xi + c * ki for xi, ki in zip(x, kk, strict=True)]

    k1 = derivatives(t, x, d0, k)
    k2 = derivatives(t + 0.5 * h, stage(0.5 * h, k1), d_mid, k)
    k3 = derivatives(t + 0.5 * h, stage(0.5 * h, k2), d_mid, k)
    k4 = derivatives(t + h, stage(h, k3), d1, k)
    h6 = h / 6.0
    return tuple(xi + h6 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True))
