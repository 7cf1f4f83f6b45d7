"""First-order surface actuators with deflection and rate limits (Table 2).

Each actuator follows d_dot = (sat(d_cmd) - d) / tau, with |d_dot| <= rate_max and |d| <= delta_max. Over one
substep h the command is held (zero-order hold) and the update is the *exact* solution of the lag,
d+ = d + clip((c - d)(1 - exp(-h/tau)), -rate_max h, +rate_max h) with c = clip(d_cmd, +/-delta_max): d+ lies
between d and c, so neither limit can ever be exceeded, whatever the command (+/-inf saturates, NaN holds).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import AircraftParams


class ActuatorConstants(NamedTuple):
    """Per-surface limits in the order of ``aero.SURFACES`` and the common time constant."""

    delta_max: tuple[float, ...]  # rad, shape (6,)
    rate_max: tuple[float, ...]  # rad/s, shape (6,)
    tau: float  # s


def make_actuator_constants(p: AircraftParams) -> ActuatorConstants:
    """Limits of Table 2 for the six surfaces (inner elevons, outer elevons, drag rudders; left, right)."""
    lim = (p.delta_max_ie, p.delta_max_ie, p.delta_max_oe, p.delta_max_oe, p.delta_max_dr, p.delta_max_dr)
    rate = (p.rate_max_ie, p.rate_max_ie, p.rate_max_oe, p.rate_max_oe, p.rate_max_dr, p.rate_max_dr)
    return ActuatorConstants(lim, rate, p.tau_act)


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
