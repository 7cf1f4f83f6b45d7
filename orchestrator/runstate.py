"""What a single-FMU run keeps besides the FMU: its clock, saved states, the recorder of rows, the FMU's messages.

Helpers of :class:`~orchestrator.runner.FmuRunner`, each with one job; none calls the runner back.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from .errors import SimulationError
from .fmi import C_TYPES, FMI_GET, FmuInstance, FmuModel, Variable
from .results import ResultWriter
from .tables import NUMERIC_TYPES, SNAP, StatusCheck


class RecordSource(Protocol):
    """What a :class:`Recorder` needs of the FMU it reads (:class:`~orchestrator.runner.FmuRunner` has it)."""

    name: str
    check_finite: bool

    def select(self, patterns: Sequence[str] | None) -> list[Variable]: ...


class Recorder:
    """Reads the recorded variables (one fmi2Get* per type) into one row per grid time."""

    def __init__(self, runner: RecordSource, patterns: Sequence[str] | None):
        self.runner = runner
        self.variables = runner.select(patterns)
        self.names = [v.name for v in self.variables]
        self.types = [v.type for v in self.variables]
        self.row = np.zeros(1 + len(self.variables))
        self.groups = []
        for type_ in NUMERIC_TYPES:
            cols = [i for i, v in enumerate(self.variables) if v.type == type_]
            if cols:
                vr = (ctypes.c_uint * len(cols))(*[self.variables[i].vr for i in cols])
                buf = (C_TYPES[type_] * len(cols))()
                self.groups.append((type_, np.array(cols) + 1, vr, buf, np.ctypeslib.as_array(buf)))
        strings = [v.vr for v in self.variables if v.type == "String"]
        self.strings = (
            ((ctypes.c_uint * len(strings))(*strings), (ctypes.c_char_p * len(strings))()) if strings else None
        )

    def bind(self, instance: FmuInstance, check: StatusCheck) -> None:
        """Read ``instance`` (the runner's current one) from now on; ``check`` handles a failed fmi2Get* status."""
        self._instance, self._check = instance, check
        self._raw, self._component = instance.raw, instance.fmu.component

    def record(self, t: float, writer: ResultWriter) -> None:
        """Read the recorded variables at time ``t`` [s] and append them as one row (call :meth:`bind` first)."""
        runner, row = self.runner, self.row
        row[0] = t
        for type_, cols, vr, buf, view in self.groups:
            st = self._raw[FMI_GET[type_]](self._component, vr, len(cols), buf)
            if st > 1:
                self._check(FMI_GET[type_], st, t)
            row[cols] = view
            if type_ == "Real" and runner.check_finite:
                s = sum(buf)
                if s - s:  # NaN or Inf somewhere (inf - inf is NaN): name the first
                    self._raise_non_finite(cols, view, t)
        if self.strings is None:
            writer.append(row)
            return
        vr, buf = self.strings
        st = self._raw["fmi2GetString"](self._component, vr, len(buf), buf)
        if st > 1:
            self._check("fmi2GetString", st, t)
        writer.append(row, [(b or b"").decode("utf-8", "replace") for b in buf])

    def _raise_non_finite(self, cols, view, t: float) -> None:
        for c, x in zip(cols, view.tolist(), strict=True):
            if not math.isfinite(x):
                status = f"{x!r}".replace("nan", "NaN").replace("inf", "Inf")
                raise SimulationError(
                    self.runner.name,
                    "fmi2GetReal",
                    t,
                    self._instance.last_message,
                    status=status,
                    variable=self.names[c - 1],
                )


# ------------------------------------------------------------------------------------------ clock, state


class Clock:
    """Simulation time ``anchor + k h`` on an integer counter (the grid rules: :mod:`orchestrator.runner`)."""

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
        if abs(self.origin + m * h - t) <= SNAP * h:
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


class LoggingInstance(FmuInstance):
    """An :class:`FmuInstance` that also keeps every FMU message (status, text) for the test's report."""

    def __init__(self, model: FmuModel, name: str, log: list[tuple[int, str]]):
        self.log = log
        super().__init__(model, name)

    def on_log(self, status: int, message: bytes | None) -> None:
        super().on_log(status, message)
        self.log.append((status, " ".join(message.decode("utf-8", "replace").split()) if message else ""))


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
