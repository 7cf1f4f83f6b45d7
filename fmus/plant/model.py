"""The plant called directly: build once from parameters, then pure functions of (model, state, t, command).

``build_model`` trims the aircraft and precomputes every constant (numpy allowed here); ``advance`` integrates
one communication step in fixed RK4 substeps of plain float arithmetic; ``outputs`` gives the FMU's outputs.
Nothing here knows FMI: ``slave.py`` is a thin wrapper, and tests and benchmarks call these functions.

Within one substep [t, t+h] the command is held, the allocator runs once at t on the state at t, the
actuators are advanced exactly (``actuators.step_actuators``), and the rigid body is integrated by classic RK4
with the deflections interpolated linearly between their values at t and t+h. The true (uncertain) model acts
on substeps starting at t >= t_uncertainty (1e-9 relative tolerance for the rounding of t0 + k h); with
``t_uncertainty_ramp`` > 0 it grows linearly over that time (constants rebuilt per substep until it is complete).

Variants, all off by default (then the code path and every float operation are those of the first-order
model): second-order actuators (``actuators.step_actuators2``, the surface rates kept in ``PlantState.rate``)
and a transport delay of the six surface commands (a delay line on the substep grid, ``PlantState.queue``,
filled with the trim deflections before t0 + delay_act).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from . import atmosphere, dynamics, kinematics
from .actuators import (
    ActuatorConstants,
    lag_factor,
    make_actuator_constants,
    second_order_transition,
    step_actuators,
    step_actuators2,
)
from .aero import SURFACES
from .allocation import AllocatorTables, allocate_moments, make_allocator
from .dynamics import STATE_NAMES, DynamicsConstants, make_dynamics_constants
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
    """State of the plant between steps (JSON-friendly: tuples of floats)."""

    x: tuple[float, ...]  # (12,) see dynamics.STATE_NAMES
    delta: tuple[float, ...]  # (6,) actual deflections [rad], order aero.SURFACES
    rate: tuple[float, ...] = ()  # (6,) surface rates [rad/s], second-order actuators only
    queue: tuple[tuple[float, ...], ...] = ()  # delayed surface commands [rad], oldest first (delay_act > 0)


@dataclass(frozen=True)
class PlantModel:
    """Constant during a run: parameters, trim, nominal and true constants, allocator, actuators."""

    params: AircraftParams
    trim: TrimResult
    nominal: DynamicsConstants
    uncertain: DynamicsConstants
    allocator: AllocatorTables
    actuators: ActuatorConstants
    t_switch: float  # s: the uncertain constants act from here on (t_uncertainty, less a rounding margin)
    t_full: float = 0.0  # s: the ramp (t_uncertainty_ramp > 0) is complete from here on
    cache: dict = field(default_factory=dict, compare=False)  # per substep: delay split, transition; ramp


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
    t_switch = p.t_uncertainty - 1e-9 * max(1.0, abs(p.t_uncertainty))  # a grid time t0 + k h may fall just short
    t_full = t_switch + p.t_uncertainty_ramp
    return PlantModel(p, trim, nominal, uncertain, allocator, make_actuator_constants(p), t_switch, t_full)


def initial_state(model: PlantModel) -> PlantState:
    """Trim state (plus the p_0, q_0, r_0 parameters) and trim deflections."""
    p = model.params
    x = trim_state(p, model.trim.alpha, model.trim.V)
    x[3], x[4], x[5] = p.p_0, p.q_0, p.r_0
    rate = (0.0,) * 6 if model.actuators.order == 2 else ()
    return PlantState(tuple(x), tuple(model.trim.deflections), rate)


def constants_at(model: PlantModel, t: float) -> DynamicsConstants:
    """True-model constants from time ``t`` [s] on: the uncertain ones from t_uncertainty on (ramped if asked)."""
    if t < model.t_switch:
        return model.nominal
    if t < model.t_full:
        return _ramp_constants(model, t)
    return model.uncertain


def uncertainty_fraction(p: AircraftParams, t: float) -> float:
    """Fraction (0..1) of k_I, k_C and the CG offset acting at ``t`` [s]: a step, or a linear ramp."""
    if t < p.t_uncertainty:
        return 0.0
    if p.t_uncertainty_ramp > 0.0:
        return min(1.0, (t - p.t_uncertainty) / p.t_uncertainty_ramp)
    return 1.0


def _ramp_constants(model: PlantModel, t: float) -> DynamicsConstants:
    """Constants part-way through the ramp; the last one is kept (outputs at t and the next substep share it)."""
    last = model.cache.get("ramp")
    if last is not None and last[0] == t:
        return last[1]
    p = model.params
    k = make_dynamics_constants(p, model.trim.thrust, uncertain=True, scale=max(0.0, uncertainty_fraction(p, t)))
    model.cache["ramp"] = (t, k)
    return k


def _delay_split(model: PlantModel, h: float) -> tuple[int, float]:
    """delay_act / h = n + f: whole substeps and the fraction of one (cached per substep length)."""
    key = ("delay", h)
    split = model.cache.get(key)
    if split is None:
        m = model.params.delay_act / h
        n = int(math.floor(m + 1e-9 * max(1.0, m)))  # int(): C's floor (compiled) is a double
        f = m - n
        split = model.cache[key] = (n, f if f > 1e-9 * max(1.0, m) else 0.0)
    return split


def delay_commands(model: PlantModel, queue, d_cmd, h: float):
    """Push ``d_cmd`` (6 floats) into the delay line; return (the command delay_act ago, the new queue).

    The command delay_act = (n + f) h ago is (1 - f) c[k - n] + f c[k - n - 1]; before t0 + delay_act the line
    holds the trim deflections (what a zero command at trim asks for).
    """
    n, f = _delay_split(model, h)
    need = n + (2 if f else 1)
    queue = (*queue, tuple(d_cmd))
    if len(queue) < need:
        queue = (model.trim.deflections,) * (need - len(queue)) + queue
    elif len(queue) > need:
        queue = queue[len(queue) - need :]
    out = queue[-1 - n]
    if f:
        older = queue[-2 - n]
        out = tuple((1.0 - f) * a + f * b for a, b in zip(out, older, strict=True))
    return out, queue


def _transition(model: PlantModel, h: float):
    key = ("phi", h)
    phi = model.cache.get(key)
    if phi is None:
        act = model.actuators
        phi = model.cache[key] = second_order_transition(h, act.omega, act.zeta)
    return phi


def rk4_step(t: float, x, h: float, d0, d_mid, d1, k: DynamicsConstants, k1=None) -> tuple[float, ...]:
    """One classic RK4 step of ``dynamics.derivatives`` with deflections d0, d_mid, d1 at t, t+h/2, t+h.

    ``k1``: ``dynamics.derivatives(t, x, d0, k)`` if the caller already has it (see :class:`Rates`). Returns the new
    state (12 floats): x + h/6 (k1 + 2 (k2 + k3) + k4).
    """
    hh = 0.5 * h
    if k1 is None:
        k1 = dynamics.derivatives(t, x, d0, k)
    k2 = dynamics.derivatives(t + hh, _axpy(x, hh, k1), d_mid, k)
    k3 = dynamics.derivatives(t + hh, _axpy(x, hh, k2), d_mid, k)
    k4 = dynamics.derivatives(t + h, _axpy(x, h, k3), d1, k)
    return _rk4_sum(x, h / 6.0, k1, k2, k3, k4)


# The two helpers below are unrolled over the 12 states: half the cost of a comprehension over zip (hot path).


def _axpy(x, c: float, k) -> tuple[float, ...]:
    """x + c k for 12-vectors (an RK4 stage state)."""
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, k10, k11 = k
    return (x0 + c * k0, x1 + c * k1, x2 + c * k2, x3 + c * k3, x4 + c * k4, x5 + c * k5, x6 + c * k6,
            x7 + c * k7, x8 + c * k8, x9 + c * k9, x10 + c * k10, x11 + c * k11)  # fmt: skip


def _rk4_sum(x, h6: float, a, b, c, d) -> tuple[float, ...]:
    """x + h6 (a + 2 (b + c) + d) for 12-vectors, each component in exactly that order of operations."""
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = b
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11 = c
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11 = d
    return (
        x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
        x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
        x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5),
        x6 + h6 * (a6 + 2.0 * (b6 + c6) + d6), x7 + h6 * (a7 + 2.0 * (b7 + c7) + d7),
        x8 + h6 * (a8 + 2.0 * (b8 + c8) + d8), x9 + h6 * (a9 + 2.0 * (b9 + c9) + d9),
        x10 + h6 * (a10 + 2.0 * (b10 + c10) + d10), x11 + h6 * (a11 + 2.0 * (b11 + c11) + d11),
    )  # fmt: skip


def step(
    model: PlantModel, state: PlantState, t: float, h: float, command, factor=None, k1=None
) -> PlantState:
    """Advance one substep [t, t+h] [s]; ``command``: (L, M, N) [N.m] with allocation, else 6 deflections.

    ``factor`` is ``actuators.lag_factor(h, tau)`` and ``k1`` the state derivative at t (``rk4_step``) if the
    caller has them. Returns the new ``PlantState``.
    """
    act = model.actuators
    if factor is None:
        factor = lag_factor(h, act.tau)
    d0 = state.delta
    if model.params.allocation:
        d_cmd = allocate_moments(command, state.x, d0, model.allocator, h)
    else:
        d_cmd = command
    queue = state.queue
    if model.params.delay_act:
        d_cmd, queue = delay_commands(model, queue, d_cmd, h)
    rate = state.rate
    if act.order == 2:
        d1, rate = step_actuators2(d0, rate, d_cmd, h, act, _transition(model, h))
    else:
        d1 = step_actuators(d0, d_cmd, h, act, factor)
    a0, a1, a2, a3, a4, a5 = d0
    b0, b1, b2, b3, b4, b5 = d1
    d_mid = (0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2), 0.5 * (a3 + b3), 0.5 * (a4 + b4), 0.5 * (a5 + b5))
    x = rk4_step(t, state.x, h, d0, d_mid, d1, constants_at(model, t), k1)
    if rate or queue:
        return PlantState(x, d1, rate, queue)
    return PlantState(x, d1)


def substeps(model: PlantModel, dt: float) -> tuple[int, float]:
    """Number of RK4 substeps and their length for a communication step ``dt`` [s] (length <= max_substep)."""
    n = max(1, int(math.ceil(dt / model.params.max_substep - 1e-9)))  # int(): see _delay_split
    return n, dt / n


class Rates(NamedTuple):
    """The state derivative of ``state`` under ``constants`` (``rates_at``), kept between steps.

    ``outputs`` at t + h and the first RK4 stage of the next step evaluate the same derivative (same state,
    same deflections, same constants): passing it to both saves one of the five evaluations per step.
    """

    state: PlantState
    constants: DynamicsConstants
    xd: tuple[float, ...]  # (12,) dynamics.derivatives


def rates_at(model: PlantModel, state: PlantState, t: float) -> Rates:
    """``dynamics.derivatives`` of ``state`` at time ``t`` [s] with the constants acting then."""
    k = constants_at(model, t)
    return Rates(state, k, dynamics.derivatives(t, state.x, state.delta, k))


def _known_rates(rates: Rates | None, state: PlantState, k: DynamicsConstants):
    """``rates.xd`` if it is the derivative of exactly this state under these constants, else None."""
    if rates is not None and rates.state is state and rates.constants is k:
        return rates.xd
    return None


def advance(
    model: PlantModel, state: PlantState, t: float, dt: float, command, rates: Rates | None = None
) -> PlantState:
    """Advance one communication step [t, t+dt] with the command held; substep times are t + j h.

    ``rates`` (optional, from :func:`rates_at`) is used when it belongs to ``state`` at t (else ignored).

    Raises
    ------
    DomainError
        When the state leaves the model's domain; the message names the variable and the time.
    """
    n, h = substeps(model, dt)
    factor = lag_factor(h, model.actuators.tau)
    k1 = _known_rates(rates, state, constants_at(model, t))
    for j in range(n):
        state = step(model, state, t + j * h, h, command, factor, k1)
        k1 = None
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


def outputs(model: PlantModel, state: PlantState, t: float, rates: Rates | None = None) -> tuple[float, ...]:
    """All outputs at time ``t``, in the order of ``OUTPUT_NAMES`` (SI units); ``rates`` as in ``advance``.

    L_ctrl.. : surface moment of the *true* model [N.m]. L_ach.. : total moment of the *nominal* model at the
    measured deflections [N.m] (= the command while no surface lags or saturates). D_phi.. : true lumped
    disturbance D = X_ddot - B_nom U_ach, eq. (16) [rad/s^2].

    Runs every step, so the Euler accelerations, air data, moment coefficients and lumped disturbance are
    inlined: ``tests/reference/plant.py`` has them as separate functions (``euler_accelerations``,
    ``air_data``, ``bare_moment_coefficients``, ``surface_moment_coefficients``, ``lumped_disturbance``) and
    composes them in ``outputs_composed``, the same operations in the same order
    (``tests/integration/test_golden_trajectory.py`` checks that bit for bit).
    """
    x, d = state.x, state.delta
    k = constants_at(model, t)
    xd = _known_rates(rates, state, k)
    if xd is None:
        xd = dynamics.derivatives(t, x, d, k)
    u, v, w, p, q, r, phi, theta, psi, _, _, h = x
    phi_dot, theta_dot, psi_dot = xd[6], xd[7], xd[8]
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    # X_ddot = P_X^-1 (omega_dot - P_X_dot X_dot), from differentiating eq. (6)
    b1, b2, b3 = kinematics.rate_product(sphi, cphi, sth, cth, phi_dot, theta_dot, psi_dot)
    X1, X2, X3 = kinematics.euler_rates(sphi, cphi, sth, cth, xd[3] - b1, xd[4] - b2, xd[5] - b3)
    V2 = u * u + v * v + w * w
    V = math.sqrt(V2)
    alpha, beta, Q = math.atan2(w, u), math.asin(v / V), 0.5 * atmosphere.density(h) * V2
    nominal = model.nominal
    if nominal.aero_on:
        (S, b, c_A, _, _, _, _, _, _, _, _, Cl_beta, Cl_p, Cl_r, Cm_0, Cm_alpha, Cm_q, Cn_beta, Cn_p, Cn_r,
         _, _, Cm_ie, Cm_oe, Cl_ie, Cl_oe, Cn_ie, Cn_oe, Cl_dr, Cn_dr, _, ks) = nominal.aero  # fmt: skip
        half = 0.5 / V
        p_hat, q_hat, r_hat = p * b * half, q * c_A * half, r * b * half
        ie_l, ie_r, oe_l, oe_r, dr_l, dr_r = d
        dr = abs(dr_l) - abs(dr_r)
        s1 = ks * (Cl_ie * (ie_l - ie_r) + Cl_oe * (oe_l - oe_r) + Cl_dr * dr)
        s2 = ks * (Cm_ie * (ie_l + ie_r) + Cm_oe * (oe_l + oe_r))
        s3 = ks * (Cn_ie * (ie_l - ie_r) + Cn_oe * (oe_l - oe_r) + Cn_dr * dr)
        Sb, Sc = Q * S * b, Q * S * c_A
        U1 = Sb * (ks * (Cl_beta * beta + Cl_p * p_hat + Cl_r * r_hat) + s1)
        U2 = Sc * (ks * (Cm_0 + Cm_alpha * alpha + Cm_q * q_hat) + s2)
        U3 = Sb * (ks * (Cn_beta * beta + Cn_p * p_hat + Cn_r * r_hat) + s3)
        kc = k.aero.moment_scale / ks  # the true model differs from the nominal only by 1 + k_C
        ctrl = (kc * Sb * s1, kc * Sc * s2, kc * Sb * s3)
    else:
        U1 = U2 = U3 = 0.0
        ctrl = (0.0, 0.0, 0.0)
    # D = X_ddot - B U with B = (I_nom P_X)^-1, eq. (16)/(8)
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = nominal.inertia_inv
    w1 = j11 * U1 + j12 * U2 + j13 * U3
    w2 = j21 * U1 + j22 * U2 + j23 * U3
    w3 = j31 * U1 + j32 * U2 + j33 * U3
    B1, B2, B3 = kinematics.euler_rates(sphi, cphi, sth, cth, w1, w2, w3)
    return (
        phi, theta, psi, p, q, r, phi_dot, theta_dot, psi_dot, u, v, w, V, alpha, beta, h,
        *d, *ctrl, U1, U2, U3, X1 - B1, X2 - B2, X3 - B3, nominal.thrust, model.trim.delta_e,
    )  # fmt: skip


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
        rates = rates_at(model, state, t)
        out = outputs(model, state, t, rates)
        times.append(t)
        rows.append(out)
        if i == n:
            break
        if command_fn is not None:
            command = command_fn(t, dict(zip(OUTPUT_NAMES, out, strict=True)))
        else:
            command = (0.0, 0.0, 0.0) if model.params.allocation else model.trim.deflections
        state = advance(model, state, t, dt, command, rates)
    return times, rows
