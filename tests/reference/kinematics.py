"""Eq. (6) in matrix form: P_X, its time derivative and its inverse, the reference for ``fmus/kinematics.py``.

The FMUs apply these matrices to vectors without forming them (``fmus.kinematics.body_rates``,
``rate_product``, ``euler_rates``, ``euler_rates_tan``); ``tests/unit/test_kinematics.py`` checks each against
the matrices here.
"""

from __future__ import annotations

from math import cos, sin, tan

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


def kinematic_matrix(phi: float, theta: float) -> Mat3:
    """P_X of eq. (6): omega_b = P_X X' [-], rows (p, q, r), columns (phi', theta', psi')."""
    sf, cf, st, ct = sin(phi), cos(phi), sin(theta), cos(theta)
    return ((1.0, 0.0, -st), (0.0, cf, ct * sf), (0.0, -sf, ct * cf))


def kinematic_matrix_rate(phi: float, theta: float, phi_dot: float, theta_dot: float) -> Mat3:
    """Time derivative P_X' of eq. (6) [1/s], from the Euler angles [rad] and their rates [rad/s]."""
    sf, cf, st, ct = sin(phi), cos(phi), sin(theta), cos(theta)
    return (
        (0.0, 0.0, -ct * theta_dot),
        (0.0, -sf * phi_dot, -st * sf * theta_dot + ct * cf * phi_dot),
        (0.0, -cf * phi_dot, -st * cf * theta_dot - ct * sf * phi_dot),
    )


def kinematic_matrix_inverse(phi: float, theta: float) -> Mat3:
    """P_X^-1 of eq. (6) in closed form [-]: X' = P_X^-1 omega_b; singular at theta = +-90 deg."""
    sf, cf, ct, tt = sin(phi), cos(phi), cos(theta), tan(theta)
    return ((1.0, sf * tt, cf * tt), (0.0, cf, -sf), (0.0, sf / ct, cf / ct))


def euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """X_dot = P_X^-1 omega_b, eq. (6): (phi_dot, theta_dot, psi_dot) [rad/s] from body rates [rad/s]."""
    sphi, cphi, cth = sin(phi), cos(phi), cos(theta)
    qs_rc = q * sphi + r * cphi
    return p + qs_rc * tan(theta), q * cphi - r * sphi, qs_rc / cth
