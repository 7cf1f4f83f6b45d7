"""Model Exchange FMUs as co-simulation units: fmpy's own solvers integrate them between communication points.

:class:`ModelExchangeInstance` is an :class:`~orchestrator.fmi.FmuInstance` (the one interface the master and the
runner use) whose ``fmi2DoStep`` is not the FMU's (a Model Exchange FMU has none) but
:meth:`ModelExchangeInstance.do_step`, exposed as a C function in :attr:`raw` so that the master's per-step calls
stay the same. The FMI 2.0 functions both interfaces share (``fmi2SetReal``, ``fmi2GetReal``, ...) are the
FMU's own.

One step ``do_step(t, h)`` (the FMI 2.0 Model Exchange calling sequence, as in fmpy's ``simulateME``):

1. the solver restarts at ``t`` (inputs set by the master at ``t`` are held over the step: zero-order hold, and
   a restart keeps the solver from integrating across their jump);
2. it integrates to ``t + h``, stopping at the FMU's next time event and at state events (zero crossings of the
   event indicators); after each solver step ``fmi2SetTime`` and, unless the FMU says it needs none,
   ``fmi2CompletedIntegratorStep``;
3. at an event: ``fmi2EnterEventMode``, ``fmi2NewDiscreteStates`` until no new discrete states are needed,
   ``fmi2EnterContinuousTimeMode``, and a solver restart when the continuous states changed;
4. ``terminateSimulation`` from the FMU ends the run as a Co-Simulation FMU's ``fmi2Terminated`` does
   (:class:`~orchestrator.fmi.EndedByFmu`, at the time reached).

Solvers (:data:`SOLVERS`): ``cvode`` (fmpy's SUNDIALS CVode, BDF, variable step, relative tolerance
``relative_tolerance``, absolute tolerance ``relative_tolerance * nominal``) and ``euler`` (fmpy's forward Euler,
fixed sub-steps of at most ``max_step``, default the communication step).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

from fmpy.fmi2 import FMU2Model

from .errors import CosimError
from .fmi import FmuInstance, FmuModel

SOLVERS = ("cvode", "euler")
_DO_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
_EPS = 1e-12  # relative: an event time within this of the step's end is at the end


@dataclass(frozen=True)
class SolverOptions:
    """How Model Exchange FMUs are integrated between communication points.

    Attributes
    ----------
    solver : str
        ``"cvode"`` (default) or ``"euler"``.
    relative_tolerance : float
        CVode's relative tolerance (the absolute one is this times each state's nominal value).
    max_step : float, optional
        Largest internal step [s]: CVode's limit (default ``(stop - start) / 50``, as fmpy), Euler's fixed
        sub-step (default: one sub-step per communication step).
    """

    solver: str = "cvode"
    relative_tolerance: float = 1e-6
    max_step: float | None = None

    def checked(self) -> SolverOptions:
        if self.solver not in SOLVERS:
            raise CosimError(f"solver '{self.solver}' must be one of {', '.join(SOLVERS)}")
        if not (math.isfinite(self.relative_tolerance) and self.relative_tolerance > 0.0):
            raise CosimError(f"relative tolerance {self.relative_tolerance!r} must be a positive number")
        if self.max_step is not None and not (math.isfinite(self.max_step) and self.max_step > 0.0):
            raise CosimError(f"solver max step {self.max_step!r} s must be a positive number")
        return self


class _HeldInputs:
    """fmpy's solvers call ``input.apply(t)``: inputs are held over the step (the master set them)."""

    def apply(self, *args, **kwargs) -> None:
        return None


