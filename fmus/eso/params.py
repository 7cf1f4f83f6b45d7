"""Parameters of the nonlinear ESO FMU and their checks.

Defaults: a bandwidth parameterisation (all three poles of the observer's linear zone at -omega0) with
omega0 = 40 rad/s and delta = 0.01 rad, scaled for fal's linear-zone gain delta^(alpha-1)::

    beta1 = 3 omega0,  beta2 = 3 omega0^2 delta2^(1-alpha2),  beta3 = omega0^3 delta3^(1-alpha3)

so that for |z1 - y| <= delta the error dynamics have the characteristic polynomial (s + omega0)^3
(``docs/controller.md``, "Observer tuning").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

OMEGA0_DEFAULT = 40.0  # rad/s, observer bandwidth of the defaults
DELTA_DEFAULT = 0.01  # rad, linear zone of fal
ALPHA2_DEFAULT = 0.5
ALPHA3_DEFAULT = 0.25


def bandwidth_gains(
    omega0: float, alpha2: float, alpha3: float, delta2: float, delta3: float
) -> tuple[float, float, float]:
    """(beta1, beta2, beta3) placing the linear-zone observer poles at -omega0 [rad/s] (triple pole)."""
    return (
        3.0 * omega0,
        3.0 * omega0**2 * delta2 ** (1.0 - alpha2),
        omega0**3 * delta3 ** (1.0 - alpha3),
    )


_B1, _B2, _B3 = bandwidth_gains(OMEGA0_DEFAULT, ALPHA2_DEFAULT, ALPHA3_DEFAULT, DELTA_DEFAULT, DELTA_DEFAULT)


def _p(default, unit: str, description: str):
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class EsoParams:
    """Observer parameters (eq. 17 with Han's standard form); one FMU parameter per field."""

    beta1: float = _p(_B1, "1/s", "Gain beta1 on e = z1 - y in z1' (default 3 omega0, omega0 = 40 rad/s)")
    beta2: float = _p(
        _B2,
        "",
        "Gain beta2 on fal(e, alpha2, delta2) in z2' [rad^(1-alpha2)/s^2] (3 omega0^2 delta2^(1-alpha2))",
    )
    beta3: float = _p(
        _B3,
        "",
        "Gain beta3 on fal(e, alpha3, delta3) in z3' [rad^(1-alpha3)/s^3] (omega0^3 delta3^(1-alpha3))",
    )
    alpha2: float = _p(ALPHA2_DEFAULT, "", "Exponent of fal in the z2 equation, 0 < alpha2 <= 1")
    alpha3: float = _p(ALPHA3_DEFAULT, "", "Exponent of fal in the z3 equation, 0 < alpha3 <= 1")
    delta2: float = _p(DELTA_DEFAULT, "rad", "Linear-zone half-width of fal in the z2 equation, > 0")
    delta3: float = _p(DELTA_DEFAULT, "rad", "Linear-zone half-width of fal in the z3 equation, > 0")
    max_substep: float = _p(1e-3, "s", "Largest RK4 sub-step inside one communication step")

    # the modelDescription's min/max (closed: check_params also refuses the strict ends, e.g. delta2 = 0)
    LIMITS: ClassVar[dict] = {
        **{name: (0.0, None) for name in ("beta1", "beta2", "beta3", "delta2", "delta3", "max_substep")},
        "alpha2": (0.0, 1.0),
        "alpha3": (0.0, 1.0),
    }


def linear_gains(p: EsoParams) -> tuple[float, float, float]:
    """Small-error (linear-zone) gains (beta1, beta2 delta2^(alpha2-1), beta3 delta3^(alpha3-1))."""
    return (p.beta1, p.beta2 * p.delta2 ** (p.alpha2 - 1.0), p.beta3 * p.delta3 ** (p.alpha3 - 1.0))


def check_params(p: EsoParams) -> list[str]:
    """Every problem with ``p``, one message per parameter (empty list: usable).

    Beyond positivity, the linear zone must be stable: s^3 + l1 s^2 + l2 s + l3 is Hurwitz iff l1 l2 > l3.
    """
    problems = [
        f"{f.name} = {getattr(p, f.name)} is not finite" for f in fields(p) if not math.isfinite(getattr(p, f.name))
    ]
    if problems:
        return problems
    for name in ("beta1", "beta2", "beta3", "delta2", "delta3", "max_substep"):
        if not getattr(p, name) > 0.0:
            problems.append(f"{name} = {getattr(p, name)} must be > 0")
    for name in ("alpha2", "alpha3"):
        if not 0.0 < getattr(p, name) <= 1.0:
            problems.append(f"{name} = {getattr(p, name)} must satisfy 0 < {name} <= 1 (fal, eq. 17)")
    if not problems and p.alpha3 > p.alpha2:
        # Han's ordering: the integral channel must be the more nonlinear one; alpha3 > alpha2 was seen to diverge
        # (tests/unit/test_core_properties.py) although the linear zone is stable
        problems.append(f"alpha3 = {p.alpha3} must be <= alpha2 = {p.alpha2} (Han's ordering of the fal exponents)")
    if not problems:
        l1, l2, l3 = linear_gains(p)
        if not l1 * l2 > l3:
            problems.append(
                f"beta1..beta3 make the observer unstable near zero error: "
                f"need beta1*beta2*delta2^(alpha2-1) = "
                f"{l1 * l2:.6g} > beta3*delta3^(alpha3-1) = {l3:.6g}"
            )
    return problems
