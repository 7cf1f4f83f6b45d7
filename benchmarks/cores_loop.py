"""The five cores of models.ssp in one Python loop, without FMI: the in-process speed limit of this code.

Reproduces the SSP's closed loop with the orchestrator's Gauss-Seidel semantics exactly (same parameters, same
order ``command, eso, plant, sensors, controller``, same initialization), calling the core functions the FMU slaves
wrap. Agreement with the orchestrator's trajectory (``tests/integration/test_golden_trajectory.py``) shows
that the FMUs are thin wrappers. Run: ``.venv/bin/python -m benchmarks.cores_loop [--stop-time 15] [--pure]``:
by default the cores as the FMUs carry them, compiled by ``fmus.compile`` (staged under ``build/cores/``),
with ``--pure`` (or where nothing can be compiled) the repository's Python modules.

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
import atexit
import importlib
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

from fmus.build import FMUS, REPO, stage_sources
from fmus.compile import compile_core, is_compiled, toolchain_problem
from fmus.plant.model import OUTPUT_NAMES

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


# FMU -> (its core package in the repository, the modules the loop calls)
CORE_MODULES = {
    "plant": ("fmus.plant", ("model", "params")),
    "controller": ("fmus.controller", ("law", "params")),
    "eso": ("fmus.eso", ("observer", "params")),
    "command": ("fmus.command", ("generator", "params")),
    "sensors": ("fmus.sensors", ("suite", "params")),
}


def _module_namespace(packages: dict[str, str]) -> SimpleNamespace:
    """``ns.<fmu>_<module>`` for every module of :data:`CORE_MODULES`, from the given package per FMU."""
    mods = {}
    for fmu, (_, names) in CORE_MODULES.items():
        for name in names:
            mods[f"{fmu}_{name}"] = importlib.import_module(f"{packages[fmu]}.{name}")
    return SimpleNamespace(**mods)


def python_cores() -> SimpleNamespace:
    """The cores as the repository has them (``fmus.plant.model``, ...): plain Python."""
    return _module_namespace({fmu: pkg for fmu, (pkg, _) in CORE_MODULES.items()})


_COMPILED: list[SimpleNamespace] = []


def compiled_cores() -> SimpleNamespace:
    """The cores as the FMUs carry them: each FMU's package staged (``ifntsm_plant``, ...) and compiled by
    :func:`fmus.compile.compile_core` (cached in ``build/cython-cache``), imported from a folder under
    ``build/cores/`` that is removed at exit. Raises RuntimeError when the cores cannot be compiled here."""
    if _COMPILED:
        return _COMPILED[0]
    problem = toolchain_problem()
    if problem:
        raise RuntimeError(f"cannot compile the cores: {problem}; run with --pure")
    (REPO / "build" / "cores").mkdir(parents=True, exist_ok=True)
    root = Path(tempfile.mkdtemp(prefix="cores_", dir=REPO / "build" / "cores"))
    atexit.register(shutil.rmtree, root, True)
    for fmu in CORE_MODULES:
        spec = FMUS[fmu]
        stage_sources(spec, root / fmu)
        compile_core(spec.folder, root / fmu / spec.package)
        sys.path.insert(0, str(root / fmu))
    ns = _module_namespace({fmu: FMUS[fmu].package for fmu in CORE_MODULES})
    not_compiled = [m.__name__ for m in vars(ns).values() if not is_compiled(m) and not m.__name__.endswith("params")]
    if not_compiled:
        raise RuntimeError(f"{not_compiled} imported from source, not compiled")
    _COMPILED.append(ns)
    return ns


def core_modules(compiled: bool | None = None) -> SimpleNamespace:
    """:func:`compiled_cores` (``compiled`` true; None: when :func:`fmus.compile.toolchain_problem` finds
    nothing against it, as ``make build`` does) or :func:`python_cores`."""
    if compiled is None:
        compiled = toolchain_problem() is None
    return compiled_cores() if compiled else python_cores()


@dataclass(frozen=True)
class Cores:
    """The five cores' constants for one scenario, and the modules (compiled or Python) they come from."""

    plant: object  # model.PlantModel
    law: object  # law.LawConstants
    eso: object  # observer.EsoGains
    channels: tuple  # command params.ChannelParams per channel
    sensors: object = None  # sensors params.SensorParams (None: perfect sensors)
    api: SimpleNamespace = None  # see core_modules (None: python_cores)


