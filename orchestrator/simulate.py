"""One FMI 2.0 co-simulation FMU on its own: parameters, inputs, a fixed time grid, recorded outputs.

This is the engine of :mod:`orchestrator.testing` (the FMU test harness) and of ``cosim simulate``. It reuses
the orchestrator's FMI layer (:class:`~orchestrator.fmi.FmuInstance`: the FMU's messages forwarded to the
``orchestrator.fmu`` logger, every status above warning raised as :class:`~orchestrator.errors.SimulationError`
naming the call, the time and the FMU's last message, fmi2Fatal instances never freed).

Time grid and step semantics (the same as the orchestrator's master):

- ``t_k = t0 + k h`` on an integer counter, never accumulated. When the step size changes (or after
  :meth:`FmuRunner.set_state` with an explicit time) the counter snaps to the grid ``t0 + k h`` of the new step
  if the current time lies on it (to 1e-9 h), otherwise a new grid starts at the current time.
- At every grid time ``t_k`` the inputs are set to their values at ``t_k``, the row ``t_k`` is recorded (so an
  output with direct feedthrough shows its value for the inputs at ``t_k``), then ``fmi2DoStep(t_k, h)`` runs
  with those inputs held over the step (zero-order hold). The last row is at the stop time, no step after it.
- Inputs: a constant; a callable ``f(t)`` (called once per grid time, in order); a 1-D array with one value
  per grid time ``t_0 .. t_n``; a table, ``(times, values)`` for one input, or a structured array / CSV file
  with a ``time`` column and one column per input. ``interpolation="hold"`` takes the value of the last table
  row whose time is <= t (a row within 1e-9 h of t counts as reached; repeated times give steps), ``"linear"``
  interpolates between rows (Integer and Boolean inputs always hold). Before the first row a table gives its
  first value, after the last row its last value.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import difflib
import fnmatch
import math
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from .archive import DEFAULT_LIMITS, ArchiveLimits, Workspace
from .errors import CosimError, InterruptedRun, SimulationError
from .fmi import _GET, _SET, C_TYPES, STATUS, FmuInstance, FmuModel, Variable
from .params import coerce, python_values
from .results import ResultWriter
from .ssp import ParameterValue

INTERPOLATIONS = ("hold", "linear")
_SNAP = 1e-9  # a time within 1e-9 h of a grid point (or of a table row) is on it
_CHUNK = 1024  # grid points whose table/array input values are computed at once
_NUMERIC = ("Real", "Integer", "Enumeration", "Boolean")

InputSpec = object  # float | int | bool | Callable[[float], float] | np.ndarray | tuple(times, values)
Inputs = Mapping[str, InputSpec] | str | Path | np.ndarray | Sequence


# ------------------------------------------------------------------------------------------------- tables


def read_table(path: str | Path) -> np.ndarray:
    """Read a CSV input table: a header row, a ``time`` column (any position), numbers or true/false.

    Returns a structured float64 array with ``time`` first. Raises :class:`CosimError` naming the file, line and
    column of the first bad cell.
    """
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except OSError as exc:
        raise CosimError(f"{path}: cannot read the input table ({exc.strerror})") from None
    if not rows:
        raise CosimError(f"{path}: empty input table (expected a header with a 'time' column)")
    header = [c.strip() for c in rows[0]]
    if "time" not in header:
        raise CosimError(f"{path}: no 'time' column in the header {header}")
    if len(set(header)) != len(header):
        raise CosimError(f"{path}: repeated column names in the header {header}")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise CosimError(f"{path}, line {i + 2}: {len(row)} values for {len(header)} columns")
        for j, cell in enumerate(row):
            data[i, j] = _cell(cell, path, i + 2, header[j])
    order = [header.index("time")] + [j for j, c in enumerate(header) if c != "time"]
    out = np.empty(len(data), dtype=[(header[j], np.float64) for j in order])
    for j in order:
        out[header[j]] = data[:, j]
    return out


def _cell(text: str, path: Path, line: int, column: str) -> float:
    s = text.strip().lower()
    if s in ("true", "false"):
        return 1.0 if s == "true" else 0.0
    try:
        return float(s)
    except ValueError:
        raise CosimError(f"{path}, line {line}, column '{column}': '{text}' is not a number") from None


def _check_table(times, values: Mapping[str, np.ndarray], label: str) -> tuple[np.ndarray, dict]:
    """Times finite and non-decreasing, values finite and as long as the times; return float arrays."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise CosimError(f"{label}: a table needs at least one row (a 1-D time column)")
    if not np.all(np.isfinite(t)):
        raise CosimError(f"{label}: non-finite table time at row {int(np.argmin(np.isfinite(t)))}")
    if np.any(np.diff(t) < 0):
        row = int(np.argmax(np.diff(t) < 0)) + 1
        raise CosimError(f"{label}: table times must not decrease (row {row}: {t[row]:g} s after {t[row - 1]:g} s)")
    out = {}
    for name, v in values.items():
        a = np.asarray(v, dtype=float)
        if a.shape != t.shape:
            raise CosimError(f"{label}: column '{name}' has {a.size} values for {len(t)} table times")
        if not np.all(np.isfinite(a)):
            row = int(np.argmin(np.isfinite(a)))
            raise CosimError(f"{label}: non-finite value {a[row]} in column '{name}' at t = {t[row]:g} s")
        out[name] = a
    return t, out


