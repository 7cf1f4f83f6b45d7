"""Sliding surfaces (11)-(12), their rate along a trajectory (Theorem 1), the switching of Sect. 4 and the
channel law of (15)/(20) written with the real odd powers: the reference for ``fmus.controller.surfaces``.

``fmus.controller.surfaces.channel_law`` evaluates all of this inline, with the exponents precomputed as floats
(``surface_gains``); ``tests/unit/test_controller_law.py`` checks it against :func:`channel_law_odd`, and the
convergence tests use :func:`sliding_surface` and :func:`surface_rate`. Scaled error units throughout
(``docs/controller.md``).
"""

from __future__ import annotations

from math import copysign

from fmus.controller.surfaces import SurfaceGains

from .oddpow import odd_pow


def sliding_surface(e: float, e_dot: float, sg: SurfaceGains) -> float:
    """Sliding variable s of eq. (12), or of eq. (11) when alpha = gamma = 0.

    s = e + gamma e^(mh/ng) + alpha e^(h/g) + (1/beta) e_dot^(h/g), with e, e_dot the scaled tracking error
    and its rate (floats).
    """
    ae = abs(e)
    return (
        e
        + copysign(sg.gamma * ae**sg.q, e)
        + copysign(sg.alpha * ae**sg.p, e)
        + copysign(sg.inv_beta * abs(e_dot) ** sg.p, e_dot)
    )


def surface_rate(e: float, e_dot: float, e_ddot: float, sg: SurfaceGains) -> float:
    """ds/dt along a trajectory, as in the proof of Theorem 1.

    ds/dt = e_dot + gamma (mh/ng) Q3 e_dot + alpha (h/g) Q2 e_dot + (h/(beta g)) Q1 e_ddot, with e, e_dot,
    e_ddot the scaled error and its first two time derivatives (floats).
    """
    ae = abs(e)
    q2 = ae ** (sg.p - 1.0)
    q3 = ae ** (sg.q - 1.0)
    q1 = abs(e_dot) ** (sg.p - 1.0)
    return e_dot * (1.0 + sg.gamma * sg.q * q3 + sg.alpha * sg.p * q2) + sg.k_reach * q1 * e_ddot


def switching(s: float, sigma: float) -> float:
    """Continuous switching s/(|s| + sigma) of Sect. 4 replacing sgn(s); sigma = 0 gives sgn(s)."""
    if sigma > 0.0:
        return s / (abs(s) + sigma)
    return float((s > 0.0) - (s < 0.0))


def channel_law_odd(
    e: float,
    e_dot: float,
    epsilon: float,
    sigma: float,
    law: int,
    gains: tuple[float, float, float],
    powers: tuple[int, int, int, int],
) -> tuple[float, float]:
    """Sliding variable and commanded error acceleration of one channel, from the paper's formulas.

    Parameters
    ----------
    e, e_dot : float
        Scaled tracking error and its rate.
    epsilon, sigma : float
        Switching gain and boundary layer (sigma = 0: sgn(s)).
    law : int
        0 NTSM (eq. 11: no alpha, no gamma term), 1 FNTSM (eq. 12, gamma = 0), 2 IFNTSM (eq. 12).
    gains : (alpha, beta, gamma)
    powers : (h, g, m, n)
        Positive odd integers, 2 > h/g > 1, m > n.

    Returns
    -------
    s, e_ddot : float
        s of eq. (12) and e'' = -[beta g/h + alpha beta Q2 + beta gamma (m/n) Q3] e_dot^(2-h/g) - epsilon sw(s)
        (the bracket of eqs. 15/20), every power a real odd root or an even power (:func:`odd_pow`).
    """
    alpha, beta, gamma = gains
    h, g, m, n = powers
    alpha = alpha if law >= 1 else 0.0
    gamma = gamma if law == 2 else 0.0
    s = e + gamma * odd_pow(e, m * h, n * g) + alpha * odd_pow(e, h, g) + odd_pow(e_dot, h, g) / beta
    q2 = odd_pow(e, h - g, g)  # e^(h/g - 1): even numerator, |e|^p
    q3 = odd_pow(e, m * h - n * g, n * g)  # e^(mh/ng - 1)
    bracket = beta * g / h + alpha * beta * q2 + beta * gamma * m / n * q3
    return s, -bracket * odd_pow(e_dot, 2 * g - h, g) - epsilon * switching(s, sigma)
