"""The plant called directly: build once from parameters, then pure functions of (model, state, t, command).

``build_model`` trims the aircraft and precomputes every constant (numpy allowed here); ``advance`` integrates
one communication step in fixed RK4 substeps of plain float arithmetic; ``outputs`` gives the FMU's outputs.
Nothing here knows FMI: ``slave.py`` is a thin wrapper, and tests and benchmarks call these functions.

Within one substep [t, t+h] the command is held, the allocator runs once at t on the state at t, the
actuators are advanced exactly (``actuators.step_actuators``), and the rigid body is integrated by classic RK4
with the deflections interpolated linearly between their values at t and t+h. The true (uncertain) model acts
on substeps starting at t >= t_uncertainty (1e-9 relative tolerance for the rounding of t0 + k h).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from .actuators import ActuatorConstants, lag_factor, make_actuator_constants, step_actuators
from .aero import SURFACES, bare_moment_coefficients, surface_moment_coefficients
from .allocation import AllocatorTables, allocate_moments, make_allocator
from .dynamics import (
    STATE_NAMES,
    DynamicsConstants,
    air_data,
    derivatives,
    euler_accelerations,
    lumped_disturbance,
    make_dynamics_constants,
)
from .params import AircraftParams, check_params
from .trim import TrimResult, trim_aircraft, trim_state

THETA_MAX = math.radians(89.9)  # Euler angles of eq. (6) are singular at 90 deg
V_MIN = 1.0  # m/s: below this the aerodynamic angles are undefined
H_MIN, H_MAX = 0.0, 32000.0  # m: ground and top of the ISA model

OUTPUT_NAMES = (
    "phi", "theta", "psi", "p", "q", "r", "phi_dot", "theta_dot", "psi_dot", "u", "v", "w", "V", "alpha",
    "beta", "h", "delta_ie_l", "delta_ie_r", "delta_oe_l", "delta_oe_r", "delta_dr_l", "delta_dr_r",
    "L_ctrl", "M_ctrl", "N_ctrl", "L_ach", "M_ach", "N_ach", "D_phi", "D_theta", "D_psi", "thrust",
    "delta_e_trim",
)  # fmt: skip


class DomainError(ValueError):
    """The state left the model's domain (Euler singularity, NaN, ground); the message says what and when."""


class PlantState(NamedTuple):
    """State of the plant between steps (JSON-friendly: two tuples of floats)."""

    x: tuple[float, ...]  # (12,) see dynamics.STATE_NAMES
    delta: tuple[float, ...]  # (6,) actual deflections [rad], order aero.SURFACES


@dataclass(frozen=True)
class PlantModel:
    """Constant during a run: parameters, trim, nominal and true constants, allocator, actuators."""

    params: AircraftParams
    trim: TrimResult
    nominal: DynamicsConstants
    uncertain: DynamicsConstants
    allocator: AllocatorTables
    actuators: ActuatorConstants


def build_model(p: AircraftParams) -> PlantModel:
    """Check the parameters, trim the aircraft and precompute all constants.

    Raises
    ------
    ValueError
        Listing every parameter problem (``params.check_params``), or ``trim.TrimError``.
    """
    problems = check_params(p)
    if problems:
        raise ValueError("plant: invalid parameters: " + "; ".join(problems))
    trim = trim_aircraft(p)
    nominal = make_dynamics_constants(p, trim.thrust, uncertain=False)
    uncertain = make_dynamics_constants(p, trim.thrust, uncertain=True)
    allocator = make_allocator(p, nominal.aero, nominal.inertia_inv, trim.deflections)
    return PlantModel(p, trim, nominal, uncertain, allocator, make_actuator_constants(p))


def initial_state(model: PlantModel) -> PlantState:
    """Trim state (plus the p_0, q_0, r_0 parameters) and trim deflections."""
    p = model.params
    x = trim_state(p, model.trim.alpha, model.trim.V)
    x[3], x[4], x[5] = p.p_0, p.q_0, p.r_0
    return PlantState(tuple(x), tuple(model.trim.deflections))