def table_values(times: np.ndarray, values: np.ndarray, t: np.ndarray, interpolation: str, tol: float) -> np.ndarray:
    """A table ``(times, values)`` evaluated at the (increasing) times ``t``; see the module docstring."""
    i = np.searchsorted(times, t + tol, side="right") - 1
    last = len(times) - 1
    held = values[np.clip(i, 0, last)]
    if interpolation == "hold" or last == 0:
        return held
    inside = (i >= 0) & (i < last)
    j = np.clip(i, 0, last - 1)
    width = times[j + 1] - times[j]  # > 0 wherever `inside` (a repeated time is never the row before t)
    with np.errstate(over="ignore"):  # a tiny width: the ratio overflows to inf, clipped to 1 (the next row)
        w = np.clip((t - times[j]) / np.where(width > 0.0, width, 1.0), 0.0, 1.0)
    # (1 - w) a + w b rather than a + w (b - a): b - a overflows for values of opposite sign near the float
    # range, and 0 * inf would make the row's own value NaN
    return np.where(inside, (1.0 - w) * values[j] + w * values[j + 1], held)


# ------------------------------------------------------------------------------------------------- inputs


@dataclass
class _Varying:
    """One time-varying input: a callable, or precomputed values (array or table) over the run's grid."""

    var: Variable
    func: Callable[[float], object] | None = None
    array: np.ndarray | None = None  # one value per grid point
    table: tuple[np.ndarray, np.ndarray] | None = None


