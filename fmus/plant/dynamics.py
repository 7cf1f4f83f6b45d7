"""Rigid-body dynamics of eq. (1) with the CG-offset matrix D and Euler kinematics of eq. (6).

The lumped disturbance D(t) of eq. (16) is an output, computed in ``model.outputs``.

State vector ``x`` (12 floats): u, v, w [m/s] (velocity of the body-axes origin O, body axes), p, q, r
[rad/s], phi, theta, psi [rad] (Z-Y-X Euler angles), x_N, y_E [m] (north/east position of O), h [m]
(altitude). Deflections ``d`` (6 floats, rad) in the order of ``aero.SURFACES``.

Physics, derived from momentum (it reproduces eq. (1) term by term): with r = (dx_cg, dy_cg, dz_cg) the true
CG relative to O (the nominal CG, where the aerodynamic moments are referenced) and D = [r x] (eq. 1), the
linear momentum is P = m (V - r x omega) and the angular momentum about O is H = I omega + m r x V, so

    [m I3, -m D; m D, I] [V_dot; omega_dot] = [F - omega x P;  M_O - omega x H - V x P].

F = aerodynamic force + thrust (along body x, through O) + m g_b; M_O = aerodynamic moment + r x m g_b
(gravity acts at the true CG: with the shifted CG this is the dominant pitch disturbance). I is the tensor
about O. Everything per evaluation is plain float arithmetic (numpy only inverts the 6x6 matrix once, at
init).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from . import atmosphere, kinematics
from .aero import AeroConstants, make_aero_constants
from .params import AircraftParams, inertia_tensor

STATE_NAMES = ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "x_N", "y_E", "h")


class DynamicsConstants(NamedTuple):
    """Everything ``derivatives`` needs, precomputed from the parameters (one instance per model variant)."""

    m: float  # kg
    g: float  # m/s^2 (0 with gravity off)
    thrust: float  # N along body x (0 with thrust off)
    r_cg: tuple[float, float, float]  # m, true CG relative to O
    inertia: tuple[tuple[float, float, float], ...]  # kg m^2, tensor I about O, eq. (1)
    inertia_inv: tuple[tuple[float, float, float], ...]  # 1/(kg m^2)
    mass_matrix_inv: tuple[tuple[float, ...], ...]  # (6, 6): inverse of [m I3, -m D; m D, I]
    aero: AeroConstants
    aero_on: bool


def skew(v) -> list[list[float]]:
    """Cross-product matrix [v x], shape (3, 3): skew(r) is the paper's D, skew(omega) its Omega (eq. 1)."""
    x, y, z = v
    return [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]


def make_dynamics_constants(
    p: AircraftParams, thrust: float, uncertain: bool, scale: float = 1.0
) -> DynamicsConstants:
    """Constants of the nominal model (``uncertain`` False) or the true one with k_I, k_C and the CG offset.

    ``scale`` (0..1) multiplies k_I, k_C and the CG offset: the uncertainty part-way through its ramp
    (``t_uncertainty_ramp``). The 6x6 mass matrix of eq. (1) is inverted here with numpy.
    """
    import numpy as np

    k_I, k_C = (p.k_I, p.k_C) if uncertain else (0.0, 0.0)
    r = (p.dx_cg, p.dy_cg, p.dz_cg) if uncertain else (0.0, 0.0, 0.0)
    if scale != 1.0:
        k_I, k_C, r = scale * k_I, scale * k_C, (scale * r[0], scale * r[1], scale * r[2])
    inertia = inertia_tensor(p, 1.0 + k_I)
    D = np.array(skew(r))
    mass = np.block([[p.m * np.eye(3), -p.m * D], [p.m * D, np.array(inertia)]])
    return DynamicsConstants(
        m=p.m,
        g=p.g_0 if p.gravity_on else 0.0,
        thrust=thrust if p.thrust_on else 0.0,
        r_cg=tuple(float(c) for c in r),
        inertia=inertia,
        inertia_inv=_as_tuples(np.linalg.inv(np.array(inertia))),
        mass_matrix_inv=_as_tuples(np.linalg.inv(mass)),
        aero=make_aero_constants(p, 1.0 + k_C),
        aero_on=bool(p.aero_on),
    )


def _as_tuples(a) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in a)


