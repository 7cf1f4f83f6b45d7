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
Plain Python floats: the numpy version of this is ~10x slower (``docs/prototype.md``). fal and the
derivatives are inlined into the unrolled RK4 of :func:`rk4_channel`; ``tests/reference/observer.py`` keeps
them as functions (and a generic RK4) and ``tests/unit/test_eso.py`` checks the two agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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
    """Precompute the constants of the observer (17) from checked parameters."""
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


def substeps(h: float, max_substep: float) -> int:
    """Number of equal sub-steps no longer than ``max_substep`` in a communication step h [s] (at least 1)."""
    # the 1e-9 keeps h = 1e-3 with max_substep = 1e-3 at one sub-step despite rounding in h / max_substep
    return max(1, int(math.ceil(h / max_substep - 1e-9)))  # int(): C's ceil (compiled) is a double


def rk4_channel(z: Vec3, y: float, a: float, n, dt: float, g: EsoGains) -> Vec3:
    """Advance one channel's (z1, z2, z3) by ``n`` RK4 sub-steps of ``dt`` [s], y [rad] and a [rad/s^2] held.

    Observer (17) and fal inlined and unrolled (``tests/reference/observer.py`` has them as functions).
    """
    b1, b2, b3, al2, al3, d2, d3, lin2, lin3 = (
        g.beta1, g.beta2, g.beta3, g.alpha2, g.alpha3, g.delta2, g.delta3, g.lin2, g.lin3,
    )  # fmt: skip
    half = 0.5 * dt
    w = dt / 6.0
    z1, z2, z3 = z
    for _ in range(n):
        e = z1 - y
        ae = abs(e)
        f2 = e * lin2 if ae <= d2 else math.copysign(ae**al2, e)
        f3 = e * lin3 if ae <= d3 else math.copysign(ae**al3, e)
        p1, p2, p3 = z2 - b1 * e, z3 - b2 * f2 + a, -b3 * f3
        s1, s2, s3 = z1 + half * p1, z2 + half * p2, z3 + half * p3
        e = s1 - y
        ae = abs(e)
        f2 = e * lin2 if ae <= d2 else math.copysign(ae**al2, e)
        f3 = e * lin3 if ae <= d3 else math.copysign(ae**al3, e)
        q1, q2, q3 = s2 - b1 * e, s3 - b2 * f2 + a, -b3 * f3
        s1, s2, s3 = z1 + half * q1, z2 + half * q2, z3 + half * q3
        e = s1 - y
        ae = abs(e)
        f2 = e * lin2 if ae <= d2 else math.copysign(ae**al2, e)
        f3 = e * lin3 if ae <= d3 else math.copysign(ae**al3, e)
        r1, r2, r3 = s2 - b1 * e, s3 - b2 * f2 + a, -b3 * f3
        s1, s2, s3 = z1 + dt * r1, z2 + dt * r2, z3 + dt * r3
        e = s1 - y
        ae = abs(e)
        f2 = e * lin2 if ae <= d2 else math.copysign(ae**al2, e)
        f3 = e * lin3 if ae <= d3 else math.copysign(ae**al3, e)
        t1, t2, t3 = s2 - b1 * e, s3 - b2 * f2 + a, -b3 * f3
        z1 += w * (p1 + 2.0 * (q1 + r1) + t1)
        z2 += w * (p2 + 2.0 * (q2 + r2) + t2)
        z3 += w * (p3 + 2.0 * (q3 + r3) + t3)
    return z1, z2, z3


def initial_state(y: Vec3) -> list[Vec3]:
    """Observer state at t0 per channel: z1 = measured angle, z2 = z3 = 0 (no rate input, no prior on D)."""
    return [(float(yi), 0.0, 0.0) for yi in y]


def step_observer(z: Sequence[Vec3], y: Vec3, a: Vec3, h: float, g: EsoGains) -> list[Vec3]:
    """Advance the three channels (roll, pitch, yaw) over one communication step h [s]; new state."""
    n = substeps(h, g.max_substep)
    dt = h / n
    return [rk4_channel(z[0], y[0], a[0], n, dt, g), rk4_channel(z[1], y[1], a[1], n, dt, g),
            rk4_channel(z[2], y[2], a[2], n, dt, g)]  # fmt: skip
