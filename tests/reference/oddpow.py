"""Real fractional powers with odd denominators: the paper's e^(h/g), e^(mh/ng), e_dot^(2-h/g).

With positive odd integers h, g, m, n the paper's powers are real odd roots, not principal complex powers
(``(-8.0) ** (1/3)`` is complex in Python). This module holds the general definition used to check the fast
forms that the control law inlines (``copysign(abs(x) ** p, x)`` and ``abs(x) ** p`` in
``fmus/controller/surfaces.py``, checked against it by ``tests/unit/test_controller_law.py``).
"""

from __future__ import annotations

from math import copysign


def odd_pow(x: float, num: int, den: int) -> float:
    """Real power x^(num/den) for a positive odd denominator.

    Parameters
    ----------
    x : float
        Base, any sign.
    num, den : int
        Exponent numerator (>= 0) and denominator (positive, odd).

    Returns
    -------
    float
        ``sign(x) |x|^(num/den)`` for an odd numerator (the real odd root keeps the sign);
        ``|x|^(num/den)`` for an even numerator (the real root of an even power is non-negative).

    Raises
    ------
    ValueError
        If ``den`` is not a positive odd integer or ``num`` is negative (a negative power is singular at 0,
        which the paper's condition 2 > h/g > 1 exists to avoid).
    """
    if den <= 0 or den % 2 == 0:
        raise ValueError(f"odd_pow: denominator {den} must be a positive odd integer")
    if num < 0:
        raise ValueError(f"odd_pow: numerator {num} must be >= 0 (negative powers are singular at 0)")
    p = num / den
    if num % 2 == 0:
        return abs(x) ** p
    return copysign(abs(x) ** p, x)


def signed_pow(x: float, p: float) -> float:
    """``sign(x) |x|^p``: the odd-root power for an exponent p known to be a ratio of odd integers."""
    return copysign(abs(x) ** p, x)
