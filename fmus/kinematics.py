"""Euler-angle kinematics of eq. (6), shared by the plant and the controller FMUs (plain floats, no FMI).

Eq. (6): omega_b = P_X X_dot with X = (phi, theta, psi) (Z-Y-X Euler angles) and

    P_X = [[1, 0, -sin(theta)], [0, cos(phi), cos(theta) sin(phi)], [0, -sin(phi), cos(theta) cos(phi)]],

singular at theta = +-90 deg. The plant integrates X_dot = P_X^-1 omega and differentiates eq. (6) for its
disturbance output; the controller's laws (15) and (20) multiply by I P_X (eq. 8). Each function takes the
sines and cosines of phi and theta, which every caller already has, and applies P_X, P_X' or P_X^-1 to a
3-vector without forming a matrix: these run several times per step.

Like ``fmi_support``, the builder bundles this module into each FMU that uses it, inside that FMU's own core
package (``ifntsm_plant.kinematics``, ``ifntsm_controller.kinematics``), so no FMU imports another's files.
It imports nothing. The matrix forms the tests check these against are in ``tests/reference/kinematics.py``.
"""

from __future__ import annotations

Vec3 = tuple[float, float, float]


def body_rates(sphi: float, cphi: float, sth: float, cth: float, x1: float, x2: float, x3: float) -> Vec3:
    """P_X (x1, x2, x3), eq. (6): body rates [rad/s] of Euler rates, or body accelerations of Euler ones.

    Parameters
    ----------
    sphi, cphi, sth, cth : float
        sin(phi), cos(phi), sin(theta), cos(theta) [-].
    x1, x2, x3 : float
        The (phi, theta, psi) components of the vector P_X acts on.
    """
    return x1 - sth * x3, cphi * x2 + cth * sphi * x3, -sphi * x2 + cth * cphi * x3


def rate_product(
    sphi: float, cphi: float, sth: float, cth: float, phi_dot: float, theta_dot: float, psi_dot: float
) -> Vec3:
    """P_X' X_dot [rad/s^2]: the time derivative of P_X of eq. (6) times the Euler rates X_dot [rad/s].

    From differentiating omega_b = P_X X_dot: omega_b' = P_X X_ddot + P_X' X_dot.
    """
    return (
        -cth * theta_dot * psi_dot,
        -sphi * phi_dot * theta_dot + (cth * cphi * phi_dot - sth * sphi * theta_dot) * psi_dot,
        -cphi * phi_dot * theta_dot - (cth * sphi * phi_dot + sth * cphi * theta_dot) * psi_dot,
    )


def euler_rates(sphi: float, cphi: float, sth: float, cth: float, w1: float, w2: float, w3: float) -> Vec3:
    """P_X^-1 (w1, w2, w3), eq. (6): Euler rates [rad/s] of body rates (or accelerations of accelerations).

    Singular at cth = 0 (theta = +-90 deg): the caller keeps theta away from it (the plant's domain check, the
    controller's :class:`SingularAttitudeError`).
    """
    s = w2 * sphi + w3 * cphi
    return w1 + s * sth / cth, w2 * cphi - w3 * sphi, s / cth


def euler_rates_tan(sphi: float, cphi: float, tth: float, cth: float, w1: float, w2: float, w3: float) -> Vec3:
    """P_X^-1 (w1, w2, w3) as :func:`euler_rates`, with tan(theta) = ``tth`` given (the controller's form).

    The first component is w1 + tan(theta) s rather than w1 + (s sin(theta)) / cos(theta): mathematically the
    same, one rounding apart. The controller has always computed B U this way and the plant the other way; both
    are kept so that every trajectory stays bit for bit what it was (tests tie both to the matrix form).
    """
    s = sphi * w2 + cphi * w3
    return w1 + tth * s, cphi * w2 - sphi * w3, s / cth
