"""The five cores of models.ssp in one Python loop, without FMI: the in-process speed limit of this code.

Reproduces the SSP's closed loop with the orchestrator's Gauss-Seidel semantics exactly (same parameters, same
order ``command, eso, plant, sensors, controller``, same initialization), calling the core functions the FMU slaves
wrap. Agreement with the orchestrator's trajectory (``tests/integration/test_golden_trajectory.py``) shows
that the FMUs are thin wrappers. Run: ``.venv/bin/python -m benchmarks.cores_loop [--stop-time 15]``.

Per step, in the orchestrator's order (outputs after ``do_step(t, h)`` are those at t + h):

1. command: references at t + h;
2. eso: observer over [t, t + h] from the measured angles at t and the controller's a at t;
3. plant: over [t, t + h] with the controller's moment command of t;
4. sensors: the plant's angles and rates of t + h sampled and measured (direct feedthrough);
5. controller: law from the references, measured plant outputs and observer estimate at t + h (feedthrough).

At t0 the plant is trimmed, the command gives its t0 references, the controller is evaluated with D_hat = 0 (the
observer's outputs before its initialization) and the observer starts at z = (angle, 0, 0).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fmus.command.generator import advance_states, command_channels, references
from fmus.command.generator import initial_states as command_initial_states
from fmus.command.params import CommandParams
from fmus.controller.law import compute_control, law_constants
from fmus.controller.params import ControllerParams
from fmus.eso.observer import eso_gains, step_observer
from fmus.eso.observer import initial_state as eso_initial_state
from fmus.eso.params import EsoParams
from fmus.plant.model import OUTPUT_NAMES, advance, build_model, initial_state, outputs, rates_at
from fmus.plant.params import AircraftParams
from fmus.sensors.params import SensorParams
from fmus.sensors.suite import NoiseSource, make_constants, measure, sample
from fmus.sensors.suite import initial_state as sensor_initial_state

from .scenario import DEFAULT_SSP, GS_ORDER, STEP, STOP_TIME, Scenario, core_params, load_scenario

COMMAND_OUTPUTS = tuple(f"{a}{s}" for a in ("phi", "theta", "psi") for s in ("_ref", "_ref_dot", "_ref_ddot"))
CONTROLLER_OUTPUTS = (
    "L_cmd", "M_cmd", "N_cmd", "a_phi", "a_theta", "a_psi", "s_phi", "s_theta", "s_psi", "e_phi", "e_theta", "e_psi",
)  # fmt: skip
ESO_OUTPUTS = (
    "phi_hat", "theta_hat", "psi_hat", "phi_dot_hat", "theta_dot_hat", "psi_dot_hat",
    "D_hat_phi", "D_hat_theta", "D_hat_psi",
)  # fmt: skip
COLUMNS = (
    *(f"command.{n}" for n in COMMAND_OUTPUTS),
    *(f"controller.{n}" for n in CONTROLLER_OUTPUTS),
    *(f"eso.{n}" for n in ESO_OUTPUTS),
    *(f"plant.{n}" for n in OUTPUT_NAMES),
)


@dataclass(frozen=True)
class Cores:
    """The four cores' constants for one scenario."""

    plant: object  # fmus.plant.model.PlantModel
    law: object  # fmus.controller.law.LawConstants
    eso: object  # fmus.eso.observer.EsoGains
    channels: tuple  # fmus.command.params.ChannelParams per channel
    sensors: object = None  # fmus.sensors.params.SensorParams (None: perfect sensors)


def make_cores(scenario: Scenario) -> Cores:
    """Build every core from the SSP's parameter values (the FMUs do the same at initialization)."""
    if scenario.order != GS_ORDER:
        raise RuntimeError(f"the SSP's Gauss-Seidel order is {scenario.order}; this loop hard-codes {GS_ORDER}")
    v = scenario.values
    return Cores(
        plant=build_model(core_params(AircraftParams, v["plant"])),
        law=law_constants(core_params(ControllerParams, v["controller"])),
        eso=eso_gains(core_params(EsoParams, v["eso"])),
        channels=command_channels(core_params(CommandParams, v["command"])),
        sensors=core_params(SensorParams, v["sensors"]),
    )


def _eso_row(z) -> tuple[float, ...]:
    return (z[0][0], z[1][0], z[2][0], z[0][1], z[1][1], z[2][1], z[0][2], z[1][2], z[2][2])


# plant OUTPUT_NAMES positions of the sensors' nine signals (phi..psi, phi_dot..psi_dot, p, q, r)
_SENSED = (0, 1, 2, 6, 7, 8, 3, 4, 5)


class _Sensors:
    """The sensor core around the plant's outputs: ``measured(out)`` replaces the nine sensed values."""

    def __init__(self, params, out, step: float):
        self.noise = NoiseSource(params.seed)
        c0 = make_constants(params, float("inf"))  # the slave's t0 constants (no step yet)
        self.state = sensor_initial_state([out[i] for i in _SENSED], c0)
        self.c = make_constants(params, step)
        self.m = measure(self.state, c0, self.noise)

    def sample(self, out) -> None:
        self.state = sample(self.state, [out[i] for i in _SENSED], self.c)
        self.m = measure(self.state, self.c, self.noise)

    def measured(self, out) -> tuple:
        m = self.m
        return (m[0], m[1], m[2], m[6], m[7], m[8], m[3], m[4], m[5], *out[9:])


