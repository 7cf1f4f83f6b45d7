"""Third-order nonlinear extended state observer (Han) per attitude channel, with fixed RK4 sub-steps.

Model (16): x1' = x2, x2' = a + x3, x3' = xi, where x1 is the measured Euler angle y [rad], a = B U the
control acceleration from the controller [rad/s^2] and x3 = D = F x2 + d the lumped disturbance. Observer
(Han's standard form; the paper's eq. 17 is garbled in print, see ``docs/controller.md``)::

    e   = z1 - y
    z1' = z2 - beta1 e
    z2' = z3 - beta2 fal(e, alpha2, delta2) + a
    z3' =    - beta3 fal(e, alpha3, delta3)

Inputs are held over a communication step (zero-order hold) and the observer is integrated with RK4 sub-steps
no longer than ``max_substep``, so the result depends on the communication step only through that hold.
Plain Python floats: the numpy version of this is ~10x slower (``/work/shared/feasibility.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import copysign

from .params import EsoParams

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class EsoGains:
    """Observer constants derived once from :class:`EsoParams` (``lin2``, ``lin3``: fal's linear slopes)."""

    beta1: float
    beta2: float
    beta3: float
    alpha2: float
    alpha3: float
    delta2: float
    delta3: float
    lin2: float
    lin3: float
    max_substep: float


def eso_gains(p: EsoParams) -> EsoGains:
    """Precompute the constants of :func:`eso_derivatives` from checked parameters."""
    return EsoGains(
        p.beta1,
        p.beta2,
        p.beta3,
        p.alpha2,
        p.alpha3,
        p.delta2,
        p.delta3,
        p.delta2 ** (p.alpha2 - 1.0),
        p.delta3 ** (p.alpha3 - 1.0),
        p.max_substep,
    )


def eso_derivatives(z1: float, z2: float, z3: float, y: float, a: float, g: EsoGains) -> Vec3:
    """(z1', z2', z3') of one channel [rad/s, rad/s^2, rad/s^3]; fal inlined (same as :func:`fal.fal`)."""
    e = z1 - y
    ae = abs(e)
    f2 = e * g.lin2 if ae <= g.delta2 else copysign(ae**g.alpha2, e)
    f3 = e * g.lin3 if ae <= g.delta3 else copysign(ae**g.alpha3, e)
    return z2 - g.beta1 * e, z3 - g.beta2 * f2 + a, -g.beta3 * f3


def substeps(h: float, max_substep: float) -> int:
    """Number of equal sub-steps no longer than ``max_substep`` in a communication step h [s] (at least 1)."""
    # the 1e-9 keeps h = 1e-3 with max_substep = 1e-3 at one sub-step despite rounding in h / max_substep
    return max(1, math.ceil(h / max_substep - 1e-9))


def step_channel(z: Vec3, y: float, a: float, h: float, g: EsoGains) -> Vec3:
    """Advance one channel's (z1, z2, z3) over h [s], y and a held, in RK4 sub-steps <= g.max_substep."""
    n = substeps(h, g.max_substep)
    dt = h / n
    half = 0.5 * dt
    z1, z2, z3 = z
    for _ in range(n):
        k1 = eso_derivatives(z1, z2, z3, y, a, g)
        k2 = eso_derivatives(z1 + half * k1[0], z2 + half * k1[1], z3 + half * k1[2], y, a, g)
        k3 = eso_derivatives(z1 + half * k2[0], z2 + half * k2[1], z3 + half * k2[2], y, a, g)
        k4 = eso_derivatives(z1 + dt * k3[0], z2 + dt * k3[1], z3 + dt * k3[2], y, a, g)
        w = dt / 6.0
        z1 += w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        z2 += w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        z3 += w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
    return z1, z2, z3


def initial_state(y: Vec3) -> list[Vec3]:
    """Observer state at t0 per channel: z1 = measured angle, z2 = z3 = 0 (no rate input, no prior on D)."""
    return [(float(yi), 0.0, 0.0) for yi in y]


def step_observer(z: list[Vec3], y: Vec3, a: Vec3, h: float, g: EsoGains) -> list[Vec3]:
    """Advance the three channels (roll, pitch, yaw) over one communication step h [s]; new state."""
    return [step_channel(z[i], y[i], a[i], h, g) for i in range(3)]
