"""One FMI 2.0 co-simulation FMU on its own: parameters, inputs, a fixed time grid, recorded outputs.

This is the engine of :mod:`orchestrator.testing` (the FMU test harness) and of ``cosim simulate``. It reuses
the orchestrator's FMI layer (:class:`~orchestrator.fmi.FmuInstance`: the FMU's messages forwarded to the
``orchestrator.fmu`` logger, every status above warning raised as :class:`~orchestrator.errors.SimulationError`
naming the call, the time and the FMU's last message, fmi2Fatal instances never freed). Inputs and tables:
:mod:`orchestrator.tables`; the clock, saved states and the recorder: :mod:`orchestrator.runstate`.

Time grid and step semantics (the same as the orchestrator's master, :mod:`orchestrator.stepping`):

- ``t_k = t0 + k h`` on an integer counter, never accumulated. When the step size changes (or after
  :meth:`FmuRunner.set_state` with an explicit time) the counter snaps to the grid ``t0 + k h`` of the new step
  if the current time lies on it (to 1e-9 h), otherwise a new grid starts at the current time.
- At every grid time ``t_k`` the inputs are set to their values at ``t_k``, the row ``t_k`` is recorded (so an
  output with direct feedthrough shows its value for the inputs at ``t_k``), then ``fmi2DoStep(t_k, h)`` runs
  with those inputs held over the step (zero-order hold). The last row is at the stop time, no step after it.
"""

from __future__ import annotations

import contextlib
import ctypes
import difflib
import fnmatch
import math
import sys
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from . import supervisor as _supervisor
from .archive import DEFAULT_LIMITS, ArchiveLimits, Workspace
from .errors import CosimError, InterruptedRun, SimulationError
from .fmi import STATUS, EndedByFmu, FmuInstance, Variable
from .fmi3 import Fmi3Instance, Fmi3Model, open_fmu
from .modelexchange import ModelExchangeInstance, SolverOptions
from .params import coerce, python_values
from .results import ResultWriter
from .runstate import Clock, FmuState, LoggingInstance, Recorder, RunSummary
from .ssp import ParameterValue
from .stepping import Grid, SignalGuard, make_grid
from .tables import NUMERIC_TYPES, InputPlan, Inputs

_CHUNK = 1024  # grid points whose table/array input values are computed at once


