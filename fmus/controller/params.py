"""Parameters of the IFNTSM controller FMU (defaults: paper Tables 3 and 1) and their checks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

LAW_NAMES = {0: "NTSM", 1: "FNTSM", 2: "IFNTSM"}


def _p(default, unit: str, description: str):
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class ControllerParams:
    """Controller parameters; one FMU parameter per field (name, unit and description from the metadata).

    The surface gains and epsilon/sigma act on the *scaled* error ``error_scale * e`` (degrees by default),
    see ``docs/controller.md``; the unit of those parameters therefore follows ``error_scale`` and is not
    declared.
    """

    law: int = _p(2, "", "Sliding surface and law: 0 NTSM (eq. 11), 1 FNTSM (eq. 12, gamma = 0), 2 IFNTSM (eq. 12)")
    use_eso: bool = _p(
        False, "", "true: law (20), the observer's D_hat replaces F x2 + d; false: law (15) with nominal F x2"
    )
    eso_input_measured: bool = _p(
        True, "", "a_* outputs = B U_ach from the achieved moment (true) or B U_cmd, the paper's literal form"
    )
    error_scale: float = _p(
        180.0 / math.pi,
        "",
        "Multiplies e and e_dot before surface and law: 180/pi = degrees (default), 1 = rad",
    )
    alpha: float = _p(1.0, "", "Surface gain alpha of the e^(h/g) term, eq. (12) (scaled error units)")
    beta: float = _p(1.0, "", "Surface gain beta > 0 of the e_dot^(h/g) term, eqs. (11)-(12)")
    gamma: float = _p(1.0, "", "Surface gain gamma of the e^(mh/ng) term, eq. (12); unused by NTSM/FNTSM")
    h: int = _p(13, "", "Odd integer h of the powers h/g, 2 > h/g > 1 (Theorem 1)")
    g: int = _p(11, "", "Odd integer g of the powers h/g, 2 > h/g > 1 (Theorem 1)")
    m: int = _p(11, "", "Odd integer m of the power mh/ng, m > n (eq. 12)")
    n: int = _p(9, "", "Odd integer n of the power mh/ng, m > n (eq. 12)")
    epsilon_phi: float = _p(20.0, "", "Switching gain epsilon of the roll channel, scaled error units/s^2")
    epsilon_theta: float = _p(20.0, "", "Switching gain epsilon of the pitch channel, scaled error units/s^2")
    epsilon_psi: float = _p(20.0, "", "Switching gain epsilon of the yaw channel, scaled error units/s^2")
    sigma: float = _p(0.8, "", "Boundary layer of s/(|s|+sigma) replacing sgn(s) (Sect. 4); 0 gives sgn(s)")
    Ix: float = _p(2007535.0, "kg.m2", "Nominal moment of inertia Ix used for B and F, eq. (8) (Table 1)")
    Iy: float = _p(2183303.0, "kg.m2", "Nominal moment of inertia Iy used for B and F, eq. (8) (Table 1)")
    Iz: float = _p(1128960.0, "kg.m2", "Nominal moment of inertia Iz used for B and F, eq. (8) (Table 1)")
    Ixz: float = _p(-71383.0, "kg.m2", "Nominal product of inertia Ixz (tensor holds -Ixz, eq. 1) (Table 1)")

    # the modelDescription's min/max (closed: check_params also refuses the strict ends, e.g. beta = 0)
    LIMITS: ClassVar[dict] = {
        "law": (0, 2),
        **{name: (1, None) for name in ("h", "g", "m", "n")},
        **{name: (0.0, None) for name in ("alpha", "beta", "gamma", "sigma", "error_scale", "Ix", "Iy", "Iz")},
        **{f"epsilon_{a}": (0.0, None) for a in ("phi", "theta", "psi")},
    }


def _odd_problem(name: str, value: int) -> str | None:
    if value <= 0 or value % 2 == 0:
        return f"{name} = {value} must be a positive odd integer (paper: g, h, m, n positive odd, 2 > h/g > 1, m > n)"
    return None


def check_params(p: ControllerParams) -> list[str]:
    """Every problem with ``p``, one message per parameter (empty list: the parameters are usable).

    Conditions: Theorem 1 (2 > h/g > 1, m > n, h, g, m, n odd), eq. (12) (alpha, beta, gamma >= 0, beta > 0),
    Theorem 1 (epsilon >= 0), a positive definite nominal inertia (B of eq. 8 exists).
    """
    problems = [
        f"{f.name} = {getattr(p, f.name)} is not finite"
        for f in fields(p)
        if isinstance(getattr(p, f.name), float) and not math.isfinite(getattr(p, f.name))
    ]
    if p.law not in LAW_NAMES:
        problems.append(f"law = {p.law} must be 0 (NTSM), 1 (FNTSM) or 2 (IFNTSM)")
    problems += [msg for name in ("h", "g", "m", "n") if (msg := _odd_problem(name, getattr(p, name)))]
    if p.g > 0 and not 1.0 < p.h / p.g < 2.0:
        problems.append(f"h/g = {p.h}/{p.g} must satisfy 2 > h/g > 1 (Theorem 1: no singular term)")
    if p.m <= p.n:
        problems.append(f"m = {p.m} must be greater than n = {p.n} (eq. 12)")
    for name in ("alpha", "beta", "gamma"):
        if getattr(p, name) < 0.0:
            problems.append(f"{name} = {getattr(p, name)} must be >= 0 (eq. 12)")
    if p.beta == 0.0:
        problems.append("beta = 0 is not allowed: the surface divides by beta (eqs. 11-12)")
    for name in ("epsilon_phi", "epsilon_theta", "epsilon_psi", "sigma"):
        if getattr(p, name) < 0.0:
            problems.append(f"{name} = {getattr(p, name)} must be >= 0")
    if not p.error_scale > 0.0:
        problems.append(f"error_scale = {p.error_scale} must be > 0 (180/pi for degrees, 1 for radians)")
    for name in ("Ix", "Iy", "Iz"):
        if not getattr(p, name) > 0.0:
            problems.append(f"{name} = {getattr(p, name)} must be > 0 kg.m2")
    if p.Ix > 0.0 and p.Iz > 0.0 and not p.Ix * p.Iz - p.Ixz**2 > 0.0:
        problems.append(f"Ixz = {p.Ixz} makes the inertia singular: need Ix*Iz > Ixz^2 (B of eq. 8)")
    return problems