def _control(refs, out, z, c):
    """Controller outputs from the references, plant outputs (``OUTPUT_NAMES`` order) and observer state."""
    return compute_control(
        (out[0], out[1], out[2]),
        (out[6], out[7], out[8]),
        (out[3], out[4], out[5]),
        (refs[0][0], refs[1][0], refs[2][0]),
        (refs[0][1], refs[1][1], refs[2][1]),
        (refs[0][2], refs[1][2], refs[2][2]),
        (z[0][2], z[1][2], z[2][2]),
        (out[25], out[26], out[27]),  # L_ach, M_ach, N_ach
        c,
    )


def run_loop(
    cores: Cores,
    stop_time: float = STOP_TIME,
    step: float = STEP,
    t0: float = 0.0,
    record: Callable[[float, tuple], None] | None = None,
    record_every: int = 1,
) -> int:
    """Run the closed loop from t0 to ``stop_time`` [s]; return the number of steps.

    ``record(t, row)`` (optional) receives every ``record_every``-th communication point, the first at t0, with
    ``row`` in the order of :data:`COLUMNS`.
    """
    n = round((stop_time - t0) / step)
    model, law, gains, channels = cores.plant, cores.law, cores.eso, cores.channels
    state = initial_state(model)
    rates = rates_at(model, state, t0)  # shared by the outputs at t0 and the first RK4 stage (as the slave does)
    out = outputs(model, state, t0, rates)
    cmd_states = command_initial_states(channels, t0)
    refs = references(cmd_states, channels, t0)
    sensors = _Sensors(cores.sensors or SensorParams(), out, step)
    meas = sensors.measured(out)
    z = eso_initial_state((meas[0], meas[1], meas[2]))
    ctrl = _control(refs, meas, ((0.0, 0.0, 0.0),) * 3, law)  # D_hat = 0 before the observer's initialization
    if record is not None:
        record(t0, _row(refs, ctrl, z, out))
    for k in range(n):
        t = t0 + k * step
        t_next = t0 + (k + 1) * step
        cmd_states = advance_states(cmd_states, channels, t, step)
        refs = references(cmd_states, channels, t_next)
        a = ctrl.a
        z = step_observer(z, (meas[0], meas[1], meas[2]), (a[0], a[1], a[2]), step, gains)
        state = advance(model, state, t, step, ctrl.U_cmd, rates)
        rates = rates_at(model, state, t_next)
        out = outputs(model, state, t_next, rates)
        sensors.sample(out)
        meas = sensors.measured(out)
        ctrl = _control(refs, meas, z, law)
        if record is not None and ((k + 1) % record_every == 0 or k + 1 == n):
            record(t_next, _row(refs, ctrl, z, out))
    return n


def run_loop_timed(cores: Cores, stop_time: float = STOP_TIME, step: float = STEP) -> dict[str, float]:
    """:func:`run_loop` without recording, with ``perf_counter`` around each core: seconds per component."""
    n = round(stop_time / step)
    model, law, gains, channels = cores.plant, cores.law, cores.eso, cores.channels
    state = initial_state(model)
    rates = rates_at(model, state, 0.0)
    out = outputs(model, state, 0.0, rates)
    cmd_states = command_initial_states(channels, 0.0)
    refs = references(cmd_states, channels, 0.0)
    z = eso_initial_state((out[0], out[1], out[2]))
    ctrl = _control(refs, out, ((0.0, 0.0, 0.0),) * 3, law)
    spent = dict.fromkeys(GS_ORDER, 0.0)
    clock = time.perf_counter
    for k in range(n):
        t, t_next = k * step, (k + 1) * step
        c0 = clock()
        cmd_states = advance_states(cmd_states, channels, t, step)
        refs = references(cmd_states, channels, t_next)
        c1 = clock()
        a = ctrl.a
        z = step_observer(z, (out[0], out[1], out[2]), (a[0], a[1], a[2]), step, gains)
        c2 = clock()
        state = advance(model, state, t, step, ctrl.U_cmd, rates)
        rates = rates_at(model, state, t_next)
        out = outputs(model, state, t_next, rates)
        c3 = clock()
        ctrl = _control(refs, out, z, law)
        c4 = clock()
        spent["command"] += c1 - c0
        spent["eso"] += c2 - c1
        spent["plant"] += c3 - c2
        spent["controller"] += c4 - c3
    return spent


def _row(refs, ctrl, z, out) -> tuple[float, ...]:
    return (*refs[0], *refs[1], *refs[2], *ctrl.U_cmd, *ctrl.a, *ctrl.s, *ctrl.e, *_eso_row(z), *out)


def trajectory(
    scenario: Scenario, stop_time: float = STOP_TIME, step: float = STEP, every: int = 1
) -> tuple[list[float], list[tuple[float, ...]]]:
    """``(times, rows)`` of the closed loop, a row (:data:`COLUMNS`) every ``every`` steps."""
    times: list[float] = []
    rows: list[tuple[float, ...]] = []

    def record(t: float, row: tuple) -> None:
        times.append(t)
        rows.append(row)

    run_loop(make_cores(scenario), stop_time, step, record=record, record_every=every)
    return times, rows


def time_loop(scenario: Scenario, stop_time: float = STOP_TIME, step: float = STEP) -> float:
    """Wall time [s] of one run without recording (cores built beforehand, not timed)."""
    cores = make_cores(scenario)
    t0 = time.perf_counter()
    run_loop(cores, stop_time, step)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)
    parser.add_argument("--step", type=float, default=STEP)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.ssp)
    walls = sorted(time_loop(scenario, args.stop_time, args.step) for _ in range(args.runs))
    n = round(args.stop_time / args.step)
    med = walls[len(walls) // 2]
    print(f"cores loop: {n} steps in {med:.3f} s (median of {args.runs}), {med / n * 1e6:.1f} us/step, "
          f"real-time factor {args.stop_time / med:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
