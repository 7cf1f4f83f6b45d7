"""The co-simulation master: fixed-step Jacobi and Gauss-Seidel on a time grid ``t_k = t0 + k h``.

One :class:`Simulation` per loaded :class:`~orchestrator.system.System`; :meth:`Simulation.run` may be called many
times (the FMU instances are kept and ``fmi2Reset`` between runs; after a failed run they are freed and created
anew). Step semantics: ``fmi2DoStep(t_k, h)`` followed by ``fmi2GetReal`` gives the outputs at ``t_{k+1}``.

* Jacobi: every FMU's inputs are set from the outputs at ``t_k``, then every FMU steps, then all outputs are read.
  In a feedback loop each FMU sees the other's output of the previous communication point (a delay of one step).
* Gauss-Seidel: FMUs step one after the other in :func:`~orchestrator.order.gauss_seidel_order`; each sees the
  ``t_{k+1}`` outputs of those that stepped before it in this step and the ``t_k`` outputs of the others.

Per step and FMU there is one ``fmi2SetReal`` (if it has connected Real inputs), one ``fmi2DoStep`` and one
``fmi2GetReal`` on preallocated ctypes arrays; Integer/Boolean signals add one call each, only where present.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import sys
import threading
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from . import checkpoint as _checkpoint
from . import order as _order
from . import supervisor as _supervisor
from .errors import CosimError, InterruptedRun, SimulationError, StepTimeoutError
from .fmi import EndedByFmu, FmuInstance
from .isolate import IsolatedInstance
from .loader import parameter_layers
from .modelexchange import ModelExchangeInstance, SolverOptions
from .plan import TAKE_MODE, Plan, Unit, build_plan, select_variables
from .results import ResultWriter
from .stepping import Grid, SignalGuard, make_grid
from .system import System

LOG = logging.getLogger("orchestrator")
ALGORITHMS = {
    "gauss-seidel": "gauss-seidel",
    "gauss_seidel": "gauss-seidel",
    "gs": "gauss-seidel",
    "jacobi": "jacobi",
}
_HANG_GRACE = 2.0  # s a timed-out run gets to unwind before the watchdog decides the FMU cannot be interrupted


@dataclass(frozen=True)
class RunOptions:
    """Everything a run can be told; ``None`` means "from the SSD" (start, stop, step) or "default".

    Attributes
    ----------
    start_time, stop_time, step : float, optional
        Time grid [s]; the step must divide ``stop - start``.
    algorithm : str
        ``"gauss-seidel"`` (default) or ``"jacobi"``.
    order : sequence of str, optional
        Gauss-Seidel stepping order (every component once); default derived from the connection graph.
    output_interval : float, optional
        Time between result rows [s], a multiple of the step (default: every step).
    variables : sequence of str, optional
        Glob patterns of ``component.variable`` to record (default: every output).
    output : Path, optional
        CSV file written as the run goes.
    keep_array : bool
        Return the results as an array (False: CSV only, memory flat in run length).
    check_finite : bool
        Stop when an FMU returns NaN or Inf.
    init_max_passes : int
        Bound on the passes of the initialization fixed point.
    progress : callable, optional
        ``progress(k, n_steps)`` called about 200 times per run.
    handle_signals : bool, optional
        Turn SIGINT/SIGTERM into a clean stop (default: when running in the main thread).
    step_timeout : float, optional
        Wall-time limit [s] of each FMU's step (``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``) in the step
        loop; a hung FMU then stops the run with a :class:`~orchestrator.errors.StepTimeoutError`, or ends the
        process if it cannot be interrupted (see :class:`_StepWatchdog`). Default: no limit.
    solver : SolverOptions, optional
        How Model Exchange FMUs are integrated between communication points (default: CVode, relative
        tolerance 1e-6; :mod:`orchestrator.modelexchange`).
    isolate : bool
        Run each FMU instance in a process of its own (:mod:`orchestrator.isolate`): an FMU that crashes
        ends its process, not the master's (:class:`~orchestrator.isolate.ComponentCrashed`); the same
        results bit for bit, one round trip per FMU and step. Isolation, not a sandbox. Default False.
    """

    start_time: float | None = None
    stop_time: float | None = None
    step: float | None = None
    algorithm: str = "gauss-seidel"
    order: Sequence[str] | None = None
    output_interval: float | None = None
    variables: Sequence[str] | None = None
    output: Path | None = None
    keep_array: bool = True
    check_finite: bool = True
    init_max_passes: int = 50
    flush_every: int = 100
    progress: Callable[[int, int], None] | None = None
    handle_signals: bool | None = None
    step_timeout: float | None = None
    solver: SolverOptions | None = None
    isolate: bool = False


@dataclass
class RunInfo:
    """What the last run did (for summaries)."""

    steps: int = 0
    n_steps: int = 0
    start_time: float = 0.0
    stop_time: float = 0.0
    step: float = 0.0
    rows: int = 0
    wall_time: float = 0.0
    algorithm: str = ""
    order: list[str] = field(default_factory=list)
    init_passes: int = 0
    output: Path | None = None
    ended_by: str | None = None  # the component that ended the run (fmi2Terminated), if one did
    end_time: float | None = None  # the time it ended it at [s]

    @property
    def simulated_time(self) -> float:
        if self.end_time is not None:
            return self.end_time - self.start_time
        return self.stop_time - self.start_time if self.steps == self.n_steps else self.steps * self.step

    def ended_text(self) -> str | None:
        """``"ended: component 'c' ended the simulation at t=0.35 s"`` when an FMU ended the run, else None."""
        if self.ended_by is None:
            return None
        return f"ended: component '{self.ended_by}' ended the simulation at t={self.end_time:.10g} s (fmi2Terminated)"

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")


# ------------------------------------------------------------------------------------- step time limit


class _StepTimeout(BaseException):
    """Raised by the watchdog, asynchronously, in the thread running the step loop.

    A BaseException, so that an FMU's own ``except Exception`` does not swallow it.
    """


# PyThreadState_SetAsyncExc(thread id, exception class), and with NULL to cancel one not yet delivered
_ASYNC_RAISE = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_ulong, ctypes.py_object)(
    ("PyThreadState_SetAsyncExc", ctypes.pythonapi)
)
_ASYNC_CANCEL = ctypes.PYFUNCTYPE(ctypes.c_int, ctypes.c_ulong, ctypes.c_void_p)(
    ("PyThreadState_SetAsyncExc", ctypes.pythonapi)
)


def _step_limit(value) -> float | None:
    """``RunOptions.step_timeout`` checked: None, or a positive finite number of seconds."""
    if value is None:
        return None
    try:
        limit = float(value)
    except (TypeError, ValueError):
        limit = math.nan
    if not (math.isfinite(limit) and limit > 0.0):
        raise CosimError(f"step timeout {value!r} s must be a positive number of seconds")
    return limit


class _StepWatchdog:
    """Per-step wall-time limit: a thread that watches the step loop's progress (``RunOptions.step_timeout``).

    The loop stores the step index :attr:`k` and the :attr:`unit` it is calling (attribute stores, no lock).
    When neither has changed for longer than the limit (checked every ``limit/10``, 10-250 ms):

    1. :class:`_StepTimeout` is raised asynchronously in the loop's thread. An FMU running Python code
       (pythonfmu runs in this interpreter) gets it inside that code and returns fmi2Fatal, so the run stops
       like any other FMU fault: :class:`StepTimeoutError`, results kept, instances freed (the timed-out one
       abandoned, as after every fmi2Fatal);
    2. if the loop has not come back within ``_HANG_GRACE`` s, the FMU is stuck where nothing in the process
       can reach it (native code, a blocking system call): the results file is closed, the temporary
       directory removed, the error written to stderr and the process ended with ``os._exit(1)``. The hung
       instance is never freed.

    The asynchronous exception is lost if it lands in Python code called back from C (the FMU's logger: ctypes
    ignores exceptions in callbacks); the loop therefore also raises :class:`_StepTimeout` itself at its next
    step once :attr:`error` is set. The exception is set at most once, so a second :meth:`stop` always
    completes.

    Not covered: native code that hangs holding the GIL (this thread never runs again), and instantiation and
    initialization (only the step loop is watched).
    """

    def __init__(self, limit: float, grid: Grid, system: System, writer: ResultWriter, output: Path | None):
        self.limit = limit
        self.poll = min(max(limit / 10.0, 0.01), 0.25)
        self.k = 0
        self.unit: Unit | None = None
        self.error: StepTimeoutError | None = None
        self._grid, self._system, self._writer, self._output = grid, system, writer, output
        self._tid = threading.get_ident()
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._stopped = False
        self._thread = threading.Thread(target=self._watch, name="cosim-step-watchdog", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Disarm (idempotent, from the loop's thread); cancels a timeout exception not yet delivered."""
        with self._lock:
            self._stopped = True
            fired = self.error is not None
        self._done.set()
        if fired:
            _ASYNC_CANCEL(self._tid, None)

    def _watch(self) -> None:
        last_k, last_unit, since = -1, None, _time.perf_counter()
        while not self._done.wait(self.poll):
            k, unit, now = self.k, self.unit, _time.perf_counter()
            if k != last_k or unit is not last_unit:
                last_k, last_unit, since = k, unit, now  # a call began at or before `since`: never early
            elif now - since >= self.limit:
                self._fire(unit, k)
                return

    def _fire(self, unit: Unit | None, k: int) -> None:
        with self._lock:
            if self._stopped:
                return
            self.error = StepTimeoutError(unit.name if unit else "?", self._grid.t0 + k * self._grid.h, self.limit)
            _ASYNC_RAISE(self._tid, _StepTimeout)
        if not self._done.wait(_HANG_GRACE):
            self._exit_process()

    def _exit_process(self) -> None:
        """Last resort for a call nothing can interrupt: keep what can be kept, say why, end the process."""
        where = f"; results up to the failure in {self._output}" if self._output else ""
        text = (
            f"error: {self.error}; it cannot be interrupted (native code or a blocking call): ending the process "
            f"without freeing the FMU instance{where}\n"
        )
        for action in (lambda: self._writer.close(self.error), self._system.workspace.close):
            try:
                action()
            except Exception as exc:  # the exit must happen whatever fails here
                text += f"error: cleanup after the timeout failed: {exc}\n"
        try:
            os.write(2, text.encode("utf-8", "replace"))  # not logging: a hung thread may hold its locks
        finally:
            if (rec := _supervisor.record()) is not None:
                rec.done(1)  # a deliberate, reported exit: the supervisor adds nothing
            os._exit(1)


