"""Han's nonlinear gain function fal (paper, text after eq. 17): the reference for the observer's inlined copies.

``fmus/eso/observer.py`` inlines fal four times per RK4 sub-step (with the linear slope delta^(alpha-1)
precomputed); ``tests/unit/test_eso.py`` checks it against this function.
"""

from __future__ import annotations

from math import copysign


def fal(e: float, alpha: float, delta: float) -> float:
    """fal(e, alpha, delta) = e / delta^(1-alpha) for |e| <= delta, sign(e) |e|^alpha beyond.

    Parameters
    ----------
    e : float
        Observer output error z1 - y [rad].
    alpha : float
        Exponent, 0 < alpha <= 1 (alpha = 1 makes fal linear).
    delta : float
        Half-width of the linear zone [rad], > 0.

    Returns
    -------
    float
        Continuous at |e| = delta; small-error gain delta^(alpha-1), large-error gain |e|^(alpha-1) < that.
    """
    ae = abs(e)
    if ae <= delta:
        return e * delta ** (alpha - 1.0)
    return copysign(ae**alpha, e)
