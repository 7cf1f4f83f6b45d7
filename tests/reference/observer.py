"""Han's observer (17) per channel as a derivative function and a generic RK4: the reference for
``fmus.eso.observer.rk4_channel``, which inlines both (and fal) for speed.

The RK4 below is the textbook form z + dt/6 (k1 + 2 (k2 + k3) + k4) over :func:`eso_derivatives`, which calls
``reference.fal.fal``; the FMU's unrolled loop performs the same operations in the same order, so
``tests/unit/test_eso.py`` expects equality to the last bit.
"""

from __future__ import annotations

from fmus.eso.observer import EsoGains, substeps

from .fal import fal

Vec3 = tuple[float, float, float]


def eso_derivatives(z1: float, z2: float, z3: float, y: float, a: float, g: EsoGains) -> Vec3:
    """(z1', z2', z3') of one channel [rad/s, rad/s^2, rad/s^3], eq. (17) in Han's standard form.

    e = z1 - y, z1' = z2 - beta1 e, z2' = z3 - beta2 fal(e, alpha2, delta2) + a, z3' = -beta3 fal(e, alpha3,
    delta3); y [rad] is the measured angle and a = B U [rad/s^2] the control acceleration.
    """
    e = z1 - y
    return z2 - g.beta1 * e, z3 - g.beta2 * fal(e, g.alpha2, g.delta2) + a, -g.beta3 * fal(e, g.alpha3, g.delta3)


def rk4_step(z: Vec3, y: float, a: float, dt: float, g: EsoGains) -> Vec3:
    """One classic RK4 step of :func:`eso_derivatives` over dt [s], y and a held."""
    half = 0.5 * dt
    k1 = eso_derivatives(*z, y, a, g)
    k2 = eso_derivatives(*(zi + half * ki for zi, ki in zip(z, k1, strict=True)), y, a, g)
    k3 = eso_derivatives(*(zi + half * ki for zi, ki in zip(z, k2, strict=True)), y, a, g)
    k4 = eso_derivatives(*(zi + dt * ki for zi, ki in zip(z, k3, strict=True)), y, a, g)
    w = dt / 6.0
    return tuple(zi + w * (p + 2.0 * (q + r) + t) for zi, p, q, r, t in zip(z, k1, k2, k3, k4, strict=True))


def step_channel(z: Vec3, y: float, a: float, h: float, g: EsoGains) -> Vec3:
    """Advance one channel over a communication step h [s] in equal RK4 sub-steps <= ``g.max_substep``."""
    n = substeps(h, g.max_substep)
    dt = h / n
    for _ in range(n):
        z = rk4_step(z, y, a, dt, g)
    return z
