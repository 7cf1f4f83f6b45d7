"""Trim: steady, wings-level, straight and level flight at (h_0, Ma_0), solved at initialization.

Unknowns: angle of attack alpha (theta = alpha, flight-path angle 0), one symmetric deflection delta_e for
both elevon pairs together (as in ``docs/aircraft-data.md``'s trim check), and the thrust T. Equations: u_dot =
w_dot = q_dot = 0 from ``dynamics.derivatives`` itself, so the trim is an equilibrium of exactly the simulated
model. Solved by Newton's method with a finite-difference Jacobian (numpy only: the FMU runtime must not
import scipy, see ``docs/fmi-notes.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .atmosphere import isa
from .dynamics import DynamicsConstants, derivatives, make_dynamics_constants
from .params import AircraftParams


class TrimError(ValueError):
    """The trim did not converge or needs deflections beyond the limits."""


@dataclass(frozen=True)
class TrimResult:
    """A trimmed flight condition.

    Attributes
    ----------
    alpha : float      angle of attack = pitch angle [rad]
    delta_e : float    deflection of all four elevons [rad] (trailing edge down positive)
    thrust : float     thrust along body x [N]
    V : float          true airspeed [m/s]
    Q : float          dynamic pressure [Pa]
    residual : float   largest |u_dot|, |w_dot| [m/s^2] or |q_dot| [rad/s^2] left
    solved : bool      False when no trim was solved (a switch is off): alpha = alpha_0, no deflection/thrust
    """

    alpha: float
    delta_e: float
    thrust: float
    V: float
    Q: float
    residual: float
    solved: bool

    @property
    def deflections(self) -> tuple[float, ...]:
        """The six trim deflections [rad], order ``aero.SURFACES`` (drag rudders closed)."""
        d = self.delta_e
        return (d, d, d, d, 0.0, 0.0)


def trim_state(p: AircraftParams, alpha: float, V: float) -> list[float]:
    """12-state vector of level flight at angle of attack ``alpha`` [rad], airspeed ``V`` [m/s], no rates."""
    u, w = V * math.cos(alpha), V * math.sin(alpha)
    return [u, 0.0, w, 0.0, 0.0, 0.0, 0.0, alpha, p.psi_0, 0.0, 0.0, p.h_0]


def trim_residual(z, p: AircraftParams, k: DynamicsConstants, V: float) -> list[float]:
    """(u_dot, w_dot, q_dot) [m/s^2, m/s^2, rad/s^2] at z = (alpha [rad], delta_e [rad], thrust [N]), speed V [m/s].

    Zero at the trim: what :func:`trim_aircraft` solves (and the tests cross-check with scipy's ``fsolve``).
    """
    alpha, delta_e, thrust = z
    kt = k._replace(thrust=thrust)
    xd = derivatives(0.0, trim_state(p, alpha, V), (delta_e,) * 4 + (0.0, 0.0), kt)
    return [xd[0], xd[2], xd[4]]


def trim_aircraft(p: AircraftParams, tol: float = 1e-11, max_iter: int = 30) -> TrimResult:
    """Solve the trim of the nominal model (no uncertainty) at h_0, Ma_0.

    Raises
    ------
    TrimError
        If Newton's method does not converge or the trim deflection exceeds the elevon limits.
    """
    import numpy as np

    V = p.Ma_0 * isa(p.h_0)[3]
    Q = 0.5 * isa(p.h_0)[2] * V * V
    if not (p.aero_on and p.gravity_on and p.thrust_on):
        return TrimResult(p.alpha_0, 0.0, 0.0, V, Q, float("nan"), solved=False)
    k = make_dynamics_constants(p, thrust=0.0, uncertain=False)
    weight = p.m * p.g_0
    scale = np.array([1.0, 1.0, weight])  # thrust unknown in units of weight keeps the Jacobian well scaled
    z = np.array([p.alpha_0, 0.0, weight / 30.0])
    for _ in range(max_iter):
        f = np.array(trim_residual(z, p, k, V))
        if np.max(np.abs(f)) < tol:
            break
        J = np.empty((3, 3))
        for j in range(3):
            dz = np.zeros(3)
            dz[j] = 1e-7 * scale[j]
            J[:, j] = (np.subtract(trim_residual(z + dz, p, k, V), trim_residual(z - dz, p, k, V))) / (2 * dz[j])
        z = z - np.linalg.solve(J, f)
    f = np.array(trim_residual(z, p, k, V))
    residual = float(np.max(np.abs(f)))
    alpha, delta_e, thrust = (float(c) for c in z)
    if not residual < 1e3 * tol:
        raise TrimError(
            f"trim did not converge at h_0 = {p.h_0:g} m, Ma_0 = {p.Ma_0:g} (residual {residual:.3g}); "
            "check the mass, Mach number and lift/pitch derivatives"
        )
    limit = min(p.delta_max_ie, p.delta_max_oe)
    if abs(delta_e) > limit or abs(alpha) > 0.5:
        raise TrimError(
            f"trim at h_0 = {p.h_0:g} m, Ma_0 = {p.Ma_0:g} needs alpha = {math.degrees(alpha):.2f} deg and "
            f"elevons {math.degrees(delta_e):.2f} deg (limit {math.degrees(limit):.1f} deg): no usable trim"
        )
    return TrimResult(alpha, delta_e, thrust, V, Q, residual, solved=True)