def derivatives(t: float, x, d, k: DynamicsConstants) -> tuple[float, ...]:
    """State derivative of eq. (1) (translation and rotation coupled through D) and eq. (6) (Euler angles).

    Parameters
    ----------
    t : float
        Time [s] (unused: the model is autonomous; kept for the standard signature).
    x : sequence of 12 floats
        State, see ``STATE_NAMES``.
    d : sequence of 6 floats
        Actual surface deflections [rad], order ``aero.SURFACES``.
    k : DynamicsConstants
        Nominal or uncertain constants.

    Returns
    -------
    tuple of 12 floats
        dx/dt (a tuple rather than an ndarray: this is the per-step hot path).

    Notes
    -----
    The per-step hot path (4 evaluations per RK4 substep): the forces and moments (aerodynamic coefficients,
    thrust, gravity at the true CG) are inlined and the 6x6 product unrolled; the Euler rates come from
    ``kinematics.euler_rates`` (eq. 6). ``tests/reference/plant.py`` composes the same physics from separate
    functions (``forces_moments``, ``aero_coefficients``) and the unit tests hold this function to it and to
    eq. (1) as printed.
    """
    u, v, w, p, q, r, phi, theta, psi, _, _, h = x
    m, g, thrust, (dx, dy, dz), inertia, _, mass_matrix_inv, a, aero_on = k
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    if aero_on:
        (S, b, c_A, C_L0, C_Lalpha, C_Lq, C_D0, K_D, CY_beta, CY_p, CY_r, Cl_beta, Cl_p, Cl_r, Cm_0, Cm_alpha,
         Cm_q, Cn_beta, Cn_p, Cn_r, CL_ie, CL_oe, Cm_ie, Cm_oe, Cl_ie, Cl_oe, Cn_ie, Cn_oe, Cl_dr, Cn_dr, CD_dr,
         ks) = a  # fmt: skip
        vxz2 = u * u + w * w
        V2 = vxz2 + v * v
        V = math.sqrt(V2)
        vxz = math.sqrt(vxz2)
        alpha, beta = math.atan2(w, u), math.asin(v / V)
        half = 0.5 / V
        ph, qh, rh = p * b * half, q * c_A * half, r * b * half
        ie_l, ie_r, oe_l, oe_r, dr_l, dr_r = d
        sym_ie, sym_oe, dif_ie, dif_oe = ie_l + ie_r, oe_l + oe_r, ie_l - ie_r, oe_l - oe_r
        open_l, open_r = abs(dr_l), abs(dr_r)
        dr = open_l - open_r
        CL = C_L0 + C_Lalpha * alpha + C_Lq * qh + CL_ie * sym_ie + CL_oe * sym_oe
        CD = C_D0 + K_D * CL * CL + CD_dr * (open_l + open_r)
        CY = CY_beta * beta + CY_p * ph + CY_r * rh
        QS = 0.5 * atmosphere.density(h) * V2 * S
        ca, sa, cb, sb = u / vxz, w / vxz, vxz / V, v / V
        QSb, QSc = QS * b * ks, QS * c_A * ks
        Fx = QS * (CL * sa - CD * ca * cb) + thrust
        Fy = QS * (CY - CD * sb)
        Fz = QS * (-CL * ca - CD * sa * cb)
        L = QSb * (Cl_beta * beta + Cl_p * ph + Cl_r * rh + Cl_ie * dif_ie + Cl_oe * dif_oe + Cl_dr * dr)
        M = QSc * (Cm_0 + Cm_alpha * alpha + Cm_q * qh + Cm_ie * sym_ie + Cm_oe * sym_oe)
        N = QSb * (Cn_beta * beta + Cn_p * ph + Cn_r * rh + Cn_ie * dif_ie + Cn_oe * dif_oe + Cn_dr * dr)
    else:
        Fx, Fy, Fz, L, M, N = 0.0 + thrust, 0.0, 0.0, 0.0, 0.0, 0.0  # 0.0 + thrust: as before the inlining
    if g:  # gravity at the true CG: force m g_b and moment r x m g_b about O
        mg = m * g
        gx, gy, gz = -mg * sth, mg * sphi * cth, mg * cphi * cth
        Fx += gx
        Fy += gy
        Fz += gz
        L += dy * gz - dz * gy
        M += dz * gx - dx * gz
        N += dx * gy - dy * gx
    # P = m (V - r x omega), H = I omega + m r x V; right-hand side of eq. (1)
    Px = m * (u - (dy * r - dz * q))
    Py = m * (v - (dz * p - dx * r))
    Pz = m * (w - (dx * q - dy * p))
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = inertia
    Hx = i11 * p + i12 * q + i13 * r + m * (dy * w - dz * v)
    Hy = i21 * p + i22 * q + i23 * r + m * (dz * u - dx * w)
    Hz = i31 * p + i32 * q + i33 * r + m * (dx * v - dy * u)
    f0 = Fx - (q * Pz - r * Py)
    f1 = Fy - (r * Px - p * Pz)
    f2 = Fz - (p * Py - q * Px)
    f3 = L - (q * Hz - r * Hy) - (v * Pz - w * Py)
    f4 = M - (r * Hx - p * Hz) - (w * Px - u * Pz)
    f5 = N - (p * Hy - q * Hx) - (u * Py - v * Px)
    c0, c1, c2, c3, c4, c5 = mass_matrix_inv
    spsi, cpsi = math.sin(psi), math.cos(psi)
    phi_dot, theta_dot, psi_dot = kinematics.euler_rates(sphi, cphi, sth, cth, p, q, r)  # X_dot = P_X^-1 omega, eq. (6)
    # accelerations M^-1 f (eq. 1), Euler rates, position of O (body -> NED)
    return (
        c0[0] * f0 + c0[1] * f1 + c0[2] * f2 + c0[3] * f3 + c0[4] * f4 + c0[5] * f5,
        c1[0] * f0 + c1[1] * f1 + c1[2] * f2 + c1[3] * f3 + c1[4] * f4 + c1[5] * f5,
        c2[0] * f0 + c2[1] * f1 + c2[2] * f2 + c2[3] * f3 + c2[4] * f4 + c2[5] * f5,
        c3[0] * f0 + c3[1] * f1 + c3[2] * f2 + c3[3] * f3 + c3[4] * f4 + c3[5] * f5,
        c4[0] * f0 + c4[1] * f1 + c4[2] * f2 + c4[3] * f3 + c4[4] * f4 + c4[5] * f5,
        c5[0] * f0 + c5[1] * f1 + c5[2] * f2 + c5[3] * f3 + c5[4] * f4 + c5[5] * f5,
        phi_dot,
        theta_dot,
        psi_dot,
        u * cth * cpsi + v * (sphi * sth * cpsi - cphi * spsi) + w * (cphi * sth * cpsi + sphi * spsi),
        u * cth * spsi + v * (sphi * sth * spsi + cphi * cpsi) + w * (cphi * sth * spsi - sphi * cpsi),
        u * sth - v * sphi * cth - w * cphi * cth,
    )