class _InputPlan:
    """The inputs of one run, compiled against the FMU's variables and the grid ``anchor + (k0 + j) h``."""

    def __init__(self, runner: FmuRunner, inputs, n: int, h: float, interpolation: str):
        if interpolation not in INTERPOLATIONS:
            raise CosimError(f"interpolation '{interpolation}' must be one of {', '.join(INTERPOLATIONS)}")
        self.runner, self.n, self.tol, self.interpolation = runner, n, _SNAP * h, interpolation
        self.constants: list[tuple[Variable, object]] = []
        self.varying: list[_Varying] = []
        seen: set[str] = set()
        for name, spec in _input_items(inputs, runner.label):
            if name in seen:
                raise CosimError(f"{runner.label}: input '{name}' is given twice")
            seen.add(name)
            self._add(runner.input_variable(name), spec)
        self._groups = self._make_groups()

    def _add(self, var: Variable, spec) -> None:
        label = f"{self.runner.label}: input '{var.name}'"
        if callable(spec):
            self.varying.append(_Varying(var, func=spec))
        elif isinstance(spec, tuple) and len(spec) == 2:
            t, vals = _check_table(spec[0], {var.name: spec[1]}, label)
            self.varying.append(_Varying(var, table=(t, vals[var.name])))
        elif isinstance(spec, np.ndarray) and spec.ndim == 1 and spec.dtype.names is None:
            if len(spec) != self.n + 1:
                raise CosimError(
                    f"{label}: array of {len(spec)} values; the grid has {self.n + 1} points "
                    f"(t0 .. stop, {self.n} steps): give one value per grid time"
                )
            self.varying.append(_Varying(var, array=np.asarray(spec, dtype=float)))
        elif isinstance(spec, _TableColumn):
            self.varying.append(_Varying(var, table=(spec.times, spec.values)))
        else:
            self.constants.append((var, self.runner.typed(var, spec, "input")))
            return
        _check_discrete(self.varying[-1], label)

    def _make_groups(self) -> list[tuple]:
        """Per FMI type: (type, positions in self.varying, vr array, value buffer, numpy view of it)."""
        groups = []
        for type_ in _NUMERIC:
            pos = [i for i, v in enumerate(self.varying) if v.var.type == type_]
            if pos:
                vr = (ctypes.c_uint * len(pos))(*[self.varying[i].var.vr for i in pos])
                buf = (C_TYPES[type_] * len(pos))()
                groups.append((type_, pos, vr, buf, np.ctypeslib.as_array(buf)))
        return groups

    def start_values(self, t0: float) -> list[tuple[Variable, object]]:
        """Every input's value at ``t0`` (set in initialization mode)."""
        out = list(self.constants)
        t = np.array([t0])
        for v in self.varying:
            x = v.func(t0) if v.func is not None else self._block_of(v, 0, 1, t)[0]
            out.append((v.var, _as_type(x, v.var)))
        return out

    def _block_of(self, v: _Varying, j0: int, j1: int, times: np.ndarray) -> np.ndarray:
        if v.array is not None:
            return v.array[j0:j1]
        interpolation = self.interpolation if v.var.type == "Real" else "hold"
        return table_values(v.table[0], v.table[1], times, interpolation, self.tol)

    def load(self, j0: int, j1: int, times: list[float]) -> None:
        """Precompute the array and table inputs for grid points ``j0 .. j1-1``."""
        t = np.array(times)
        self._block = {i: self._block_of(v, j0, j1, t) for i, v in enumerate(self.varying) if v.func is None}

    def apply(self, i: int, t: float) -> None:
        """Set every varying input to its value at point ``i`` of the loaded block (time ``t``): one call per type."""
        runner = self.runner
        for type_, pos, vr, buf, _ in self._groups:
            for slot, p in enumerate(pos):
                v = self.varying[p]
                x = v.func(t) if v.func is not None else self._block[p][i]
                buf[slot] = x if type_ == "Real" else int(round(float(x)))
            st = runner._raw[_SET[type_]](runner._component, vr, len(pos), buf)
            if st > 1:
                runner._check(_SET[type_], st, t)


@dataclass(frozen=True)
class _TableColumn:
    times: np.ndarray
    values: np.ndarray


def _input_items(inputs, label: str) -> Iterable[tuple[str, object]]:
    """(name, spec) pairs from a mapping, a table (CSV path or structured array) or a list of those."""
    if inputs is None:
        return []
    if isinstance(inputs, Mapping):
        return list(inputs.items())
    if isinstance(inputs, (str, Path)) or (isinstance(inputs, np.ndarray) and inputs.dtype.names):
        return _table_items(inputs, label)
    if isinstance(inputs, Sequence):
        return [item for part in inputs for item in _input_items(part, label)]
    raise CosimError(
        f"{label}: inputs must be a mapping name -> value/function/array/(times, values), a CSV path, a "
        f"structured array with a 'time' field, or a list of those; got {type(inputs).__name__}"
    )


def _table_items(table, label: str) -> list[tuple[str, _TableColumn]]:
    if isinstance(table, (str, Path)):
        where = str(table)
        table = read_table(table)
    else:
        where = f"{label}: input table"
    if "time" not in table.dtype.names:
        raise CosimError(f"{where}: no 'time' field in the table (fields: {', '.join(table.dtype.names)})")
    columns = {n: table[n] for n in table.dtype.names if n != "time"}
    t, checked = _check_table(table["time"], columns, where)
    return [(name, _TableColumn(t, v)) for name, v in checked.items()]


def _check_discrete(v: _Varying, label: str) -> None:
    """Table and array values for an Integer input must be integers, for a Boolean one 0 or 1."""
    values = v.array if v.array is not None else v.table[1] if v.table is not None else None
    if values is None or v.var.type == "Real":
        return
    bad = values != np.round(values) if v.var.type != "Boolean" else (values != 0.0) & (values != 1.0)
    if np.any(bad):
        x = values[int(np.argmax(bad))]
        raise CosimError(f"{label}: {x:g} is not a valid {v.var.type} value (row {int(np.argmax(bad))})")


def _as_type(x, var: Variable):
    if var.type == "Real":
        return float(x)
    if var.type == "Boolean":
        return bool(round(float(x)))
    return int(round(float(x)))


