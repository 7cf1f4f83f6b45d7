"""Aerodynamic coefficients of the BWB: lift, drag polar, side force, moments, surface effectiveness.

Conventions (``docs/aircraft-data.md``): body axes x forward, y right, z down; moments about the body-axes origin
(the nominal CG) with reference lengths b, c_A, b; rates nondimensionalised as p b/2V, q c_A/2V, r b/2V.
Surfaces, in the order used everywhere (``SURFACES``): inner elevon left/right, outer elevon left/right, split
drag rudder left/right. Elevons are positive trailing edge down; the pair's symmetric delta_e = (dL+dR)/2 and
differential delta_a = (dL-dR)/2 carry the table's derivatives, so each surface gets half of them. A split
drag rudder's effect depends on its opening |d|; delta_r = |d_left| - |d_right| > 0 yaws the nose left.

This module holds the coefficients in the form the runtime uses (:class:`AeroConstants`) and the allocator's
effectiveness matrix (numpy, initialisation only). The coefficient formulas themselves run inlined where they
are used, ``dynamics.derivatives``, ``allocation.allocate_moments`` and ``model.outputs`` (the per-step hot
path); their readable forms are in ``tests/reference/plant.py`` (``aero_coefficients``,
``bare_moment_coefficients``, ``surface_moment_coefficients``), which the tests hold the inlined code to.
"""

from __future__ import annotations

from typing import NamedTuple

from .params import AircraftParams

SURFACES = ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")


class AeroConstants(NamedTuple):
    """Coefficients in the form the hot path uses; per-surface values are half the pair's (see module doc).

    ``moment_scale`` is 1 for the nominal model and 1 + k_C for the true model with uncertainty, eq. (3)-(4).
    """

    S: float
    b: float
    c_A: float
    C_L0: float
    C_Lalpha: float
    C_Lq: float
    C_D0: float
    K_D: float
    CY_beta: float
    CY_p: float
    CY_r: float
    Cl_beta: float
    Cl_p: float
    Cl_r: float
    Cm_0: float
    Cm_alpha: float
    Cm_q: float
    Cn_beta: float
    Cn_p: float
    Cn_r: float
    CL_ie: float  # per surface: C_Ldelta_ie / 2
    CL_oe: float
    Cm_ie: float
    Cm_oe: float
    Cl_ie: float
    Cl_oe: float
    Cn_ie: float
    Cn_oe: float
    Cl_dr: float  # per rad of delta_r (not halved: one rudder opens at a time)
    Cn_dr: float
    CD_dr: float  # per rudder, per rad of |d|
    moment_scale: float


def make_aero_constants(p: AircraftParams, moment_scale: float = 1.0) -> AeroConstants:
    """Hot-path constants from the parameters; ``moment_scale`` = 1 + k_C for the uncertain model."""
    return AeroConstants(
        p.S, p.b, p.c_A, p.C_L0, p.C_Lalpha, p.C_Lq, p.C_D0, p.K_D, p.CY_beta, p.CY_p, p.CY_r,
        p.Cl_beta, p.Cl_p, p.Cl_r, p.Cm_0, p.Cm_alpha, p.Cm_q, p.Cn_beta, p.Cn_p, p.Cn_r,
        0.5 * p.C_Ldelta_ie, 0.5 * p.C_Ldelta_oe, 0.5 * p.Cm_delta_ie, 0.5 * p.Cm_delta_oe,
        0.5 * p.Cl_delta_ie, 0.5 * p.Cl_delta_oe, 0.5 * p.Cn_delta_ie, 0.5 * p.Cn_delta_oe,
        p.Cl_delta_dr, p.Cn_delta_dr, p.CD_delta_dr, moment_scale,
    )  # fmt: skip


def effectiveness_matrix(a: AeroConstants):
    """Moment-coefficient effectiveness of the five *virtual* controls, shape (3, 5) [1/rad] (numpy, init).

    Columns: ie_l, ie_r, oe_l, oe_r, delta_r (delta_r > 0 opens the left rudder, < 0 the right one); rows
    Cl, Cm, Cn. Multiply row-wise by Q S (b, c_A, b) for N.m/rad (the allocator's B_eff).
    """
    import numpy as np

    k = a.moment_scale
    return k * np.array(
        [
            [a.Cl_ie, -a.Cl_ie, a.Cl_oe, -a.Cl_oe, a.Cl_dr],
            [a.Cm_ie, a.Cm_ie, a.Cm_oe, a.Cm_oe, 0.0],
            [a.Cn_ie, -a.Cn_ie, a.Cn_oe, -a.Cn_oe, a.Cn_dr],
        ]
    )