class FmuRunner:
    """One FMI 2.0 co-simulation FMU, extracted to a temporary ``cosim-*`` folder and instantiated.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    params : mapping, optional
        Parameter (and other settable start) values by variable name, applied before
        ``fmi2EnterInitializationMode`` of every :meth:`initialize`/:meth:`simulate`. Values are checked against
        the modelDescription: Real takes float or int, Integer int, Boolean bool, strings are parsed by the
        variable's type. Declared min/max are not enforced (the FMU's own checks may be under test).
    name : str, optional
        Instance name: the prefix of the FMU's forwarded log messages and of errors (default: the file stem).
    check_finite : bool
        Raise :class:`SimulationError` when a recorded Real output is NaN or Inf (default True).
    limits : ArchiveLimits
        Zip-bomb limits for the extraction.
    validation : str
        ``"strict"`` (default) or ``"warn"``: run an FMU whose modelDescription fmpy rejects, its problems logged
        as warnings (:class:`~orchestrator.fmi.FmuModel`).
    solver : SolverOptions, optional
        For a Model Exchange FMU: the solver between communication points (:mod:`orchestrator.modelexchange`).

    Always :meth:`close` it (or use ``with``): the instance is terminated and freed (unless it returned
    fmi2Fatal, see :meth:`orchestrator.fmi.FmuInstance.free`) and the temporary folder removed.
    """

    def __init__(
        self,
        path: str | Path,
        params: Mapping[str, object] | None = None,
        *,
        name: str | None = None,
        check_finite: bool = True,
        limits: ArchiveLimits = DEFAULT_LIMITS,
        validation: str = "strict",
        solver: SolverOptions | None = None,
    ):
        self.path = Path(path)
        self.label = self.path.name
        self.name = name or self.path.stem
        self.check_finite = check_finite
        self.instance: LoggingInstance | None = None
        self._workspace: Workspace | None = None
        self._log: list[tuple[int, str]] = []
        self._states: list[FmuState] = []
        self._clock = Clock(0.0)
        self._ready = False  # in step mode: initialized, or a state was set
        self.ended: EndedByFmu | None = None  # set when the FMU ended the last run (fmi2Terminated)
        self._failure: str | None = None  # status of the last failed call ("discard", "error", "fatal", ...)
        self.info: RunSummary | None = None
        self.model = open_fmu(self.path, self.label, limits, validation=validation)  # no folder for a non-FMU
        self.solver = (solver or SolverOptions()).checked()
        self.params = self.typed_params(params)
        self._workspace = Workspace()
        try:
            self._new_instance()
        except BaseException:
            self.close()
            raise

    # -- lifecycle

    def _new_instance(self) -> None:
        self.model.extract(self._workspace)
        if self.model.interface == "ModelExchange":
            self.instance = _LoggingModelExchange(self.model, self.name, self._log)
            self.instance.solver_options = self.solver
        elif isinstance(self.model, Fmi3Model):
            self.instance = _LoggingFmi3(self.model, self.name, self._log)
        else:
            self.instance = LoggingInstance(self.model, self.name, self._log)
        self._raw, self._component = self.instance.raw, None
        self.instance.instantiate()
        self._component = self.instance.fmu.component

    def __enter__(self) -> FmuRunner:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None and self._log and hasattr(exc, "add_note"):
            exc.add_note(f"FMU log of {self.name} (last messages):\n" + self.log_text(last=20))
        self.close()

    @property
    def closed(self) -> bool:
        return self._workspace is None

    def close(self) -> None:
        """Terminate (when FMI allows it) and free the instance, remove the temporary folder; idempotent."""
        inst, self.instance = self.instance, None
        try:
            if inst is not None:
                self._release(inst)
        finally:
            if self._workspace is not None:
                self._workspace.close()
                self._workspace = None

    def _release(self, inst: FmuInstance) -> None:
        """Free the saved states, terminate when FMI 2.0 allows it, free the instance (FmuInstance.free rules)."""
        try:
            self._free_states(inst)
            if self._ready and not inst.fatal:
                if inst.failed and self._failure == "discard":
                    inst.raw["fmi2Terminate"](inst.fmu.component)  # allowed after a discarded step
                    inst.terminated = True
                else:
                    inst.terminate()
        finally:
            self._ready = False
            inst.free()

    def _free_states(self, inst: FmuInstance) -> None:
        for s in self._states:
            if not s.freed and not inst.fatal:
                inst.raw["fmi2FreeFMUstate"](inst.fmu.component, ctypes.byref(s.pointer))
            s.freed = True
        self._states.clear()

    # -- the interface

    @property
    def variables(self) -> dict[str, Variable]:
        """Every ScalarVariable by name (type, causality, variability, start, unit, ...)."""
        return self.model.variables

    def names(self, causality: str) -> list[str]:
        """Variable names of one causality (``"input"``, ``"output"``, ``"parameter"``, ...), in file order."""
        return [v.name for v in self.model.variables.values() if v.causality == causality]

    @property
    def default_experiment(self) -> tuple[float | None, float | None, float | None]:
        """``(startTime, stopTime, stepSize)`` of the modelDescription's DefaultExperiment (None when absent)."""
        de = self.model.md.defaultExperiment
        if de is None:
            return (None, None, None)
        return tuple(None if x is None else float(x) for x in (de.startTime, de.stopTime, de.stepSize))

    @property
    def time(self) -> float:
        """Current simulation time [s]: ``t0 + k h``."""
        return self._clock.time

    @property
    def messages(self) -> list[str]:
        """Every message the FMU logged, in order (one line each)."""
        return [text for _, text in self._log]

    def log_text(self, last: int | None = None) -> str:
        """The FMU's messages as ``[status] text`` lines (the ``last`` ones only, if given)."""
        items = self._log if last is None else self._log[-last:]
        return "\n".join(f"[{STATUS[s] if 0 <= s < len(STATUS) else s}] {text}" for s, text in items) or "(no messages)"

    # -- names and values

    def variable(self, name: str) -> Variable:
        var = self.model.variables.get(name)
        if var is None:
            raise CosimError(f"{self.label}: no variable '{name}'{_did_you_mean(name, self.model.variables)}")
        return var

    def input_variable(self, name: str) -> Variable:
        """A variable an input table (or ``inputs=``) may drive: an input, or a tunable parameter (FMI 2.0 lets
        ``fmi2Set*`` change those between steps); a fixed parameter is refused with the reason."""
        var = self.variable(name)
        if var.causality == "parameter" and var.variability != "tunable":
            raise CosimError(
                f"{self.label}: '{name}' is a {var.variability} parameter: FMI 2.0 allows only tunable parameters "
                "to change during a run; set it before the run with --param / params="
            )
        if var.causality not in ("input", "parameter"):
            raise CosimError(f"{self.label}: '{name}' is not an input (causality '{var.causality}'){_roles_hint(self)}")
        if var.type not in NUMERIC_TYPES:
            raise CosimError(f"{self.label}: input '{name}' is a {var.type}; only numeric inputs can be driven")
        return var

    def typed(self, var: Variable, value, role: str):
        """``value`` converted to ``var``'s FMI type; CosimError naming the variable otherwise.

        Only the type is checked: values outside a declared min/max, NaN or Inf reach the FMU, whose own
        handling of them may be what a test is about.
        """
        pv = value if isinstance(value, ParameterValue) else python_values({var.name: value}, role)[0]
        try:
            return coerce(pv, var, self.model.units)
        except ValueError as exc:
            raise CosimError(f"{self.label}: {role} {var.name}: {exc}") from None

    def typed_params(self, params: Mapping[str, object] | None) -> dict[str, tuple[Variable, object]]:
        """Check parameter values by name: they must name settable non-input variables of this FMU."""
        out = {}
        for name, value in (params or {}).items():
            var = self.variable(name)
            if var.causality == "input":
                raise CosimError(f"{self.label}: '{name}' is an input: drive it with inputs=, not params=")
            if not var.settable:
                raise CosimError(
                    f"{self.label}: '{name}' ({var.causality}, {var.variability}) cannot be set{_roles_hint(self)}"
                )
            out[name] = (var, self.typed(var, value, "parameter"))
        return out

    def select(self, patterns: Sequence[str] | None) -> list[Variable]:
        """Variables to record: every output by default, else exact names or glob patterns, in that order."""
        candidates = [v for v in self.model.variables.values() if v.type in (*NUMERIC_TYPES, "String")]
        if patterns is None:
            chosen = [v for v in candidates if v.causality == "output"]
        else:
            chosen, seen = [], set()
            for pat in [patterns] if isinstance(patterns, str) else patterns:
                hits = [v for v in candidates if v.name == pat] or [
                    v for v in candidates if fnmatch.fnmatchcase(v.name, pat)
                ]
                if not hits:
                    hint = _did_you_mean(pat, self.variables)
                    raise CosimError(f"{self.label}: '{pat}' matches no numeric or String variable{hint}")
                for v in hits:
                    if v.name not in seen:
                        seen.add(v.name)
                        chosen.append(v)
        if any(v.name == "time" for v in chosen):
            raise CosimError(f"{self.label}: a variable named 'time' would clash with the time column")
        return chosen

    # -- FMI calls

    @contextlib.contextmanager
    def _calls(self):
        """Remember the status of a failed FMI call (for the cleanup rules of :meth:`close`)."""
        try:
            yield
        except SimulationError as exc:
            self._failure = exc.status
            raise

    def _check(self, call: str, status: int, t: float | None) -> None:
        with self._calls():
            self.instance.check(call, status, t)

    def _require_ready(self, what: str) -> None:
        if self.instance is None:
            raise CosimError(f"{self.label}: {what}: the FMU is closed")
        if not self._ready:
            raise CosimError(f"{self.label}: {what}: call initialize() (or simulate(), or set_state()) first")
        if self.ended is not None:
            raise CosimError(f"{self.label}: {what}: {self.ended}; call initialize() (or simulate()) to start anew")

    def _set_groups(self, pairs: Iterable[tuple[Variable, object]], t: float) -> None:
        groups: dict[str, tuple[list, list]] = {}
        for var, x in pairs:
            vrs, xs = groups.setdefault(var.type, ([], []))
            vrs.append(var.vr)
            xs.append(x)
        with self._calls():
            for type_, (vrs, xs) in groups.items():
                self.instance.set_values(type_, vrs, xs, t)

    def initialize(
        self,
        start_time: float = 0.0,
        stop_time: float | None = None,
        *,
        inputs: Mapping[str, object] | None = None,
        params: Mapping[str, object] | None = None,
    ) -> None:
        """fmi2SetupExperiment, parameters, fmi2EnterInitializationMode, input values, fmi2ExitInitializationMode.

        ``params`` add to (override) the constructor's for this run; ``inputs`` are constant values set in
        initialization mode (e.g. the state an FMU initializes from). A second call resets the FMU first
        (fmi2Reset, or a fresh instance after fmi2Fatal).
        """
        values = [(self.input_variable(n), x) for n, x in (inputs or {}).items()]
        self._start(
            float(start_time), stop_time, self._merged(params), [(v, self.typed(v, x, "input")) for v, x in values]
        )

    def _merged(self, params) -> list[tuple[Variable, object]]:
        merged = dict(self.params)
        merged.update(self.typed_params(params))
        return list(merged.values())

    def _start(self, start: float, stop: float | None, params: list, inputs: list) -> None:
        if self.instance is None:
            raise CosimError(f"{self.label}: initialize: the FMU is closed")
        if self._ready or self._failure is not None:
            self._reset()
        with self._calls():
            self.instance.setup_experiment(start, None if stop is None else float(stop))
            self._set_groups(params, start)
            self.instance.enter_initialization(start)
            self._set_groups(inputs, start)
            self.instance.exit_initialization(start)
        self._clock = Clock(start)
        self._ready = True
        self.ended = None

    def _reset(self) -> None:
        """fmi2Reset for the next run; after fmi2Fatal (or a failed reset) a fresh instance instead."""
        inst = self.instance
        self._ready = False
        if not inst.fatal:
            self._free_states(inst)
            try:
                inst.reset()
                inst.failed, self._failure = False, None
                return
            except SimulationError:
                pass
        self.instance = None
        self._release(inst)
        self._failure = None
        self._new_instance()

    def set(self, values: Mapping[str, object] | None = None, /, **kw) -> None:
        """Set inputs (or tunable parameters) now: ``set(theta=0.1)`` or ``set({"theta": 0.1})``."""
        self._require_ready("set")
        pairs = []
        for name, x in {**(values or {}), **kw}.items():
            var = self.variable(name)
            if var.causality != "input" and var.variability != "tunable":
                raise CosimError(
                    f"{self.label}: '{name}' is a {var.variability} {var.causality}: only inputs and tunable "
                    "parameters can be set after initialization (give parameters in params=)"
                )
            pairs.append((var, self.typed(var, x, "input" if var.causality == "input" else "parameter")))
        self._set_groups(pairs, self.time)

    def get(self, *names: str):
        """Current values by name: one name gives a value, several a tuple (float, int or bool by FMI type)."""
        if self.instance is None:
            raise CosimError(f"{self.label}: get: the FMU is closed")
        if not names:
            raise TypeError("get() needs at least one variable name")
        vars_ = [self.variable(n) for n in names]
        out: list = [None] * len(vars_)
        by_type: dict[str, list[int]] = {}
        for i, v in enumerate(vars_):
            by_type.setdefault(v.type, []).append(i)
        with self._calls():
            for type_, idx in by_type.items():
                got = self.instance.get_values(type_, [vars_[i].vr for i in idx], self.time)
                for i, x in zip(idx, got, strict=True):
                    out[i] = x
        return out[0] if len(out) == 1 else tuple(out)

    def step(self, h: float | None = None) -> float:
        """One fmi2DoStep(t, h) from the current time; returns the new time. ``h`` defaults to the last step."""
        self._require_ready("step")
        h = self._step_size(h)
        self._clock.use(h)
        t = self._clock.time
        st = self._raw["fmi2DoStep"](self._component, t, h, 0)
        if st > 1:
            self._check("fmi2DoStep", st, t)
        self._clock.k += 1
        return self._clock.time

    def _step_size(self, h: float | None, new_run: bool = False) -> float:
        if h is None:
            if self._clock.h is None:
                raise CosimError(f"{self.label}: give the step size h (no step was taken yet)")
            return self._clock.h
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise CosimError(f"{self.label}: step {h:g} s must be a finite number > 0")
        fixed = not self.model.can_handle_variable_step
        if fixed and not new_run and self._clock.h is not None and h != self._clock.h:
            raise CosimError(
                f"{self.label}: the FMU declares canHandleVariableCommunicationStepSize=false; keep the step "
                f"{self._clock.h:g} s (asked for {h:g} s)"
            )
        return h

    # -- runs

    def simulate(
        self,
        stop_time: float,
        step: float,
        *,
        start_time: float = 0.0,
        inputs: Inputs | None = None,
        outputs: Sequence[str] | None = None,
        params: Mapping[str, object] | None = None,
        interpolation: str = "auto",
        output: str | Path | None = None,
        keep: bool = True,
        progress: Callable[[int, int], None] | None = None,
        handle_signals: bool = False,
    ) -> np.ndarray | None:
        """Initialize at ``start_time`` and run to ``stop_time``; return the rows (see :meth:`run`)."""
        h = self._step_size(step, new_run=True)
        grid = make_grid(float(start_time), float(stop_time), h, None, fixed_step=self._fixed_step())
        plan = InputPlan(self, inputs, grid.n_steps, h, interpolation)
        recorder = Recorder(self, outputs)
        self._start(grid.t0, grid.stop, self._merged(params), plan.start_values(grid.t0))
        self._clock.use(h)
        return self._execute(plan, recorder, grid, output, keep, progress, handle_signals)

    def run(
        self,
        stop_time: float,
        step: float | None = None,
        *,
        inputs: Inputs | None = None,
        outputs: Sequence[str] | None = None,
        interpolation: str = "auto",
        output: str | Path | None = None,
        keep: bool = True,
        progress: Callable[[int, int], None] | None = None,
        handle_signals: bool = False,
    ) -> np.ndarray | None:
        """Continue from the current time to ``stop_time`` in steps ``step``; return the rows.

        Rows: the current time, then one after every step (``time`` first, then ``outputs``: names or glob
        patterns of any numeric variable, default every output), as a numpy structured array (float64 Reals,
        int64 Integers, bool Booleans), also streamed to the CSV file ``output`` when given (None with
        ``keep=False``). Raises :class:`SimulationError` with ``.results`` holding the rows before the failure.
        """
        self._require_ready("run")
        h = self._step_size(step)
        self._clock.use(h)
        grid = make_grid(self._clock.time, float(stop_time), h, None, fixed_step=self._fixed_step())
        plan = InputPlan(self, inputs, grid.n_steps, h, interpolation)
        recorder = Recorder(self, outputs)
        return self._execute(plan, recorder, grid, output, keep, progress, handle_signals)

    def _fixed_step(self) -> str | None:
        """The FMU's name when it cannot take a shorter last step (canHandleVariableCommunicationStepSize=false)."""
        return None if self.model.can_handle_variable_step else self.label

    def _execute(self, plan, recorder, grid: Grid, output, keep, progress, handle_signals) -> np.ndarray | None:
        n, h = grid.n_steps, grid.h
        writer = ResultWriter(recorder.names, recorder.types, n + 1 if keep else 0, output, keep)
        self.info = RunSummary(n, h, self._clock.time, grid.stop, output)
        self.ended = None
        wall0 = _time.perf_counter()
        ok = False
        with SignalGuard(handle_signals) as guard:
            try:
                self._loop(plan, recorder, writer, grid, progress, guard)
                ok = True
            except EndedByFmu as end:  # not an error: the FMU asked to end the simulation (fmi2Terminated)
                self._end_run(end, recorder, writer)
                ok = True
            except SimulationError as exc:
                exc.results = writer.array()  # the rows before the failure (also on disk)
                raise
            finally:
                writer.close(None if ok else sys.exc_info()[1])  # the status file says how the run ended
                self.info.rows, self.info.wall_time = writer.n, _time.perf_counter() - wall0
        return writer.array()

    def _end_run(self, end: EndedByFmu, recorder: Recorder, writer) -> None:
        """The FMU ended the simulation at ``end.time``: a last row there (FMI 2.0 allows fmi2Get* after the
        discarded step), the clock moved to it; further steps need a new run."""
        last = self._clock.time
        if end.time > last:
            recorder.record(end.time, writer)
        self._clock.anchor, self._clock.k = max(end.time, last), 0
        self.info.stop_time = self._clock.anchor
        self.ended = end

    def _loop(self, plan: InputPlan, recorder: Recorder, writer, grid: Grid, progress, guard) -> None:
        n, h = grid.n_steps, grid.h
        plan.bind(self.instance, self._check)
        recorder.bind(self.instance, self._check)
        do_step, comp = self._raw["fmi2DoStep"], self._component
        anchor, k0 = self._clock.anchor, self._clock.k
        p_every = max(1, n // 200)
        rec = _supervisor.record()  # a supervised child: where the run is, for the parent (no cost otherwise)
        mark, K = (rec.ints if rec is not None else None), _supervisor.K
        if rec is not None:
            rec.begin_run([self.name], anchor + k0 * h, h, n, self.info.output)
            rec.phase(_supervisor.STEPPING, 0)
        for j0 in range(0, n + 1, _CHUNK):
            j1 = min(n + 1, j0 + _CHUNK)
            times = (anchor + (k0 + np.arange(j0, j1)) * h).tolist()  # same doubles as anchor + k * h
            if j1 == n + 1:
                times[-1] = grid.stop  # the last row is at the stop time exactly
            plan.load(j0, j1, times)
            for i, t in enumerate(times):
                plan.apply(i, t)
                recorder.record(t, writer)
                j = j0 + i
                if j == n:
                    if not grid.divides:
                        self._clock.anchor, self._clock.k = grid.stop, 0  # off the grid after a shorter step
                    break
                if mark is not None:
                    mark[K] = j
                st = do_step(comp, t, h if j + 1 < n else grid.step_size(j), 0)
                if st > 1:
                    if st == 2:  # discard: the FMU may be ending the simulation (EndedByFmu), else an error
                        with self._calls():
                            self.instance.step_discarded(t)
                    self._check("fmi2DoStep", st, t)
                self._clock.k = k0 + j + 1
                self.info.steps = j + 1
                if guard.signum is not None and j + 1 < n:
                    raise InterruptedRun(guard.signum, self._clock.time)
                if progress is not None and (j + 1) % p_every == 0:
                    progress(j + 1, n)

    # -- FMU state

    def _require_state_support(self) -> None:
        if self.instance is None:
            raise CosimError(f"{self.label}: FMU state: the FMU is closed")
        md = self.model.md
        part = md.coSimulation if self.model.interface == "CoSimulation" else md.modelExchange
        if not part.canGetAndSetFMUstate:
            raise CosimError(f"{self.label}: the FMU does not support fmi2GetFMUstate (canGetAndSetFMUstate=false)")

    def get_state(self) -> FmuState:
        """fmi2GetFMUstate, with the current time (restored by :meth:`set_state`)."""
        self._require_ready("get_state")
        self._require_state_support()
        pointer = fmi2FMUstate()
        self._check("fmi2GetFMUstate", self._raw["fmi2GetFMUstate"](self._component, ctypes.byref(pointer)), self.time)
        state = FmuState(pointer, self._clock.snapshot())
        self._states.append(state)
        return state

    def set_state(self, state: FmuState, *, time: float | None = None) -> None:
        """fmi2SetFMUstate; the time goes back to the state's (``time`` is required for a deserialized state)."""
        self._require_state_support()
        if state.freed:
            raise CosimError(f"{self.label}: set_state: this FMU state was freed")
        if state.clock is None and time is None:
            raise CosimError(f"{self.label}: set_state: a deserialized state carries no time; give time=...")
        self._check("fmi2SetFMUstate", self._raw["fmi2SetFMUstate"](self._component, state.pointer), time)
        self.ended = None
        if time is None:
            self._clock.restore(state.clock)
        else:
            self._clock.anchor, self._clock.k, self._clock.h = float(time), 0, None
        self._ready = True

    def free_state(self, state: FmuState) -> None:
        """fmi2FreeFMUstate (also done for every remaining state at :meth:`close`)."""
        if not state.freed:
            self._check(
                "fmi2FreeFMUstate",
                self._raw["fmi2FreeFMUstate"](self._component, ctypes.byref(state.pointer)),
                self.time,
            )
            state.freed = True

    def serialize_state(self, state: FmuState) -> bytes:
        """fmi2SerializeFMUstate: the FMU's own bytes (they restore another instance of the same FMU)."""
        self._require_state_support()
        size = ctypes.c_size_t()
        self._check(
            "fmi2SerializedFMUstateSize",
            self._raw["fmi2SerializedFMUstateSize"](self._component, state.pointer, ctypes.byref(size)),
            self.time,
        )
        buf = ctypes.create_string_buffer(size.value)
        self._check(
            "fmi2SerializeFMUstate",
            self._raw["fmi2SerializeFMUstate"](self._component, state.pointer, buf, size),
            self.time,
        )
        return buf.raw

    def deserialize_state(self, data: bytes) -> FmuState:
        """fmi2DeSerializeFMUstate into a new state of this instance (no time attached)."""
        self._require_state_support()
        pointer = fmi2FMUstate()
        buf = ctypes.create_string_buffer(bytes(data), size=len(data))
        self._check(
            "fmi2DeSerializeFMUstate",
            self._raw["fmi2DeSerializeFMUstate"](self._component, buf, len(data), ctypes.byref(pointer)),
            self.time,
        )
        state = FmuState(pointer, None)
        self._states.append(state)
        return state


class _LoggingModelExchange(LoggingInstance, ModelExchangeInstance):
    """A Model Exchange instance that keeps the FMU's messages, as :class:`LoggingInstance` does."""


class _LoggingFmi3(LoggingInstance, Fmi3Instance):
    """An FMI 3.0 instance that keeps the FMU's messages, as :class:`LoggingInstance` does."""


def _did_you_mean(name: str, pool: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(pool), n=3, cutoff=0.6)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


def _roles_hint(runner: FmuRunner) -> str:
    def some(names: list[str]) -> str:
        return (", ".join(names[:8]) + (", ..." if len(names) > 8 else "")) or "none"

    return f" (inputs: {some(runner.names('input'))}; parameters: {some(runner.names('parameter'))})"


# ---------------------------------------------------------------------------------------- simulate_fmu


def simulate_fmu(
    path: str | Path,
    *,
    stop_time: float | None = None,
    step: float | None = None,
    start_time: float | None = None,
    params: Mapping[str, object] | None = None,
    inputs: Inputs | None = None,
    interpolation: str = "auto",
    outputs: Sequence[str] | None = None,
    output: str | Path | None = None,
    keep: bool = True,
) -> np.ndarray | None:
    """Open one FMU, run it once, free it; the results as a structured array (``time`` + ``outputs``).

    Defaults: start and stop time and step from the FMU's DefaultExperiment, else 0 s, 1 s and 1 ms.
    """
    with FmuRunner(path, params) as fmu:
        start, stop, h = experiment_defaults(fmu, start_time, stop_time, step)
        return fmu.simulate(
            stop, h, start_time=start, inputs=inputs, interpolation=interpolation, outputs=outputs,
            output=output, keep=keep,
        )  # fmt: skip


def experiment_defaults(
    fmu: FmuRunner, start: float | None, stop: float | None, step: float | None
) -> tuple[float, float, float]:
    """Given values, else the FMU's DefaultExperiment, else start 0 s, stop 1 s, step 1e-3 s."""
    de_start, de_stop, de_step = fmu.default_experiment
    start = start if start is not None else de_start if de_start is not None else 0.0
    stop = stop if stop is not None else de_stop if de_stop is not None else 1.0
    step = step if step is not None else de_step if de_step is not None else 1e-3
    return float(start), float(stop), float(step)