# ---------------------------------------------------------------------------------------------- recording


class _Recorder:
    """Reads the recorded variables (one fmi2Get* per type) into one row per grid time."""

    def __init__(self, runner: FmuRunner, patterns: Sequence[str] | None):
        self.runner = runner
        self.variables = runner.select(patterns)
        self.names = [v.name for v in self.variables]
        self.types = [v.type for v in self.variables]
        self.row = np.zeros(1 + len(self.variables))
        self.groups = []
        for type_ in _NUMERIC:
            cols = [i for i, v in enumerate(self.variables) if v.type == type_]
            if cols:
                vr = (ctypes.c_uint * len(cols))(*[self.variables[i].vr for i in cols])
                buf = (C_TYPES[type_] * len(cols))()
                self.groups.append((type_, np.array(cols) + 1, vr, buf, np.ctypeslib.as_array(buf)))

    def record(self, t: float, writer: ResultWriter) -> None:
        runner, row = self.runner, self.row
        row[0] = t
        for type_, cols, vr, buf, view in self.groups:
            st = runner._raw[_GET[type_]](runner._component, vr, len(cols), buf)
            if st > 1:
                runner._check(_GET[type_], st, t)
            row[cols] = view
            if type_ == "Real" and runner.check_finite:
                s = sum(buf)
                if s - s:  # NaN or Inf somewhere (inf - inf is NaN): name the first
                    self._raise_non_finite(cols, view, t)
        writer.append(row)

    def _raise_non_finite(self, cols, view, t: float) -> None:
        for c, x in zip(cols, view.tolist(), strict=True):
            if not math.isfinite(x):
                status = f"{x!r}".replace("nan", "NaN").replace("inf", "Inf")
                raise SimulationError(
                    self.runner.name,
                    "fmi2GetReal",
                    t,
                    self.runner.instance.last_message,
                    status=status,
                    variable=self.names[c - 1],
                )


# ------------------------------------------------------------------------------------------ clock, state


class _Clock:
    """Simulation time ``anchor + k h`` on an integer counter (see the module docstring)."""

    def __init__(self, origin: float):
        self.origin = self.anchor = origin
        self.h: float | None = None
        self.k = 0

    @property
    def time(self) -> float:
        return self.anchor if self.h is None else self.anchor + self.k * self.h

    def use(self, h: float) -> None:
        """Continue with step ``h``: stay on the grid ``origin + k h`` if the current time is on it."""
        if h == self.h:
            return
        t = self.time
        m = round((t - self.origin) / h)
        if abs(self.origin + m * h - t) <= _SNAP * h:
            self.anchor, self.k = self.origin, m
        else:
            self.anchor, self.k = t, 0
        self.h = h

    def snapshot(self) -> tuple:
        return (self.origin, self.anchor, self.h, self.k)

    def restore(self, snap: tuple) -> None:
        self.origin, self.anchor, self.h, self.k = snap


class FmuState:
    """A saved FMU state (fmi2GetFMUstate or fmi2DeSerializeFMUstate) and the harness time it belongs to.

    ``time`` is None for a deserialized state: give ``set_state(state, time=...)``.
    """

    def __init__(self, pointer: fmi2FMUstate, clock: tuple | None):
        self.pointer = pointer
        self.clock = clock
        self.freed = False

    @property
    def time(self) -> float | None:
        if self.clock is None:
            return None
        _, anchor, h, k = self.clock
        return anchor if h is None else anchor + k * h


class _LoggingInstance(FmuInstance):
    """An :class:`FmuInstance` that also keeps every FMU message (status, text) for the test's report."""

    def __init__(self, model: FmuModel, name: str, log: list[tuple[int, str]]):
        self.log = log
        super().__init__(model, name)

    def _on_log(self, status: int, message: bytes | None) -> None:
        super()._on_log(status, message)
        self.log.append((status, " ".join(message.decode("utf-8", "replace").split()) if message else ""))