# ---------------------------------------------------------------------------------------- simulation


class Simulation:
    """Runs one loaded :class:`~orchestrator.system.System`, as often as asked.

    Parameters
    ----------
    system : System
        From :func:`~orchestrator.loader.load_ssp`; the Simulation does not close it.
    options : RunOptions, optional
        Defaults for every :meth:`run`.
    reuse : bool
        Keep the FMU instances between runs (``fmi2Reset``) instead of freeing them after each run.

    Examples
    --------
    >>> with load_ssp("models.ssp") as system, Simulation(system) as sim:   # doctest: +SKIP
    ...     for k in (1.0, 2.0):
    ...         res = sim.run(params={"controller.k": k}, stop_time=10.0)
    """

    def __init__(self, system: System, options: RunOptions | None = None, *, reuse: bool = True):
        self.system = system
        self.options = options or RunOptions()
        self.reuse = reuse
        self.info = RunInfo()
        self._instances: dict[str, FmuInstance] | None = None
        self._warm = False  # the instances are in step mode after a checkpointed run (a state is set next)

    # -- lifecycle

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Terminate and free every FMU instance."""
        self._free_instances()

    def _free_instances(self) -> None:
        if self._instances is None:
            return
        instances, self._instances = self._instances, None
        # FMI 2.0: after fmi2Fatal no function of that FMU may be called, for any of its instances
        fatal_models = {id(inst.model) for inst in instances.values() if inst.fatal}
        for inst in instances.values():
            if id(inst.model) in fatal_models:
                inst.failed = inst.fatal = True
        for inst in instances.values():
            try:
                inst.terminate()
            except Exception as exc:  # cleanup must go on for the others
                LOG.warning("[%s] fmi2Terminate failed: %s", inst.name, exc)
        for inst in instances.values():
            try:
                inst.free()
            except Exception as exc:
                LOG.warning("[%s] fmi2FreeInstance failed: %s", inst.name, exc)

    def _start_instances(self, solver: SolverOptions | None = None, isolate: bool = False) -> dict[str, FmuInstance]:
        solver = (solver or SolverOptions()).checked()
        if self._instances is not None:
            isolated = any(isinstance(i, IsolatedInstance) for i in self._instances.values())
            if isolated != isolate:
                self._free_instances()  # isolated or not, as this run asks
        if self._instances is not None:
            try:
                for inst in self._instances.values():
                    inst.reset()
                    if isinstance(inst, ModelExchangeInstance):
                        inst.solver_options = solver
                return self._instances
            except SimulationError as exc:
                LOG.info("fmi2Reset failed (%s); creating the instances anew", exc)
                self._free_instances()
        instances: dict[str, FmuInstance] = {}
        self._instances = instances  # so that a failure below still frees what was created
        rec = _supervisor.record()
        for comp in self.system.components:
            if rec is not None:
                rec.phase_of(_supervisor.LOADING, comp.name)
            comp.fmu.extract(self.system.workspace)
            if isolate:
                instances[comp.name] = IsolatedInstance(comp.fmu, comp.name, solver)
            elif comp.fmu.interface == "ModelExchange":
                instances[comp.name] = ModelExchangeInstance(comp.fmu, comp.name, solver)
            else:  # FmuInstance, or the model's own class (orchestrator.fmi3.Fmi3Instance for FMI 3.0)
                instances[comp.name] = getattr(comp.fmu, "instance_class", FmuInstance)(comp.fmu, comp.name)
            instances[comp.name].instantiate()
        return instances

    # -- one run

    def _options(self, options: RunOptions | None, overrides: Mapping) -> RunOptions:
        opts = options or self.options
        try:
            return replace(opts, **overrides)
        except TypeError as exc:
            raise TypeError(f"unknown run option: {exc}") from None

    def _schedule(self, opts: RunOptions) -> tuple[Grid, str, list[str]]:
        """Time grid, algorithm and stepping order of a run (warnings for algebraic loops logged)."""
        algorithm = ALGORITHMS.get(opts.algorithm.lower())
        if algorithm is None:
            raise CosimError(f"unknown algorithm '{opts.algorithm}' (choose jacobi or gauss-seidel)")
        grid = self._grid(opts)
        if algorithm == "jacobi":
            return grid, algorithm, [c.name for c in self.system.components]
        order, warnings = _order.gauss_seidel_order(self.system.components, self.system.links, opts.order)
        for w in warnings:
            LOG.warning("%s", w)
        return grid, algorithm, order

    def _finish_instances(self, ok: bool, keep: bool = False) -> None:
        """After a run: terminate (kept for the next run), leave in step mode (``keep``: a checkpointed run, the
        next one sets a state into them) or, after a failure or without reuse, free all."""
        if ok and self.reuse:
            self._warm = keep
            for inst in () if keep else self._instances.values():
                inst.terminate()
        else:
            self._free_instances()

    def _grid(self, opts: RunOptions) -> Grid:
        exp = self.system.experiment
        start = opts.start_time if opts.start_time is not None else (exp.start if exp.start is not None else 0.0)
        stop = opts.stop_time if opts.stop_time is not None else exp.stop
        step = opts.step if opts.step is not None else exp.step
        fixed = [c.name for c in self.system.components if not c.fmu.can_handle_variable_step]
        if stop is None:
            raise CosimError(f"{self.system.label}: no stop time; give --stop-time or a DefaultExperiment stopTime")
        if step is None:
            raise CosimError(
                f"{self.system.label}: no step size; give --step, or an OSP FixedStepAlgorithm "
                "baseStepSize or OMSimulator FixedStepMaster stepSize annotation"
            )
        return make_grid(
            float(start), float(stop), float(step), opts.output_interval, fixed_step=fixed[0] if fixed else None
        )

    def run(
        self, options: RunOptions | None = None, *, params=None, parameter_sets: Sequence = (), checkpoint=None,
        **overrides,
    ) -> np.ndarray | None:  # fmt: skip
        """Simulate once; return the results (structured array, ``time`` then ``component.variable``).

        ``options`` (default: the Simulation's) are updated by keyword ``overrides`` (``stop_time=...``).
        ``params``/``parameter_sets`` are applied on top of the System's parameters for this run only.
        ``checkpoint`` (:mod:`orchestrator.checkpoint`): a ``SaveAt`` ends the run at its time with the state saved,
        a ``Checkpoint`` starts the run from one. Raises :class:`SimulationError` (with ``.results`` holding the
        rows so far), :class:`CosimError`, :class:`InterruptedRun`.
        """
        opts = self._options(options, overrides)
        grid, algorithm, order = self._schedule(opts)
        limit = _step_limit(opts.step_timeout)
        extra = parameter_layers(self.system.root, parameter_sets, params) if (params or parameter_sets) else []
        assignments = self.system.resolve_parameters(extra)
        record = select_variables(self.system, opts.variables)
        writer = ResultWriter(
            [f"{c}.{v.name}" for c, v in record],
            [v.type for _, v in record],
            grid.n_rows if opts.keep_array else 0,
            opts.output,
            opts.keep_array,
            opts.flush_every,
        )
        self.info = RunInfo(
            n_steps=grid.n_steps,
            start_time=grid.t0,
            stop_time=grid.stop,
            step=grid.h,
            algorithm=algorithm,
            order=order,
            output=opts.output,
        )
        rec = _supervisor.record()  # a supervised child: where the run is, for the parent (no cost otherwise)
        if rec is not None:
            rec.begin_run(order, grid.t0, grid.h, grid.n_steps, opts.output)
        watchdog = _StepWatchdog(limit, grid, self.system, writer, opts.output) if limit else None
        wall0 = _time.perf_counter()
        ok = False
        with SignalGuard(opts.handle_signals) as guard:
            try:
                warm, self._warm = self._warm and checkpoint is not None and self._instances is not None, False
                instances = self._instances if warm else self._start_instances(opts.solver, opts.isolate)
                plan = build_plan(self.system, instances, record, opts.check_finite)
                units = [plan.units[n] for n in order]
                init = partial(self._initialize, units, plan, instances, grid, assignments, opts, guard)
                ctx = _checkpoint.RunContext(self.system, instances, plan, grid, assignments, writer, self.info)
                span = _checkpoint.begin(checkpoint, ctx, warm, init)
                self._watched_loop(units, plan, grid, writer, algorithm, opts, guard, watchdog, span)
                _checkpoint.end(checkpoint, ctx)
                ok = True
            except (SimulationError, _StepTimeout) as exc:
                err = self._run_error(exc, watchdog)
                err.results = writer.array()  # the rows before the failure, also on disk
                if err is exc:
                    raise
                raise err from None
            finally:
                writer.close(None if ok else sys.exc_info()[1])  # the status file says how the run ended
                self.info.rows, self.info.wall_time = writer.n, _time.perf_counter() - wall0
                self._finish_instances(ok, keep=checkpoint is not None)
        return writer.array()

    @staticmethod
    def _run_error(exc: BaseException, watchdog: _StepWatchdog | None) -> SimulationError:
        """What a failed run raises: the StepTimeoutError if the watchdog fired (the FMU's fatal is its effect)."""
        if watchdog is not None:
            watchdog.stop()  # again: the first stop may have been cut short by the (single) timeout exception
            if watchdog.error is not None:
                return watchdog.error
        return exc

    # -- initialization

    def _apply_parameters(self, instances: dict[str, FmuInstance], assignments: Mapping, t0: float) -> None:
        groups: dict[tuple[str, str], list] = {}
        for (comp, _), a in assignments.items():
            groups.setdefault((comp, a.variable.type), []).append(a)
        for (comp, type_), items in groups.items():
            try:
                instances[comp].set_values(type_, [a.variable.vr for a in items], [a.value for a in items], t0)
            except SimulationError as exc:
                names = ", ".join(f"{a.variable.name}={a.value!r}" for a in items)
                raise SimulationError(comp, f"{exc.call}({names})", t0, exc.fmu_message, status=exc.status) from None

    def _initialize(self, units: list[Unit], plan: Plan, instances, grid: Grid, assignments, opts, guard) -> None:
        """Start values and parameters, then outputs propagated to a fixed point before the first step."""
        t0 = grid.t0
        if (rec := _supervisor.record()) is not None:
            rec.phase(_supervisor.INITIALIZING)
        for inst in instances.values():
            inst.setup_experiment(t0, grid.stop)
        self._apply_parameters(instances, assignments, t0)
        for inst in instances.values():
            inst.enter_initialization(t0)
        passes = self._fixed_point(units, plan, t0, opts.init_max_passes, True, guard)
        for inst in instances.values():
            inst.exit_initialization(t0)
        # FMUs may compute outputs in exitInitializationMode: settle once more before the first step
        self.info.init_passes = passes + self._fixed_point(units, plan, t0, opts.init_max_passes, False, guard)

    def _fixed_point(self, units, plan: Plan, t0: float, max_passes: int, in_init: bool, guard) -> int:
        """Propagate outputs to inputs in stepping order until nothing changes; return the passes needed.

        Converged when every value read changed by at most 1e-12 relative (1e-14 absolute) in a pass, and
        every Integer/Boolean is unchanged.
        """
        for u in units:
            u.pull(t0)
        prev_r, prev_i = plan.rvals.copy(), plan.ivals.copy()
        for p in range(1, max_passes + 1):
            if guard.signum is not None:
                raise InterruptedRun(guard.signum, t0)
            for u in units:
                if in_init and u.init_links:
                    self._push_parameter_links(u, t0)
                u.push(t0)
                u.pull(t0)
            if np.allclose(plan.rvals, prev_r, rtol=1e-12, atol=1e-14) and np.array_equal(plan.ivals, prev_i):
                return p
            prev_r[:], prev_i[:] = plan.rvals, plan.ivals
        worst = int(np.argmax(np.abs(plan.rvals - prev_r))) if len(prev_r) else None
        detail = ""
        if worst is not None:
            detail = f"; largest change {abs(plan.rvals[worst] - prev_r[worst]):.3g} in {self._real_name(plan, worst)}"
        LOG.warning(
            "initialization did not converge in %d passes%s (algebraic loop?); starting anyway",
            max_passes,
            detail,
        )
        return max_passes

    @staticmethod
    def _real_name(plan: Plan, index: int) -> str:
        for u in plan.units.values():
            for name in u.rnames:
                if index == 0:
                    return f"{u.name}.{name}"
                index -= 1
        return "?"

    @staticmethod
    def _push_parameter_links(u: Unit, t0: float) -> None:
        for type_, vr, buf, j, a, b in u.init_links:
            x = buf[j]
            value = a * x + b if type_ == "Real" else (bool(x) if type_ == "Boolean" else int(x))
            u.inst.set_values(type_, [vr], [value], t0)

    # -- the loop

    def _recorder(self, plan: Plan, writer: ResultWriter):
        """``record(t)``: one result row from the values read this step (one gather, no allocation)."""
        row = np.zeros(len(writer.columns))
        n_cols = len(writer.columns) - 1
        take_r, take_i = plan.rvals.take, plan.ivals.take  # bound methods: numpy.take's wrapper costs as much
        rec_r, rec_rc, rec_i, rec_ic = plan.rec_real, plan.rec_real_cols, plan.rec_int, plan.rec_int_cols
        out = row[1:]
        if plan.rec_str:
            return self._recorder_with_texts(plan, writer, row)
        if len(rec_i) == 0 and np.array_equal(rec_rc, np.arange(1, n_cols + 1)):

            def record(t: float) -> None:  # Real columns only, in rvals order or not: one take into the row
                row[0] = t
                take_r(rec_r, out=out, mode=TAKE_MODE)
                writer.append(row)

            return record
        # mixed Real and integer columns: gather each into its own buffer, then scatter into the row
        r_buf, i_buf, put = np.zeros(len(rec_r)), np.zeros(len(rec_i), dtype=plan.ivals.dtype), row.put

        def record_mixed(t: float) -> None:
            row[0] = t
            if len(r_buf):
                take_r(rec_r, out=r_buf, mode=TAKE_MODE)
                put(rec_rc, r_buf)
            take_i(rec_i, out=i_buf, mode=TAKE_MODE)
            put(rec_ic, i_buf)
            writer.append(row)

        return record_mixed

    @staticmethod
    def _recorder_with_texts(plan: Plan, writer: ResultWriter, row: np.ndarray):
        """``record(t)`` for a run that records String variables (their texts go beside the numeric row)."""
        rec_r, rec_rc, rec_i, rec_ic, rec_s = (
            plan.rec_real,
            plan.rec_real_cols,
            plan.rec_int,
            plan.rec_int_cols,
            plan.rec_str,
        )

        def record_texts(t: float) -> None:
            row[0] = t
            row.put(rec_rc, plan.rvals.take(rec_r))
            row.put(rec_ic, plan.ivals.take(rec_i))
            writer.append(row, [texts[j] for texts, j in rec_s])

        return record_texts

    def _watched_loop(self, units, plan, grid, writer, algorithm, opts, guard, watchdog, span) -> None:
        """:meth:`_loop` over the steps ``span`` (first, end), with the step time limit's watchdog if there is one."""
        if watchdog is None:
            self._loop(units, plan, grid, writer, algorithm, opts, guard, None, span)
            return
        watchdog.start()
        try:
            self._loop(units, plan, grid, writer, algorithm, opts, guard, watchdog, span)
        finally:
            watchdog.stop()
        if watchdog.error is not None:  # the last step timed out and the exception was swallowed
            raise _StepTimeout

    def _loop(self, units: list[Unit], plan: Plan, grid: Grid, writer, algorithm: str, opts, guard, wd, span) -> None:
        """The steps of one run; an FMU that ends the simulation (:class:`EndedByFmu`) ends it cleanly."""
        record = self._recorder(plan, writer)
        try:
            self._steps(units, grid, record, algorithm, opts, guard, wd, span)
        except EndedByFmu as end:
            unit = plan.units[end.component]
            unit.pull(end.time)  # FMI 2.0 allows fmi2Get* after a discarded step: its values at that time
            k = self.info.steps
            if end.time > grid.time(k) or (k % grid.every != 0 and k != 0):
                record(end.time)  # the row at grid.time(k) was recorded already, unless the interval skipped it
            self.info.ended_by, self.info.end_time = end.component, end.time
            LOG.info("%s", end)

    def _steps(self, units: list[Unit], grid: Grid, record, algorithm: str, opts, guard, wd, span) -> None:
        t0, h, n, every = grid.t0, grid.h, grid.n_steps, grid.every
        k, k_end = span  # (0, n), or from/to a checkpoint's step
        last_h = grid.step_size(n - 1)
        if k == 0:
            record(t0)
        progress = opts.progress
        p_every = max(1, n // 200)
        next_p = k + p_every
        jacobi = algorithm == "jacobi"
        rec = _supervisor.record()
        mark = rec.ints if rec is not None else None  # shared memory: the supervisor reads step and component
        if rec is not None:
            rec.phase(_supervisor.STEPPING)
        K, UNIT = _supervisor.K, _supervisor.UNIT
        while k < k_end:
            t = t0 + k * h
            t_next = t0 + (k + 1) * h if k + 1 < n else grid.stop  # the last row is at stop exactly
            if k + 1 == n:
                h = last_h  # shorter when the step does not divide the interval
            if wd is not None:
                if wd.error is not None:  # timed out, but the exception was swallowed (a ctypes callback)
                    raise _StepTimeout
                wd.k = k  # progress marks for the step time limit (two stores; no lock)
            if mark is not None:
                mark[K] = k
            if jacobi:
                for u in units:
                    u.push(t)
                for i, u in enumerate(units):
                    if wd is not None:
                        wd.unit = u
                    if mark is not None:
                        mark[UNIT] = i
                    u.step(t, h)
                for u in units:
                    u.pull(t_next)
            else:
                for i, u in enumerate(units):
                    if wd is not None:
                        wd.unit = u
                    if mark is not None:
                        mark[UNIT] = i
                    u.push(t)
                    u.step(t, h)
                    u.pull(t_next)
            k += 1
            self.info.steps = k
            if k % every == 0 or k == n:
                record(t_next)
            if guard.signum is not None and k < n:
                raise InterruptedRun(guard.signum, t_next)
            if progress is not None and k >= next_p:
                progress(k, n)
                next_p += p_every
        if rec is not None:
            rec.phase(_supervisor.FINISHING)
        if progress is not None:
            progress(n, n)
