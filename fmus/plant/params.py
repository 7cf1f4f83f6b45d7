"""Parameters of the BWB aircraft plant: one frozen dataclass, every field an FMU parameter.

Provenance is in each field's description: "Table 1"/"Table 2" are the paper's tables, "aircraft-data" is
``docs/aircraft-data.md`` (a vortex-lattice/DATCOM *estimate*: the paper gives no moment derivatives).
Angles are in rad, rates in rad/s; derivatives are per rad of angle or of nondimensional rate
(p b/2V, q c_A/2V, r b/2V). Body axes: x forward, y right, z down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

DEG = math.pi / 180.0


def _p(default, unit: str, description: str):
    return field(default=default, metadata={"unit": unit, "description": description})


_POSITIVE = (
    "m", "S", "b", "c_A", "I_x", "I_y", "I_z", "Ma_0", "delta_max_ie", "delta_max_oe", "delta_max_dr",
    "rate_max_ie", "rate_max_oe", "rate_max_dr", "tau_act", "w_ie", "w_oe", "w_dr", "max_substep",
)


@dataclass(frozen=True)
class AircraftParams:
    """Everything that defines the plant: Table 1-2, the estimated derivatives, uncertainty and switches."""

    # --- mass, geometry, inertia (Table 1) -------------------------------------------------------------
    m: float = _p(109260.0, "kg", "aircraft mass (Table 1)")
    S: float = _p(407.0, "m2", "wing reference area (Table 1)")
    b: float = _p(72.9, "m", "wing span, lateral reference length (Table 1)")
    c_A: float = _p(7.8, "m", "mean aerodynamic chord, pitch reference length (Table 1)")
    I_x: float = _p(2007535.0, "kg.m2", "roll moment of inertia about the body-axes origin (Table 1)")
    I_y: float = _p(2183303.0, "kg.m2", "pitch moment of inertia about the body-axes origin (Table 1)")
    I_z: float = _p(1128960.0, "kg.m2", "yaw moment of inertia about the body-axes origin (Table 1)")
    I_xz: float = _p(
        -71383.0, "kg.m2", "product of inertia; the tensor holds -I_xz off the diagonal, eq. (1) (Table 1)"
    )
    I_xy: float = _p(0.0, "kg.m2", "product of inertia; tensor holds -I_xy, eq. (1) (0: symmetric aircraft)")
    I_yz: float = _p(0.0, "kg.m2", "product of inertia; tensor holds -I_yz, eq. (1) (0: symmetric aircraft)")
    g_0: float = _p(9.80665, "m/s2", "gravitational acceleration (standard gravity)")

    # --- initial condition (Section 4) ---------------------------------------------------------------
    h_0: float = _p(12000.0, "m", "initial geometric altitude, trim condition (Table 1: 12 km)")
    Ma_0: float = _p(0.6, "", "initial Mach number, trim condition (Table 1)")
    alpha_0: float = _p(
        3.85 * DEG,
        "rad",
        "trim angle of attack of Table 1 (3.85 deg): first guess of the trim solver; start alpha when no "
        "trim is solved (aero, gravity or thrust switched off)",
    )
    psi_0: float = _p(0.0, "rad", "initial heading (Section 4: 0)")
    p_0: float = _p(0.0, "rad/s", "initial roll rate added to the trim state (Section 4: 0)")
    q_0: float = _p(0.0, "rad/s", "initial pitch rate added to the trim state (Section 4: 0)")
    r_0: float = _p(0.0, "rad/s", "initial yaw rate added to the trim state (Section 4: 0)")

    # --- bare-airframe aerodynamics (Table 1 and aircraft-data estimate) ------------------------------
    C_L0: float = _p(0.1752, "", "lift coefficient at zero angle of attack (Table 1)")
    C_Lalpha: float = _p(5.36, "1/rad", "lift curve slope (Table 1)")
    C_Lq: float = _p(4.1, "1/rad", "lift due to pitch rate q c_A/2V (aircraft-data, VLM)")
    C_D0: float = _p(
        0.00847, "", "zero-lift drag, from Table 1 L/D = 31.8 as (L/D)max at cruise (aircraft-data)"
    )
    K_D: float = _p(0.0292, "", "induced drag factor, C_D = C_D0 + K_D C_L^2 (aircraft-data, e = 0.835)")
    CY_beta: float = _p(-0.08, "1/rad", "side force due to sideslip (aircraft-data estimate, no fins)")
    CY_p: float = _p(0.0, "1/rad", "side force due to roll rate p b/2V (aircraft-data: set to 0)")
    CY_r: float = _p(0.0, "1/rad", "side force due to yaw rate r b/2V (aircraft-data: set to 0)")
    Cl_beta: float = _p(-0.05, "1/rad", "rolling moment due to sideslip (aircraft-data, VLM)")
    Cl_p: float = _p(-0.51, "1/rad", "roll damping, per p b/2V (aircraft-data, VLM)")
    Cl_r: float = _p(0.12, "1/rad", "rolling moment due to yaw rate r b/2V (aircraft-data, strip theory)")
    Cm_0: float = _p(0.0113, "", "pitching moment at zero alpha, reflexed section (aircraft-data)")
    Cm_alpha: float = _p(-0.161, "1/rad", "pitch stiffness, static margin 3% c_A (aircraft-data)")
    Cm_q: float = _p(-3.0, "1/rad", "pitch damping, per q c_A/2V (aircraft-data, VLM)")
    Cn_beta: float = _p(0.003, "1/rad", "yaw stiffness (aircraft-data, DATCOM; sign uncertain)")
    Cn_p: float = _p(-0.06, "1/rad", "yawing moment due to roll rate p b/2V (aircraft-data)")
    Cn_r: float = _p(-0.010, "1/rad", "yaw damping, per r b/2V (aircraft-data, DATCOM)")

    # --- control derivatives (aircraft-data, VLM); elevons per rad of the pair's delta_e or delta_a ------
    C_Ldelta_ie: float = _p(
        0.93, "1/rad", "inner elevon pair lift per rad of delta_e = (dL+dR)/2 (aircraft-data)"
    )
    Cm_delta_ie: float = _p(0.07, "1/rad", "inner elevon pair pitch per rad of delta_e (aircraft-data)")
    Cl_delta_ie: float = _p(
        0.066, "1/rad", "inner elevon pair roll per rad of delta_a = (dL-dR)/2 (aircraft-data)"
    )
    Cn_delta_ie: float = _p(
        -0.003, "1/rad", "inner elevon pair adverse yaw per rad of delta_a (aircraft-data)"
    )
    C_Ldelta_oe: float = _p(
        1.11, "1/rad", "outer elevon pair lift per rad of delta_e = (dL+dR)/2 (aircraft-data)"
    )
    Cm_delta_oe: float = _p(-0.55, "1/rad", "outer elevon pair pitch per rad of delta_e (aircraft-data)")
    Cl_delta_oe: float = _p(
        0.29, "1/rad", "outer elevon pair roll per rad of delta_a = (dL-dR)/2 (aircraft-data)"
    )
    Cn_delta_oe: float = _p(
        -0.015, "1/rad", "outer elevon pair adverse yaw per rad of delta_a (aircraft-data)"
    )
    Cn_delta_dr: float = _p(
        -0.0145, "1/rad", "split drag rudder yaw per rad of delta_r = |d_left|-|d_right| (aircraft-data)"
    )
    CD_delta_dr: float = _p(
        0.032, "1/rad", "drag of each split drag rudder per rad of |deflection| (aircraft-data)"
    )
    Cl_delta_dr: float = _p(
        0.0, "1/rad", "split drag rudder roll per rad of delta_r (aircraft-data: about 0)"
    )

    # --- actuators (Table 2) ------------------------------------------------------------------------
    delta_max_ie: float = _p(20.0 * DEG, "rad", "inner elevon deflection limit, +/- (Table 2: 20 deg)")
    delta_max_oe: float = _p(20.0 * DEG, "rad", "outer elevon deflection limit, +/- (Table 2: 20 deg)")
    delta_max_dr: float = _p(20.0 * DEG, "rad", "split drag rudder deflection limit, +/- (Table 2: 20 deg)")
    rate_max_ie: float = _p(100.0 * DEG, "rad/s", "inner elevon rate limit, +/- (Table 2: 100 deg/s)")
    rate_max_oe: float = _p(100.0 * DEG, "rad/s", "outer elevon rate limit, +/- (Table 2: 100 deg/s)")
    rate_max_dr: float = _p(100.0 * DEG, "rad/s", "split drag rudder rate limit, +/- (Table 2: 100 deg/s)")
    tau_act: float = _p(0.05, "s", "time constant of every first-order actuator (assumed; paper gives none)")
    actuator_order: int = _p(
        1, "", "actuator model: 1 first-order lag (tau_act), 2 second-order (omega_act, zeta_act); same limits"
    )
    omega_act: float = _p(40.0, "rad/s", "natural frequency of the second-order actuators (actuator_order 2)")
    zeta_act: float = _p(0.7, "", "damping ratio of the second-order actuators (actuator_order 2)")
    delay_act: float = _p(
        0.0, "s", "transport delay of the six surface commands (substeps plus a fraction; 0: none)"
    )

    # --- uncertainty injection, eqs. (3)-(5) ---------------------------------------------------------
    k_I: float = _p(0.0, "", "inertia uncertainty: true tensor = (1+k_I) I, eq. (3) (Section 4: +/-0.3)")
    k_C: float = _p(
        0.0, "", "aero moment uncertainty: true C_M = (1+k_C) C_M, eqs. (3)-(4) (Section 4: +/-0.3)"
    )
    dx_cg: float = _p(0.0, "m", "true CG offset along body x from the reference point (Section 4: 10% c_A)")
    dy_cg: float = _p(0.0, "m", "true CG offset along body y from the reference point (Section 4: 2% c_A)")
    dz_cg: float = _p(0.0, "m", "true CG offset along body z from the reference point (Section 4: 2% c_A)")
    t_uncertainty: float = _p(5.0, "s", "time from which k_I, k_C and the CG offset act (Section 4: 5 s)")
    t_uncertainty_ramp: float = _p(
        0.0, "s", "k_I, k_C and the CG offset grow linearly from 0 over this time from t_uncertainty (0: a step)"
    )

    # --- allocation and switches ---------------------------------------------------------------------
    allocation: bool = _p(
        True, "", "true: inputs L_cmd, M_cmd, N_cmd (total moment) are allocated to the surfaces; "
        "false: inputs delta_*_cmd drive the actuators directly"
    )
    allocation_rate_aware: bool = _p(
        True,
        "",
        "allocator limits each surface to what it reaches without rate saturation (|d - d_now| <= "
        "rate_max max(tau_act, h)) and redistributes the rest",
    )
    w_ie: float = _p(1.0, "", "allocator weight of the inner elevons (larger: used less)")
    w_oe: float = _p(1.0, "", "allocator weight of the outer elevons (larger: used less)")
    w_dr: float = _p(1.0, "", "allocator weight of the split drag rudders (larger: used less)")
    aero_on: bool = _p(True, "", "aerodynamic forces and moments on (false only for physics tests)")
    gravity_on: bool = _p(True, "", "gravity on (false only for physics tests)")
    thrust_on: bool = _p(True, "", "constant trim thrust on (false only for physics tests)")

    # --- numerics --------------------------------------------------------------------------------------
    max_substep: float = _p(0.001, "s", "largest fixed RK4 substep inside one do_step")

    # the modelDescription's min/max: the closure of what check_params accepts (it also refuses the strict
    # ends, m = 0 or Ma_0 = 0.95); the inertia tensor and the CG offset are checked together, not here
    LIMITS: ClassVar[dict] = {
        **{name: (0.0, None) for name in _POSITIVE},
        "Ma_0": (0.0, 0.95),
        "max_substep": (0.0, 0.1),
        "g_0": (0.0, None),
        "h_0": (0.0, 32000.0),
        "alpha_0": (-30.0 * DEG, 30.0 * DEG),
        "k_I": (-1.0, None),
        "k_C": (-1.0, None),
        "actuator_order": (1, 2),
        "omega_act": (0.0, None),
        "zeta_act": (0.0, None),
        "delay_act": (0.0, 1.0),
        "t_uncertainty_ramp": (0.0, None),
    }


# Eqs. (3)-(5): the uncertainty parameters act only from t_uncertainty on (model.constants_at and
# uncertainty_fraction read them only for t >= t_uncertainty; the trim and the nominal model never do), so a run
# is the same as a nominal one up to then whatever their values (tests/unit/test_plant_late_params.py).
UNCERTAINTY_PARAMS = ("k_I", "k_C", "dx_cg", "dy_cg", "dz_cg", "t_uncertainty_ramp")


def check_params(p: AircraftParams) -> list[str]:
    """Every problem with ``p``, one clear line each (empty list: the parameters are usable).

    Checks finiteness, signs, the inertia tensor (positive definite nominally, with (1+k_I) and about the
    shifted CG) and the ranges the model is valid in (ISA 0-32 km, subsonic, |alpha_0| < 30 deg).
    """
    problems = []
    for f in fields(p):
        value = getattr(p, f.name)
        if not isinstance(value, bool) and not math.isfinite(value):
            problems.append(f"{f.name} = {value} must be a finite number ({f.metadata['description']})")
    if problems:
        return problems
    for name in _POSITIVE:
        value = getattr(p, name)
        if value <= 0.0:
            unit = _unit_of(name)
            problems.append(f"{name} = {value:g} must be > 0{' ' + unit if unit else ''}")
    if p.g_0 < 0.0:
        problems.append(f"g_0 = {p.g_0:g} must be >= 0 m/s2")
    if not 0.0 <= p.h_0 < 32000.0:
        problems.append(f"h_0 = {p.h_0:g} m is outside the ISA range of the model (0 to 32000 m)")
    if p.Ma_0 >= 0.95:
        problems.append(f"Ma_0 = {p.Ma_0:g}: the aerodynamic model is subsonic, use Ma_0 < 0.95")
    if abs(p.alpha_0) >= 30.0 * DEG:
        problems.append(f"alpha_0 = {p.alpha_0:g} rad must be within +/-30 deg (linear aerodynamics)")
    if p.k_I <= -1.0:
        problems.append(f"k_I = {p.k_I:g} must be > -1 (true inertia (1+k_I) I must stay positive)")
    if p.k_C <= -1.0:
        problems.append(f"k_C = {p.k_C:g} must be > -1 (a moment scale 1+k_C <= 0 reverses every moment)")
    if p.actuator_order not in (1, 2):
        problems.append(f"actuator_order = {p.actuator_order} must be 1 (first-order) or 2 (second-order)")
    for name in ("omega_act", "zeta_act"):
        if not getattr(p, name) > 0.0:
            problems.append(f"{name} = {getattr(p, name):g} must be > 0 (second-order actuator)")
    if not 0.0 <= p.delay_act <= 1.0:
        problems.append(f"delay_act = {p.delay_act:g} s must be within 0 .. 1 s")
    if p.t_uncertainty_ramp < 0.0:
        problems.append(f"t_uncertainty_ramp = {p.t_uncertainty_ramp:g} s must be >= 0 (0: a step)")
    if p.max_substep > 0.1:
        problems.append(f"max_substep = {p.max_substep:g} s is too coarse for RK4 and actuators; use <= 0.1")
    if not problems:
        problems += _check_inertia(p)
    return problems


def _unit_of(name: str) -> str:
    for f in fields(AircraftParams):
        if f.name == name:
            return f.metadata.get("unit", "")
    return ""


def inertia_tensor(p: AircraftParams, scale: float = 1.0) -> tuple[tuple[float, float, float], ...]:
    """Inertia tensor I of eq. (1) about the body-axes origin, shape (3, 3) as nested tuples [kg m^2]."""
    return (
        (scale * p.I_x, -scale * p.I_xy, -scale * p.I_xz),
        (-scale * p.I_xy, scale * p.I_y, -scale * p.I_yz),
        (-scale * p.I_xz, -scale * p.I_yz, scale * p.I_z),
    )


def _check_inertia(p: AircraftParams) -> list[str]:
    import numpy as np

    problems = []
    nominal = np.array(inertia_tensor(p))
    if np.linalg.eigvalsh(nominal).min() <= 0.0:
        problems.append("inertia tensor (I_x, I_y, I_z, I_xy, I_xz, I_yz) is not positive definite")
        return problems
    r = np.array([p.dx_cg, p.dy_cg, p.dz_cg])
    true = np.array(inertia_tensor(p, 1.0 + p.k_I))
    about_cg = true - p.m * (r @ r * np.eye(3) - np.outer(r, r))
    if np.linalg.eigvalsh(about_cg).min() <= 0.0:
        problems.append(
            f"CG offset ({p.dx_cg:g}, {p.dy_cg:g}, {p.dz_cg:g}) m is too large for the inertia: the "
            "inertia about the shifted CG is not positive definite"
        )
    return problems