def constants_at(model: PlantModel, t: float) -> DynamicsConstants:
    """True-model constants from time ``t`` [s] on: the uncertain ones from t_uncertainty on."""
    t_u = model.params.t_uncertainty
    return model.uncertain if t >= t_u - 1e-9 * max(1.0, abs(t_u)) else model.nominal


def rk4_step(t: float, x, h: float, d0, d_mid, d1, k: DynamicsConstants) -> list[float]:
    """One classic RK4 step of ``dynamics.derivatives`` with deflections d0, d_mid, d1 at t, t+h/2, t+h."""
    hh = 0.5 * h
    k1 = derivatives(t, x, d0, k)
    # zip without strict=True: lengths are fixed by construction and this is the hot path (B905)
    k2 = derivatives(t + hh, [a + hh * b for a, b in zip(x, k1)], d_mid, k)  # noqa: B905
    k3 = derivatives(t + hh, [a + hh * b for a, b in zip(x, k2)], d_mid, k)  # noqa: B905
    k4 = derivatives(t + h, [a + h * b for a, b in zip(x, k3)], d1, k)  # noqa: B905
    h6 = h / 6.0
    return [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]  # noqa: B905


def step(model: PlantModel, state: PlantState, t: float, h: float, command, factor: float | None = None):
    """Advance one substep [t, t+h] [s]; ``command``: (L, M, N) [N.m] with allocation, else 6 deflections.

    ``factor`` is ``actuators.lag_factor(h, tau)`` if the caller has it. Returns the new ``PlantState``.
    """
    act = model.actuators
    if factor is None:
        factor = lag_factor(h, act.tau)
    if model.params.allocation:
        d_cmd = allocate_moments(command, state.x, state.delta, model.allocator, h)
    else:
        d_cmd = command
    d0 = state.delta
    d1 = step_actuators(d0, d_cmd, h, act, factor)
    d_mid = [0.5 * (a + b) for a, b in zip(d0, d1)]  # noqa: B905 (hot path, both 6 long)
    x1 = rk4_step(t, state.x, h, d0, d_mid, d1, constants_at(model, t))
    return PlantState(tuple(x1), d1)


def substeps(model: PlantModel, dt: float) -> tuple[int, float]:
    """Number of RK4 substeps and their length for a communication step ``dt`` [s] (length <= max_substep)."""
    n = max(1, math.ceil(dt / model.params.max_substep - 1e-9))
    return n, dt / n


def advance(model: PlantModel, state: PlantState, t: float, dt: float, command) -> PlantState:
    """Advance one communication step [t, t+dt] with the command held; substep times are t + j h.

    Raises
    ------
    DomainError
        When the state leaves the model's domain; the message names the variable and the time.
    """
    n, h = substeps(model, dt)
    factor = lag_factor(h, model.actuators.tau)
    for j in range(n):
        state = step(model, state, t + j * h, h, command, factor)
        check_domain(state, t + (j + 1) * h)
    return state


def check_domain(state: PlantState, t: float) -> None:
    """Raise ``DomainError`` if the state is NaN/inf, |theta| >= 89.9 deg, V < 1 m/s or h outside 0-32 km."""
    x = state.x
    s = sum(x) + sum(state.delta)
    if s - s != 0.0:  # NaN or inf somewhere
        names = STATE_NAMES + tuple("delta_" + n for n in SURFACES)
        bad = next(n for n, v in zip(names, x + state.delta, strict=True) if not math.isfinite(v))
        raise DomainError(
            f"plant: state {bad} became non-finite at t = {t:.6g} s; reduce max_substep or the inputs"
        )
    theta = x[7]
    if abs(theta) >= THETA_MAX:
        raise DomainError(
            f"plant: theta reached {math.degrees(theta):.2f} deg at t = {t:.6g} s (Euler angles of eq. (6) "
            "are singular at 90 deg); the model cannot fly vertical attitudes"
        )
    V2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    if V2 < V_MIN * V_MIN:
        raise DomainError(f"plant: airspeed V fell to {math.sqrt(V2):.3g} m/s at t = {t:.6g} s (needs V > 1)")
    if not H_MIN <= x[11] < H_MAX:
        raise DomainError(f"plant: altitude h = {x[11]:.6g} m at t = {t:.6g} s is outside 0-32000 m (ISA)")


