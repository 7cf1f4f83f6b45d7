"""Control laws (15) and (20) of the paper on the attitude model (8), in plain Python floats.

Model (8): X'' = F X' + B U + d with X = (phi, theta, psi), B = (I P_X)^-1 and
F = -(I P_X)^-1 (Omega I P_X + I P_X'), where P_X is the Euler-rate-to-body-rate matrix of eq. (6) and Omega
the cross-product matrix of the body rates (p, q, r). Multiplying by B^-1 = I P_X turns both laws into inverse
dynamics without any matrix inversion:

    law (15): U = I (P_X X''_des + P_X' X') + omega x (I P_X X')      (B^-1 (X''_des - F X'))
    law (20): U = I P_X (X''_des - D_hat)                             (B^-1 (X''_des - z3))

with X''_des = r'' + e''_s / k, where e''_s is the scaled error acceleration of :func:`surfaces.channel_law`
and k = ``error_scale`` (see ``docs/controller.md`` for the unit convention). Everything is unrolled scalar
code: 3-vectors through numpy cost about 6x more per call (``docs/prototype.md``). P_X, P_X' and P_X^-1
come from :mod:`kinematics` (``fmus/kinematics.py``), which the plant shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from . import kinematics, surfaces
from .params import ControllerParams
from .surfaces import SurfaceGains, surface_gains

Vec3 = tuple[float, float, float]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class LawConstants:
    """Everything the per-step law needs, derived once from the parameters by :func:`law_constants`.

    Attributes
    ----------
    sg : SurfaceGains
        Surface and law coefficients (shared by the three channels).
    epsilon : tuple of 3 float
        Switching gains (scaled error units/s^2) of the roll, pitch and yaw channels.
    sigma, k, inv_k : float
        Boundary layer (scaled units), error_scale and its inverse.
    use_eso, eso_input_measured : bool
        Law (20) instead of (15); B U_ach instead of B U_cmd on the a_* outputs.
    inertia : tuple of 4 float
        Nominal Ix, Iy, Iz, Ixz [kg m^2]; the tensor is [[Ix, 0, -Ixz], [0, Iy, 0], [-Ixz, 0, Iz]] (eq. 1).
    inertia_inv : tuple of 4 float
        Entries (a, b, c, d) of I^-1 = [[a, 0, d], [0, b, 0], [d, 0, c]] [1/(kg m^2)].
    """

    sg: SurfaceGains
    epsilon: Vec3
    sigma: float
    k: float
    inv_k: float
    use_eso: bool
    eso_input_measured: bool
    inertia: tuple[float, float, float, float]
    inertia_inv: tuple[float, float, float, float]


class SingularAttitudeError(ZeroDivisionError):
    """theta at +-90 deg, where P_X of eq. (6) is singular (the paper assumes |theta| < 90 deg)."""


# |cos(theta)| below this counts as singular: cos(pi/2) is 6e-17, not 0, and B U would come out ~1e16 too big
_COS_THETA_MIN = 1e-9


class ControlOutput(NamedTuple):
    """Result of one evaluation of the controller (all 3-tuples in roll, pitch, yaw order)."""

    U_cmd: Vec3  # commanded moment (L, M, N) [N m]
    a: Vec3  # control acceleration B U for the observer [rad/s^2]
    s: Vec3  # sliding variables [scaled error units]
    e: Vec3  # tracking errors x1 - r, wrapped to [-pi, pi) [rad]


def law_constants(p: ControllerParams) -> LawConstants:
    """Derive the per-step constants from checked parameters (see :func:`params.check_params`)."""
    det_xz = p.Ix * p.Iz - p.Ixz * p.Ixz
    return LawConstants(
        sg=surface_gains(p.law, p.alpha, p.beta, p.gamma, p.h, p.g, p.m, p.n),
        epsilon=(p.epsilon_phi, p.epsilon_theta, p.epsilon_psi),
        sigma=p.sigma,
        k=p.error_scale,
        inv_k=1.0 / p.error_scale,
        use_eso=p.use_eso,
        eso_input_measured=p.eso_input_measured,
        inertia=(p.Ix, p.Iy, p.Iz, p.Ixz),
        inertia_inv=(p.Iz / det_xz, 1.0 / p.Iy, p.Ix / det_xz, p.Ixz / det_xz),
    )


def control_acceleration(U: Vec3, phi: float, theta: float, c: LawConstants) -> Vec3:
    """B U = P_X^-1 I^-1 U of eq. (8): Euler-angle acceleration [rad/s^2] produced by the moment U [N m].

    Raises :class:`SingularAttitudeError` at theta = +-90 deg, where P_X is singular.
    """
    ia, ib, ic, idd = c.inertia_inv
    w1 = ia * U[0] + idd * U[2]
    w2 = ib * U[1]
    w3 = idd * U[0] + ic * U[2]
    ct = math.cos(theta)
    if -_COS_THETA_MIN < ct < _COS_THETA_MIN:
        raise SingularAttitudeError(f"theta = {theta:.6g} rad is at +-90 deg, where P_X (eq. 6) is singular")
    return kinematics.euler_rates_tan(math.sin(phi), math.cos(phi), math.sin(theta) / ct, ct, w1, w2, w3)


def drift_moment(X: Vec3, X_dot: Vec3, omega: Vec3, c: LawConstants) -> Vec3:
    """-B^-1 F x2 = omega x (I P_X X') + I P_X' X' [N m] of eq. (8), nominal inertia.

    X [rad], X_dot [rad/s], omega = (p, q, r) [rad/s]: tuples of 3 floats. Law (15) adds this moment to
    I P_X X''_des; ``tests/reference/controller.py`` has F x2 in matrix form to check it.
    """
    phi, theta = X[0], X[1]
    phid, thetad, psid = X_dot
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    Ix, Iy, Iz, Ixz = c.inertia
    # w = P_X X' (equals omega when the inputs are consistent; eq. 8 is written with P_X X')
    w1, w2, w3 = kinematics.body_rates(sf, cf, st, ct, phid, thetad, psid)
    h1, h2, h3 = Ix * w1 - Ixz * w3, Iy * w2, Iz * w3 - Ixz * w1
    p, q, r = omega
    v1, v2, v3 = kinematics.rate_product(sf, cf, st, ct, phid, thetad, psid)
    return (
        q * h3 - r * h2 + Ix * v1 - Ixz * v3,
        r * h1 - p * h3 + Iy * v2,
        p * h2 - q * h1 + Iz * v3 - Ixz * v1,
    )


def wrap_angle(x: float) -> float:
    """Angle difference wrapped to [-pi, pi) [rad], so a yaw or roll error never takes the long way round."""
    if -_PI <= x < _PI:
        return x  # exact: (x + pi) % 2pi - pi would round small errors to multiples of ulp(pi) = 4e-16
    return (x + _PI) % _TWO_PI - _PI


def compute_control(
    X: Vec3,
    X_dot: Vec3,
    omega: Vec3,
    r: Vec3,
    r_dot: Vec3,
    r_ddot: Vec3,
    D_hat: Vec3,
    U_ach: Vec3,
    c: LawConstants,
) -> ControlOutput:
    """Commanded moment of law (15) (``c.use_eso`` false) or (20) (true) and the observer's acceleration B U.

    Parameters
    ----------
    X, X_dot : tuple of 3 float
        Euler angles x1 [rad] and their rates x2 [rad/s].
    omega : tuple of 3 float
        Body rates (p, q, r) [rad/s], for Omega of eq. (8).
    r, r_dot, r_ddot : tuple of 3 float
        Reference attitude [rad] and its derivatives [rad/s], [rad/s^2] (eq. 10).
    D_hat : tuple of 3 float
        Observer estimate z3 of D = F x2 + d [rad/s^2] (used by law 20 only).
    U_ach : tuple of 3 float
        Achieved nominal moment [N m] (for ``a`` when ``c.eso_input_measured``).
    c : LawConstants

    Returns
    -------
    ControlOutput
        U_cmd [N m], a = B U_ach or B U_cmd [rad/s^2], s [scaled units], e [rad].
    """
    k, inv_k, sg, sigma = c.k, c.inv_k, c.sg, c.sigma
    e = (wrap_angle(X[0] - r[0]), wrap_angle(X[1] - r[1]), wrap_angle(X[2] - r[2]))
    s1, a1 = surfaces.channel_law(k * e[0], k * (X_dot[0] - r_dot[0]), c.epsilon[0], sigma, sg)
    s2, a2 = surfaces.channel_law(k * e[1], k * (X_dot[1] - r_dot[1]), c.epsilon[1], sigma, sg)
    s3, a3 = surfaces.channel_law(k * e[2], k * (X_dot[2] - r_dot[2]), c.epsilon[2], sigma, sg)
    x1 = r_ddot[0] + a1 * inv_k
    x2 = r_ddot[1] + a2 * inv_k
    x3 = r_ddot[2] + a3 * inv_k
    if c.use_eso:
        x1, x2, x3 = x1 - D_hat[0], x2 - D_hat[1], x3 - D_hat[2]
    phi, theta = X[0], X[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    # body angular acceleration P_X X''_des, then the moment I (.) of eq. (8)
    v1, v2, v3 = kinematics.body_rates(sf, cf, st, ct, x1, x2, x3)
    Ix, Iy, Iz, Ixz = c.inertia
    U = (Ix * v1 - Ixz * v3, Iy * v2, Iz * v3 - Ixz * v1)
    if not c.use_eso:
        M = drift_moment(X, X_dot, omega, c)
        U = (U[0] + M[0], U[1] + M[1], U[2] + M[2])
    a = control_acceleration(U_ach if c.eso_input_measured else U, phi, theta, c)
    return ControlOutput(U, a, (s1, s2, s3), e)