# ------------------------------------------------------------------------------------------------- runner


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
    ):
        self.path = Path(path)
        self.label = self.path.name
        self.name = name or self.path.stem
        self.check_finite = check_finite
        self.instance: _LoggingInstance | None = None
        self._workspace: Workspace | None = None
        self._log: list[tuple[int, str]] = []
        self._states: list[FmuState] = []
        self._clock = _Clock(0.0)
        self._ready = False  # in step mode: initialized, or a state was set
        self._failure: str | None = None  # status of the last failed call ("discard", "error", "fatal", ...)
        self.info: RunSummary | None = None
        self.model = FmuModel(self.path, self.label, limits)  # no temporary folder for a file that is no FMU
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
        self.instance = _LoggingInstance(self.model, self.name, self._log)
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
        var = self.variable(name)
        if var.causality != "input":
            raise CosimError(f"{self.label}: '{name}' is not an input (causality '{var.causality}'){_roles_hint(self)}")
        if var.type not in _NUMERIC:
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
        candidates = [v for v in self.model.variables.values() if v.type in _NUMERIC]
        if patterns is None:
            chosen = [v for v in candidates if v.causality == "output"]
        else:
            chosen, seen = [], set()
            for pat in [patterns] if isinstance(patterns, str) else patterns:
                hits = [v for v in candidates if v.name == pat] or [
                    v for v in candidates if fnmatch.fnmatchcase(v.name, pat)
                ]
                if not hits:
                    raise CosimError(
                        f"{self.label}: '{pat}' matches no numeric variable{_did_you_mean(pat, self.variables)}"
                    )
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
        self._clock = _Clock(start)
        self._ready = True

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
        interpolation: str = "hold",
        output: str | Path | None = None,
        keep: bool = True,
        progress: Callable[[int, int], None] | None = None,
        handle_signals: bool = False,
    ) -> np.ndarray | None:
        """Initialize at ``start_time`` and run to ``stop_time``; return the rows (see :meth:`run`)."""
        from .master import make_grid

        h = self._step_size(step, new_run=True)
        grid = make_grid(float(start_time), float(stop_time), h, None)
        plan = _InputPlan(self, inputs, grid.n_steps, h, interpolation)
        recorder = _Recorder(self, outputs)
        self._start(grid.t0, grid.stop, self._merged(params), plan.start_values(grid.t0))
        self._clock.use(h)
        return self._execute(plan, recorder, grid.n_steps, h, output, keep, progress, handle_signals)

    def run(
        self,
        stop_time: float,
        step: float | None = None,
        *,
        inputs: Inputs | None = None,
        outputs: Sequence[str] | None = None,
        interpolation: str = "hold",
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
        from .master import make_grid

        self._require_ready("run")
        h = self._step_size(step)
        self._clock.use(h)
        grid = make_grid(self._clock.time, float(stop_time), h, None)
        plan = _InputPlan(self, inputs, grid.n_steps, h, interpolation)
        recorder = _Recorder(self, outputs)
        return self._execute(plan, recorder, grid.n_steps, h, output, keep, progress, handle_signals)

    def _execute(self, plan, recorder, n, h, output, keep, progress, handle_signals) -> np.ndarray | None:
        from .master import _SignalGuard

        writer = ResultWriter(recorder.names, recorder.types, n + 1 if keep else 0, output, keep)
        self.info = RunSummary(n, h, self._clock.time, self._clock.anchor + (self._clock.k + n) * h, output)
        wall0 = _time.perf_counter()
        with _SignalGuard(handle_signals) as guard:
            try:
                self._loop(plan, recorder, writer, n, h, progress, guard)
            except SimulationError as exc:
                exc.results = writer.array()  # the rows before the failure (also on disk)
                raise
            finally:
                writer.close()
                self.info.rows, self.info.wall_time = writer.n, _time.perf_counter() - wall0
        return writer.array()

    def _loop(self, plan: _InputPlan, recorder: _Recorder, writer, n: int, h: float, progress, guard) -> None:
        do_step, comp = self._raw["fmi2DoStep"], self._component
        anchor, k0 = self._clock.anchor, self._clock.k
        p_every = max(1, n // 200)
        for j0 in range(0, n + 1, _CHUNK):
            j1 = min(n + 1, j0 + _CHUNK)
            times = (anchor + (k0 + np.arange(j0, j1)) * h).tolist()  # same doubles as anchor + k * h
            plan.load(j0, j1, times)
            for i, t in enumerate(times):
                plan.apply(i, t)
                recorder.record(t, writer)
                j = j0 + i
                if j == n:
                    break
                st = do_step(comp, t, h, 0)
                if st > 1:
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
        if not self.model.md.coSimulation.canGetAndSetFMUstate:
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


@dataclass
class RunSummary:
    """What the last run did (the CLI's summary line)."""

    n_steps: int
    step: float
    start_time: float
    stop_time: float
    output: Path | None
    steps: int = 0
    rows: int = 0
    wall_time: float = 0.0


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
    interpolation: str = "hold",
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


# -------------------------------------------------------------------------------------- cosim simulate

SIMULATE_EXAMPLE = """examples:
  cosim simulate IfntsmController.fmu --param law=0 --param use_eso=false --input theta=0.1 \\
      --stop-time 5 --step 0.001 --output controller.csv --variables 'M_cmd' 's_*'
  cosim simulate BwbAircraft.fmu --input commands.csv --interpolation linear --stop-time 10

--input takes a CSV file (a header with a 'time' column and one column per FMU input) or NAME=VALUE (a
constant); inputs not given keep their start values. Rows: t0 and every step; an output with direct
feedthrough shows its value for the inputs at that time. Exit codes: 0 ok, 1 error, 2 usage.
"""


def register_simulate(sub, common) -> None:
    """Add ``cosim simulate`` to the ``cosim`` parser (``sub``: its subparsers; ``common``: shared options)."""
    from .cli import _number, add_subcommand

    p = add_subcommand(
        sub,
        "simulate",
        common,
        cmd_simulate,
        "simulate one FMU on its own",
        "Run one FMI 2.0 co-simulation FMU with parameters and inputs from the command line or a CSV table; "
        "results are written as the run goes.",
        SIMULATE_EXAMPLE,
    )
    p.add_argument("fmu", type=Path, help="the .fmu file")
    p.add_argument("--input", "-i", action="append", default=[], metavar="CSV|NAME=VALUE",
                   help="input table (CSV with a 'time' column) or a constant input; repeatable")  # fmt: skip
    p.add_argument("--interpolation", choices=INTERPOLATIONS, default="hold",
                   help="between table rows: hold the last row (default) or interpolate linearly")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter before initialization (repeatable)")  # fmt: skip
    p.add_argument("--start-time", type=_number, metavar="S", help="default: DefaultExperiment or 0")
    p.add_argument("--stop-time", type=_number, metavar="S", help="default: DefaultExperiment or 1")
    p.add_argument("--step", type=_number, metavar="S", help="default: DefaultExperiment stepSize or 0.001")
    p.add_argument("--output", "-o", type=Path, metavar="CSV", help="results file (default: <fmu name>.csv)")
    p.add_argument("--variables", nargs="+", action="append", default=[], metavar="PATTERN",
                   help="names or glob patterns of the variables to record (default: every output)")  # fmt: skip


def _assignments(texts: Sequence[str], option: str) -> dict[str, str]:
    out = {}
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep or not name.strip():
            raise CosimError(f"{option} '{text}': expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _cli_inputs(texts: Sequence[str]) -> list:
    """``--input`` values: existing files are CSV tables, ``NAME=VALUE`` constants."""
    tables, constants = [], []
    for text in texts:
        if Path(text).is_file():
            tables.append(Path(text))
        elif "=" in text:
            constants.append(text)
        else:
            raise CosimError(f"--input '{text}': no such file; give a CSV table or NAME=VALUE")
    return [*tables, _assignments(constants, "--input")]


def cmd_simulate(args) -> int:
    """``cosim simulate``: one run, CSV streamed, one summary line."""
    output = args.output or Path(args.fmu.stem + ".csv")
    variables = [v for group in args.variables for v in group] or None
    with FmuRunner(args.fmu, _assignments(args.param, "--param")) as fmu:
        start, stop, h = experiment_defaults(fmu, args.start_time, args.stop_time, args.step)
        try:
            fmu.simulate(
                stop, h, start_time=start, inputs=_cli_inputs(args.input), interpolation=args.interpolation,
                outputs=variables, output=output, keep=False, handle_signals=True,
            )  # fmt: skip
        except (InterruptedRun, SimulationError) as exc:
            if fmu.info is not None:
                exc.results_path = output  # the CLI says where the rows up to the failure are
            raise
        info = fmu.info
    if not args.quiet:
        wall = info.wall_time
        rtf = f"{(info.stop_time - info.start_time) / wall:.3g}" if wall > 0 else "inf"
        print(
            f"ok: {info.steps} steps of {info.step:g} s, {info.stop_time - info.start_time:g} s simulated in "
            f"{wall:.3g} s wall (real-time factor {rtf}); {info.rows} rows in {output}"
        )
    return 0