def outputs(model: PlantModel, state: PlantState, t: float) -> tuple[float, ...]:
    """All outputs at time ``t``, in the order of ``OUTPUT_NAMES`` (SI units).

    L_ctrl.. : surface moment of the *true* model [N.m]. L_ach.. : total moment of the *nominal* model at the
    measured deflections [N.m] (= the command while no surface lags or saturates). D_phi.. : true lumped
    disturbance D = X_ddot - B_nom U_ach, eq. (16) [rad/s^2].
    """
    x, d = state.x, state.delta
    k = constants_at(model, t)
    xd = derivatives(t, x, d, k)
    phi, theta = x[6], x[7]
    X_ddot = euler_accelerations(phi, theta, xd[6], xd[7], xd[8], xd[3:6])
    V, alpha, beta, Q = air_data(x)
    if model.nominal.aero_on:
        a = model.nominal.aero
        half = 0.5 / V
        bare = bare_moment_coefficients(alpha, beta, x[3] * a.b * half, x[4] * a.c_A * half, x[5] * a.b * half, a)
        surf = surface_moment_coefficients(d, a)
        Sb, Sc = Q * a.S * a.b, Q * a.S * a.c_A
        u_ach = (Sb * (bare[0] + surf[0]), Sc * (bare[1] + surf[1]), Sb * (bare[2] + surf[2]))
        kc = k.aero.moment_scale / a.moment_scale  # the true model differs from the nominal only by 1 + k_C
        ctrl = (kc * Sb * surf[0], kc * Sc * surf[1], kc * Sb * surf[2])
    else:
        u_ach = ctrl = (0.0, 0.0, 0.0)
    D = lumped_disturbance(x, X_ddot, u_ach, model.nominal.inertia_inv)
    return (
        phi, theta, x[8], x[3], x[4], x[5], xd[6], xd[7], xd[8], x[0], x[1], x[2], V, alpha, beta, x[11],
        *d, *ctrl, *u_ach, *D, model.nominal.thrust, model.trim.delta_e,
    )  # fmt: skip


def outputs_dict(model: PlantModel, state: PlantState, t: float) -> dict[str, float]:
    """``outputs`` as a name -> value dict."""
    return dict(zip(OUTPUT_NAMES, outputs(model, state, t), strict=True))


def simulate(model: PlantModel, t_end: float, dt: float, command_fn=None, t0: float = 0.0, state=None):
    """Run the plant alone from ``t0`` to ``t_end`` with communication step ``dt``; times t0 + k dt.

    ``command_fn(t, out) -> command`` (``out``: the outputs dict at t) gives the held command for [t, t+dt];
    default: zero moment with allocation, trim deflections without. Returns ``(times, rows)`` with ``rows`` a
    list of output tuples (``OUTPUT_NAMES``), the first at t0.
    """
    if state is None:
        state = initial_state(model)
    n = round((t_end - t0) / dt)
    times, rows = [], []
    for i in range(n + 1):
        t = t0 + i * dt
        out = outputs(model, state, t)
        times.append(t)
        rows.append(out)
        if i == n:
            break
        if command_fn is not None:
            command = command_fn(t, dict(zip(OUTPUT_NAMES, out, strict=True)))
        else:
            command = (0.0, 0.0, 0.0) if model.params.allocation else model.trim.deflections
        state = advance(model, state, t, dt, command)
    return times, rows