def make_cores(scenario: Scenario, compiled: bool | None = None) -> Cores:
    """Build every core from the SSP's parameter values (the FMUs do the same at initialization).

    ``compiled``: the compiled cores the FMUs carry (True), the repository's Python (False), or the former
    where this machine can compile them (None, see :func:`core_modules`).
    """
    if scenario.order != GS_ORDER:
        raise RuntimeError(f"the SSP's Gauss-Seidel order is {scenario.order}; this loop hard-codes {GS_ORDER}")
    v, api = scenario.values, core_modules(compiled)
    return Cores(
        plant=api.plant_model.build_model(core_params(api.plant_params.AircraftParams, v["plant"])),
        law=api.controller_law.law_constants(core_params(api.controller_params.ControllerParams, v["controller"])),
        eso=api.eso_observer.eso_gains(core_params(api.eso_params.EsoParams, v["eso"])),
        channels=api.command_generator.command_channels(core_params(api.command_params.CommandParams, v["command"])),
        sensors=core_params(api.sensors_params.SensorParams, v["sensors"]),
        api=api,
    )


def _eso_row(z) -> tuple[float, ...]:
    return (z[0][0], z[1][0], z[2][0], z[0][1], z[1][1], z[2][1], z[0][2], z[1][2], z[2][2])


# plant OUTPUT_NAMES positions of the sensors' nine signals (phi..psi, phi_dot..psi_dot, p, q, r)
_SENSED = (0, 1, 2, 6, 7, 8, 3, 4, 5)


class _Sensors:
    """The sensor core around the plant's outputs: ``measured(out)`` replaces the nine sensed values."""

    def __init__(self, suite, params, out, step: float):
        self.suite = suite
        self.noise = suite.NoiseSource(params.seed)
        c0 = suite.make_constants(params, float("inf"))  # the slave's t0 constants (no step yet)
        self.state = suite.initial_state([out[i] for i in _SENSED], c0)
        self.c = suite.make_constants(params, step)
        self.m = suite.measure(self.state, c0, self.noise)

    def sample(self, out) -> None:
        self.state = self.suite.sample(self.state, [out[i] for i in _SENSED], self.c)
        self.m = self.suite.measure(self.state, self.c, self.noise)

    def measured(self, out) -> tuple:
        m = self.m
        return (m[0], m[1], m[2], m[6], m[7], m[8], m[3], m[4], m[5], *out[9:])


def _control(compute_control, refs, out, z, c):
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


class _Loop:
    """The closed loop's state at t0 (shared by :func:`run_loop` and :func:`run_loop_timed`)."""

    def __init__(self, cores: Cores, t0: float, step: float):
        api = cores.api or python_cores()
        plant, gen = api.plant_model, api.command_generator
        self.api = api
        self.state = plant.initial_state(cores.plant)
        self.rates = plant.rates_at(cores.plant, self.state, t0)  # shared by the outputs at t0 and the first RK4
        self.out = plant.outputs(cores.plant, self.state, t0, self.rates)  # stage (as the slave does)
        self.cmd_states = gen.initial_states(cores.channels, t0)
        self.refs = gen.references(self.cmd_states, cores.channels, t0)
        params = cores.sensors or api.sensors_params.SensorParams()
        self.sensors = _Sensors(api.sensors_suite, params, self.out, step)
        self.meas = self.sensors.measured(self.out)
        self.z = api.eso_observer.initial_state((self.meas[0], self.meas[1], self.meas[2]))
        # D_hat = 0 before the observer's initialization
        self.ctrl = _control(api.controller_law.compute_control, self.refs, self.meas, ((0.0, 0.0, 0.0),) * 3,
                             cores.law)  # fmt: skip

    def functions(self) -> tuple:
        """The per-step core functions, bound once: plant advance, rates_at, outputs; command advance_states,
        references; the observer's step; the controller's law."""
        api = self.api
        return (api.plant_model.advance, api.plant_model.rates_at, api.plant_model.outputs,
                api.command_generator.advance_states, api.command_generator.references,
                api.eso_observer.step_observer, api.controller_law.compute_control)  # fmt: skip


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
    loop = _Loop(cores, t0, step)
    advance, rates_at, outputs, advance_states, references, step_observer, compute_control = loop.functions()
    state, rates, out, cmd_states, refs = loop.state, loop.rates, loop.out, loop.cmd_states, loop.refs
    sensors, meas, z, ctrl = loop.sensors, loop.meas, loop.z, loop.ctrl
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
        ctrl = _control(compute_control, refs, meas, z, law)
        if record is not None and ((k + 1) % record_every == 0 or k + 1 == n):
            record(t_next, _row(refs, ctrl, z, out))
    return n


