"""Surface actuators with deflection and rate limits (Table 2): first-order (the default) or second-order.

First order (``actuator_order`` 1): each actuator follows d_dot = (sat(d_cmd) - d) / tau, with |d_dot| <= rate_max
and |d| <= delta_max. Over one substep h the command is held (zero-order hold) and the update is the *exact*
solution of the lag,
d+ = d + clip((c - d)(1 - exp(-h/tau)), -rate_max h, +rate_max h) with c = clip(d_cmd, +/-delta_max): d+ lies
between d and c, so neither limit can ever be exceeded, whatever the command (+/-inf saturates, NaN holds).

Second order (``actuator_order`` 2): d_ddot = omega^2 (c - d) - 2 zeta omega d_dot. Over a substep the linear
part is the exact zero-order-hold solution, [d - c, d_dot]+ = Phi [d - c, d_dot] with Phi = exp(A h), A = [[0,
1], [-omega^2, -2 zeta omega]] (:func:`second_order_transition`); then the move is limited to rate_max h, the
rate to +/-rate_max and the position to +/-delta_max (the rate set to 0 where the position stops at a limit).
Exact within the limits; at a limit a rate-limited servo rather than a true nonlinear simulation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import AircraftParams


class ActuatorConstants(NamedTuple):
    """Per-surface limits in the order of ``aero.SURFACES`` and the common dynamics."""

    delta_max: tuple[float, ...]  # rad, shape (6,)
    rate_max: tuple[float, ...]  # rad/s, shape (6,)
    tau: float  # s, first-order time constant (second order: the equivalent 2 zeta / omega)
    order: int = 1  # 1 or 2
    omega: float = 0.0  # rad/s, second order
    zeta: float = 0.0  # second order


def equivalent_time_constant(p: AircraftParams) -> float:
    """tau_act for first-order actuators, 2 zeta / omega (the same slope of the phase at 0) for second-order [s]."""
    return p.tau_act if p.actuator_order == 1 else 2.0 * p.zeta_act / p.omega_act


def make_actuator_constants(p: AircraftParams) -> ActuatorConstants:
    """Limits of Table 2 for the six surfaces (inner elevons, outer elevons, drag rudders; left, right)."""
    lim = (p.delta_max_ie, p.delta_max_ie, p.delta_max_oe, p.delta_max_oe, p.delta_max_dr, p.delta_max_dr)
    rate = (p.rate_max_ie, p.rate_max_ie, p.rate_max_oe, p.rate_max_oe, p.rate_max_dr, p.rate_max_dr)
    if p.actuator_order == 1:
        return ActuatorConstants(lim, rate, p.tau_act)
    return ActuatorConstants(lim, rate, equivalent_time_constant(p), 2, p.omega_act, p.zeta_act)


def second_order_transition(h: float, omega: float, zeta: float) -> tuple[float, float, float, float]:
    """Phi = exp(A h) for A = [[0, 1], [-omega^2, -2 zeta omega]], row-major (p00, p01, p10, p11).

    Scaling and squaring with a 16-term Taylor series of exp(A h / 2^s), |A h / 2^s| <= 1/2: accurate to
    rounding for any damping (no case split between under-, critically and over-damped).
    """
    a01, a10, a11 = h, -omega * omega * h, -2.0 * zeta * omega * h
    norm = max(abs(a01), abs(a10) + abs(a11))
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0  # int(): C's ceil is a double
    scale = 2.0**-s
    b01, b10, b11 = a01 * scale, a10 * scale, a11 * scale
    p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0  # running sum
    t00, t01, t10, t11 = 1.0, 0.0, 0.0, 1.0  # running term B^k / k!
    for k in range(1, 17):
        t00, t01, t10, t11 = (t01 * b10) / k, (t00 * b01 + t01 * b11) / k, (t11 * b10) / k, (t10 * b01 + t11 * b11) / k
        p00, p01, p10, p11 = p00 + t00, p01 + t01, p10 + t10, p11 + t11
    for _ in range(s):
        p00, p01, p10, p11 = p00 * p00 + p01 * p10, p00 * p01 + p01 * p11, p10 * p00 + p11 * p10, p10 * p01 + p11 * p11
    return p00, p01, p10, p11


def step_actuators2(d, rate, d_cmd, h: float, act: ActuatorConstants, phi) -> tuple[tuple, tuple]:
    """Second-order actuators over one substep ``h`` [s] under a held command.

    Parameters
    ----------
    d, rate, d_cmd : sequence of 6 floats
        Deflections [rad], their rates [rad/s] and the commands [rad], order ``aero.SURFACES``.
    phi : 4 floats
        ``second_order_transition(h, act.omega, act.zeta)``.

    Returns
    -------
    (deflections, rates) : two tuples of 6 floats
        |d+| <= delta_max, |d+ - d| <= rate_max h and |rate+| <= rate_max.
    """
    p00, p01, p10, p11 = phi
    out_d, out_r = [], []
    for di, ri, ci, lim, rmax in zip(d, rate, d_cmd, act.delta_max, act.rate_max, strict=True):
        if ci != ci:  # NaN command: hold the command at the surface
            ci = di
        ci = lim if ci > lim else (-lim if ci < -lim else ci)
        e = di - ci
        move = (ci + (p00 * e + p01 * ri)) - di
        r = p10 * e + p11 * ri
        dmax = rmax * h
        move = dmax if move > dmax else (-dmax if move < -dmax else move)
        r = rmax if r > rmax else (-rmax if r < -rmax else r)
        new = di + move
        if new > lim or new < -lim:
            new, r = (lim if new > lim else -lim), 0.0
        out_d.append(new)
        out_r.append(r)
    return tuple(out_d), tuple(out_r)


def lag_factor(h: float, tau: float) -> float:
    """1 - exp(-h/tau): the fraction of the remaining error a first-order lag closes in h [s]."""
    return -math.expm1(-h / tau)


def step_actuators(d, d_cmd, h: float, act: ActuatorConstants, factor: float) -> tuple[float, ...]:
    """Deflections after one substep ``h`` [s] under a held command.

    Parameters
    ----------
    d, d_cmd : sequence of 6 floats
        Current deflections and commands [rad], order ``aero.SURFACES``.
    factor : float
        ``lag_factor(h, act.tau)`` (passed in so it is computed once per step size).

    Returns
    -------
    tuple of 6 floats
        New deflections [rad]; |d+| <= delta_max and |d+ - d| <= rate_max h (up to one rounding).
    """
    out = []
    for di, ci, lim, rate in zip(d, d_cmd, act.delta_max, act.rate_max, strict=True):
        if ci != ci:  # NaN command: hold the surface rather than poison the state
            ci = di
        ci = lim if ci > lim else (-lim if ci < -lim else ci)
        step = (ci - di) * factor
        dmax = rate * h
        step = dmax if step > dmax else (-dmax if step < -dmax else step)
        new = di + step
        out.append(lim if new > lim else (-lim if new < -lim else new))
    return tuple(out)
