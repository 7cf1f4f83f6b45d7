"""Sliding surfaces of the paper, eqs. (11)-(12), and the surface dynamics that laws (15)/(20) invert.

All quantities here are per channel and in *scaled* error units (``e_s = error_scale * e``, see
``docs/controller.md``): the functions do not know about units, the law module does the scaling.

With h, g, m, n positive odd and 2 > h/g > 1, m > n, every power below is real and finite at 0:
``e^(h/g)``, ``e^(mh/ng)``, ``e_dot^(h/g)`` and ``e_dot^(2-h/g)`` are odd roots (sign kept), while the
derivative factors ``e^(h/g-1)`` (Q2), ``e^(mh/ng-1)`` (Q3) and ``e_dot^(h/g-1)`` (Q1) have even numerators
and are ``|x|^p`` with p > 0.

:func:`channel_law` is all the FMU runs: it evaluates the surface (12), the switching s/(|s|+sigma) and the
law's bracket inline. The readable forms (``sliding_surface``, ``surface_rate`` of Theorem 1, ``switching``,
and the law written with the real odd powers) are in ``tests/reference/surfaces.py``, which the tests hold
:func:`channel_law` to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SurfaceGains:
    """Constants of one sliding surface, derived once from the parameters by :func:`surface_gains`.

    Attributes
    ----------
    alpha, gamma : float
        Effective gains of e^(h/g) and e^(mh/ng) (0 where the chosen law has no such term).
    inv_beta : float
        1/beta, gain of e_dot^(h/g).
    p, q, p_rate : float
        Exponents h/g, mh/ng and 2 - h/g.
    k_lin, k_q2, k_q3 : float
        Law coefficients beta g/h, alpha beta, beta gamma m/n of eq. (15).
    k_reach : float
        h/(beta g), factor of the reaching law (14).
    """

    alpha: float
    gamma: float
    inv_beta: float
    p: float
    q: float
    p_rate: float
    k_lin: float
    k_q2: float
    k_q3: float
    k_reach: float


def surface_gains(law: int, alpha: float, beta: float, gamma: float, h: int, g: int, m: int, n: int) -> SurfaceGains:
    """Surface constants for law 0 (NTSM, eq. 11), 1 (FNTSM: eq. 12 with gamma = 0) or 2 (IFNTSM, eq. 12).

    NTSM has neither the alpha nor the gamma term (eq. 11 has only beta), so both are zeroed for law 0.
    """
    alpha_eff = alpha if law >= 1 else 0.0
    gamma_eff = gamma if law == 2 else 0.0
    return SurfaceGains(
        alpha=alpha_eff,
        gamma=gamma_eff,
        inv_beta=1.0 / beta,
        p=h / g,
        q=(m * h) / (n * g),
        p_rate=2.0 - h / g,
        k_lin=beta * g / h,
        k_q2=alpha_eff * beta,
        k_q3=beta * gamma_eff * m / n,
        k_reach=h / (beta * g),
    )


def channel_law(e: float, e_dot: float, epsilon: float, sigma: float, sg: SurfaceGains) -> tuple[float, float]:
    """Sliding variable and commanded error acceleration of one channel, from s_dot = reaching law (14).

    Solving ds/dt = -(h/(beta g)) Q1 epsilon sw(s) for e_ddot gives (the bracket of eqs. 15/20)

        e_ddot = -[beta g/h + alpha beta Q2 + beta gamma (m/n) Q3] e_dot^(2-h/g) - epsilon sw(s),

    where Q1^-1 e_dot = e_dot^(2-h/g) was used (Q1 cancels, so nothing is singular at e_dot = 0).

    Returns
    -------
    s, e_ddot : float
        Sliding variable (scaled units) and the error acceleration the law asks for (scaled units/s^2).
    """
    p, q = sg.p, sg.q
    ae = abs(e)
    s = (
        e
        + math.copysign(sg.gamma * ae**q, e)
        + math.copysign(sg.alpha * ae**p, e)
        + math.copysign(sg.inv_beta * abs(e_dot) ** p, e_dot)
    )
    gain = sg.k_lin + sg.k_q2 * ae ** (p - 1.0) + sg.k_q3 * ae ** (q - 1.0)
    if sigma > 0.0:
        sw = s / (abs(s) + sigma)
    else:
        sw = float((s > 0.0) - (s < 0.0))
    return s, -math.copysign(gain * abs(e_dot) ** sg.p_rate, e_dot) - epsilon * sw