def run_loop_timed(cores: Cores, stop_time: float = STOP_TIME, step: float = STEP) -> dict[str, float]:
    """:func:`run_loop` without recording, with ``perf_counter`` around each core: seconds per component
    (keys :data:`GS_ORDER`)."""
    n = round(stop_time / step)
    model, law, gains, channels = cores.plant, cores.law, cores.eso, cores.channels
    loop = _Loop(cores, 0.0, step)
    advance, rates_at, outputs, advance_states, references, step_observer, compute_control = loop.functions()
    state, rates, out, cmd_states, refs = loop.state, loop.rates, loop.out, loop.cmd_states, loop.refs
    sensors, meas, z, ctrl = loop.sensors, loop.meas, loop.z, loop.ctrl
    spent = dict.fromkeys(GS_ORDER, 0.0)
    clock = time.perf_counter
    for k in range(n):
        t, t_next = k * step, (k + 1) * step
        c0 = clock()
        cmd_states = advance_states(cmd_states, channels, t, step)
        refs = references(cmd_states, channels, t_next)
        c1 = clock()
        a = ctrl.a
        z = step_observer(z, (meas[0], meas[1], meas[2]), (a[0], a[1], a[2]), step, gains)
        c2 = clock()
        state = advance(model, state, t, step, ctrl.U_cmd, rates)
        rates = rates_at(model, state, t_next)
        out = outputs(model, state, t_next, rates)
        c3 = clock()
        sensors.sample(out)
        meas = sensors.measured(out)
        c4 = clock()
        ctrl = _control(compute_control, refs, meas, z, law)
        c5 = clock()
        spent["command"] += c1 - c0
        spent["eso"] += c2 - c1
        spent["plant"] += c3 - c2
        spent["sensors"] += c4 - c3
        spent["controller"] += c5 - c4
    return spent


def _row(refs, ctrl, z, out) -> tuple[float, ...]:
    return (*refs[0], *refs[1], *refs[2], *ctrl.U_cmd, *ctrl.a, *ctrl.s, *ctrl.e, *_eso_row(z), *out)


def trajectory(
    scenario: Scenario, stop_time: float = STOP_TIME, step: float = STEP, every: int = 1, compiled: bool | None = None
) -> tuple[list[float], list[tuple[float, ...]]]:
    """``(times, rows)`` of the closed loop, a row (:data:`COLUMNS`) every ``every`` steps (``compiled``: see
    :func:`make_cores`)."""
    times: list[float] = []
    rows: list[tuple[float, ...]] = []

    def record(t: float, row: tuple) -> None:
        times.append(t)
        rows.append(row)

    run_loop(make_cores(scenario, compiled), stop_time, step, record=record, record_every=every)
    return times, rows


def time_loop(
    scenario: Scenario, stop_time: float = STOP_TIME, step: float = STEP, compiled: bool | None = None
) -> float:
    """Wall time [s] of one run without recording (cores built beforehand, not timed)."""
    cores = make_cores(scenario, compiled)
    t0 = time.perf_counter()
    run_loop(cores, stop_time, step)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)
    parser.add_argument("--step", type=float, default=STEP)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--pure", action="store_true", help="the repository's Python cores, not the compiled ones")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.ssp)
    compiled = False if args.pure else None
    kind = "compiled" if (not args.pure and toolchain_problem() is None) else "Python"
    walls = sorted(time_loop(scenario, args.stop_time, args.step, compiled) for _ in range(args.runs))
    n = round(args.stop_time / args.step)
    med = walls[len(walls) // 2]
    print(f"cores loop ({kind} cores): {n} steps in {med:.3f} s (median of {args.runs}), {med / n * 1e6:.1f} us/step, "
          f"real-time factor {args.stop_time / med:.1f}")  # fmt: skip
    cores = make_cores(scenario, compiled)
    timed = [run_loop_timed(cores, args.stop_time, args.step) for _ in range(args.runs)]
    per = {c: sorted(t[c] for t in timed)[len(timed) // 2] / n * 1e6 for c in GS_ORDER}
    print("per core, us/step (median, perf_counter around each): "
          + "  ".join(f"{c} {us:.1f}" for c, us in per.items()))  # fmt: skip


if __name__ == "__main__":
    main()