class ModelExchangeInstance(FmuInstance):
    """One FMI 2.0 Model Exchange instance that steps like a co-simulation instance (see the module docstring).

    Parameters
    ----------
    model : FmuModel
        An extracted FMU whose :attr:`~orchestrator.fmi.FmuModel.interface` is ``"ModelExchange"``.
    name : str
        Instance name.
    solver : SolverOptions, optional
        Solver and tolerances (default CVode, relative tolerance 1e-6).
    """

    def __init__(self, model: FmuModel, name: str, solver: SolverOptions | None = None):
        super().__init__(model, name)
        self.solver_options = (solver or SolverOptions()).checked()  # read at each initialization
        self._md = model.md
        self._nx = int(model.md.numberOfContinuousStates or 0)
        self._nz = int(model.md.numberOfEventIndicators or 0)
        self._needs_completed = not bool(getattr(model.md.modelExchange, "completedIntegratorStepNotNeeded", False))
        self._solver = None
        self._time = 0.0
        self._span = 1.0
        self._next_event: float | None = None
        self._ended_at: float | None = None
        self._step_fn = _DO_STEP(self._c_do_step)  # kept alive as long as the instance
        self.raw = dict(self.raw)
        self.raw["fmi2DoStep"] = self._step_fn

    def _load(self, model: FmuModel, name: str):
        return FMU2Model(
            guid=model.guid,
            unzipDirectory=str(model.unzipdir),
            modelIdentifier=model.model_identifier,
            instanceName=name,
        )

    # -- lifecycle: the event iteration after initialization, the solver per run

    def setup_experiment(self, start: float, stop: float | None) -> None:
        super().setup_experiment(start, stop)
        self._time = start
        self._span = (stop - start) if stop is not None and stop > start else 1.0

    def exit_initialization(self, time: float) -> None:
        super().exit_initialization(time)
        self._ended_at = None
        self._guarded("fmi2NewDiscreteStates", time, self._event_iteration, time)
        if self._ended_at is not None:
            return
        self._guarded("fmi2EnterContinuousTimeMode", time, self.fmu.enterContinuousTimeMode)
        self._solver = self._guarded("solver", time, self._make_solver, time)

    def reset(self) -> None:
        self._solver = None
        super().reset()

    def _make_solver(self, t0: float):
        from fmpy.simulation import ForwardEuler

        fmu = self.fmu
        args = {
            "nx": self._nx,
            "nz": self._nz,
            "get_x": fmu.getContinuousStates,
            "set_x": fmu.setContinuousStates,
            "get_dx": fmu.getDerivatives,
            "get_z": fmu.getEventIndicators,
            "input": _HeldInputs(),
        }
        opts = self.solver_options
        if opts.solver == "euler":
            return ForwardEuler(**args)
        from fmpy.sundials import CVodeSolver

        return CVodeSolver(
            get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime,
            startTime=t0,
            maxStep=opts.max_step or self._span / 50.0,
            relativeTolerance=opts.relative_tolerance,
            **args,
        )

    def _guarded(self, call: str, time: float, fn, *args):
        """Run an fmpy call; an exception becomes the FMI error status of ``call`` (SimulationError)."""
        try:
            return fn(*args)
        except Exception as exc:  # fmpy raises FMICallException, CVode RuntimeError: both become FMI errors
            self.last_message = self.last_message or str(exc)
            self.check(call, 4 if getattr(exc, "status", 3) == 4 else 3, time)

    # -- one step

    def termination_time(self) -> float | None:
        return self._ended_at

    def _c_do_step(self, component, t: float, h: float, no_set_prior: int) -> int:
        """fmi2DoStep as a C callback: ctypes drops exceptions raised in callbacks, so they become a status."""
        try:
            return self.do_step(t, h)
        except BaseException as exc:  # noqa: BLE001 - reported through the status and last_message
            self.last_message = f"{type(exc).__name__}: {exc}"
            return 4 if getattr(exc, "status", 3) == 4 else 3

    def do_step(self, t: float, h: float) -> int:
        """Integrate from ``t`` to ``t + h``; an fmi2Status (0 ok, 2 the FMU ended the simulation)."""
        if self._ended_at is not None:
            return 2
        fmu, solver, target = self.fmu, self._solver, t + h
        eps = _EPS * max(1.0, abs(target))
        fmu.setTime(t)
        restart = getattr(solver, "reset", None)  # CVode has one; fmpy's Euler keeps no history
        if restart is not None:
            restart(t)
        time = t
        while time < target - eps:
            t_next = target
            time_event = self._next_event is not None and self._next_event < target - eps
            if time_event:
                t_next = self._next_event
            if self.solver_options.solver == "euler":  # fixed sub-steps; fmpy's Euler returns tNext itself
                t_next = min(t_next, time + (self.solver_options.max_step or h))
            state_event, _, time = solver.step(time, t_next)
            fmu.setTime(time)
            step_event = False
            if self._needs_completed:
                step_event, terminate = fmu.completedIntegratorStep()
                if terminate:
                    self._ended_at = time
                    return 2
            at_time_event = self._next_event is not None and abs(time - self._next_event) <= eps
            if state_event or at_time_event or step_event:
                fmu.enterEventMode()
                changed = self._event_iteration(time)
                if self._ended_at is not None:
                    return 2
                fmu.enterContinuousTimeMode()
                if changed and restart is not None:
                    restart(time)
        self._time = target
        return 0

    def _event_iteration(self, time: float) -> bool:
        """fmi2NewDiscreteStates until none is needed; True when the continuous states or nominals changed."""
        changed, needed = False, True
        while needed:
            needed, terminate, nominals, values, defined, next_time = self.fmu.newDiscreteStates()
            changed = changed or nominals or values
            self._next_event = next_time if defined else None
            if terminate:
                self._ended_at = time
                return changed
        return changed
