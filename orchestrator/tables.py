"""Input tables and the inputs of one single-FMU run, compiled against the FMU's variables.

Inputs (of :class:`~orchestrator.runner.FmuRunner`): a constant; a callable ``f(t)`` (called once per grid time,
in order); a 1-D array with one value per grid time ``t_0 .. t_n``; a table, ``(times, values)`` for one input, or a
structured array / CSV file with a ``time`` column and one column per input. A column may also name a tunable
parameter (set with ``fmi2Set*`` between steps; a fixed parameter is refused).

Between table rows (``interpolation``; FMI 2.0: a continuous input varies between communication points, a discrete
one and a parameter change only at events), the default ``"auto"`` treats each column by its variable: a continuous
Real input is interpolated linearly; a discrete Real,
an Integer, Enumeration or Boolean input and a tunable parameter are held (piecewise constant: the value of the
last row whose time is <= t, a row within 1e-9 h of t counting as reached). A repeated time is an event: the later
row wins from that time on. ``"hold"`` holds every column, ``"linear"`` interpolates every Real column (discrete
Reals too); Integer, Enumeration and Boolean columns always hold. Before the first row a table gives its first
value, after the last row its last value.
"""

from __future__ import annotations

import csv
import ctypes
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from .errors import CosimError
from .fmi import C_TYPES, FMI_SET, FmuInstance, Variable

INTERPOLATIONS = ("auto", "hold", "linear")
SNAP = 1e-9  # a time within 1e-9 h of a grid point (or of a table row) is on it
NUMERIC_TYPES = ("Real", "Integer", "Enumeration", "Boolean")  # the FMI types a run can drive and record

InputSpec = object  # float | int | bool | Callable[[float], float] | np.ndarray | tuple(times, values)
Inputs = Mapping[str, InputSpec] | str | Path | np.ndarray | Sequence
StatusCheck = Callable[[str, int, float], None]  # check(call, status, t): raise when the status is above warning


class InputTarget(Protocol):
    """What an :class:`InputPlan` needs of the FMU it drives (:class:`~orchestrator.runner.FmuRunner` has it)."""

    label: str

    def input_variable(self, name: str) -> Variable: ...

    def typed(self, var: Variable, value, role: str): ...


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


class InputPlan:
    """The inputs of one run, compiled against the FMU's variables and the grid ``anchor + (k0 + j) h``.

    Parameters
    ----------
    runner : InputTarget
        The FMU (names are looked up and constants typed through it).
    inputs : mapping, str, Path, structured array or sequence of those
        See the module docstring; None for no inputs.
    n : int
        Steps of the run: array inputs need ``n + 1`` values (one per grid time).
    h : float
        Step [s]; a table row within ``SNAP * h`` of a grid time counts as reached.
    interpolation : str
        One of :data:`INTERPOLATIONS`, for Real inputs given by tables.
    """

    def __init__(self, runner: InputTarget, inputs, n: int, h: float, interpolation: str):
        if interpolation not in INTERPOLATIONS:
            raise CosimError(f"interpolation '{interpolation}' must be one of {', '.join(INTERPOLATIONS)}")
        self.runner, self.n, self.tol, self.interpolation = runner, n, SNAP * h, interpolation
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
        for type_ in NUMERIC_TYPES:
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
        return table_values(v.table[0], v.table[1], times, self.column_interpolation(v.var), self.tol)

    def column_interpolation(self, var: Variable) -> str:
        """``"linear"`` or ``"hold"`` for a table column driving ``var`` (see the module docstring)."""
        if var.type != "Real" or self.interpolation == "hold":
            return "hold"
        if self.interpolation == "linear":
            return "linear"
        continuous = var.causality == "input" and var.variability == "continuous"
        return "linear" if continuous else "hold"

    def load(self, j0: int, j1: int, times: list[float]) -> None:
        """Precompute the array and table inputs for grid points ``j0 .. j1-1``."""
        t = np.array(times)
        self._block = {i: self._block_of(v, j0, j1, t) for i, v in enumerate(self.varying) if v.func is None}

    def bind(self, instance: FmuInstance, check: StatusCheck) -> None:
        """Drive ``instance`` (the runner's current one) from now on; ``check`` handles a failed fmi2Set* status."""
        self._raw, self._component, self._check = instance.raw, instance.fmu.component, check

    def apply(self, i: int, t: float) -> None:
        """Set every varying input to its value at point ``i`` of the loaded block (time ``t``): one call per type.

        Call :meth:`bind` first (the instance may be a new one after an fmi2Fatal, so it is not fixed at creation).
        """
        for type_, pos, vr, buf, _ in self._groups:
            for slot, p in enumerate(pos):
                v = self.varying[p]
                x = v.func(t) if v.func is not None else self._block[p][i]
                buf[slot] = x if type_ == "Real" else int(round(float(x)))
            st = self._raw[FMI_SET[type_]](self._component, vr, len(pos), buf)
            if st > 1:
                self._check(FMI_SET[type_], st, t)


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
