"""Whole-simulation checkpoints: run the common prefix of many runs once, start each run from it.

A :class:`Checkpoint` is everything a :class:`~orchestrator.master.Simulation` carries across step ``k`` of its
grid ``t_k = t0 + k h``: every instance's FMU state (``fmi2GetFMUstate`` then ``fmi2SerializeFMUstate``, as bytes,
so a checkpoint travels to other processes), the values the master read at ``t_k`` (the buffers every input is
set from: there is no other input history, inputs are held over a step), the step counter and the result rows
recorded up to ``t_k``. A run started from it (``Simulation.run(checkpoint=cp)``) restores the states, copies the
rows into its own result, sets the parameters in which it differs from the checkpoint's run and steps on from
``k``: its result (array and CSV) is bit-identical to the run from ``t0``, when those parameters act only later.

Which parameters may differ, checked at every start from a checkpoint (one line naming the parameter otherwise):

* only ``variability="tunable"`` ones (FMI allows setting no other after initialization);
* unless the checkpoint was declared by the user (:attr:`Checkpoint.trusted`), only parameters whose FMU
  declares the time they act from (:func:`declared_acts_from`), and that time must lie after the checkpoint:
  ``t_k + 1e-9 max(1, |T|) < T`` (the rounding margin of ``t0 + k h``). A declared parameter is held to its
  time in a trusted checkpoint too.

The declaration is a vendor annotation of the FMU's modelDescription (FMI 2.0 ``<VendorAnnotations><Tool
name="ifntsm-cosim.checkpoint">``, FMI 3.0 ``<Annotations><Annotation type="ifntsm-cosim.checkpoint">``)::

    <Checkpoint><ActsFrom parameter="t_switch" variables="gain offset"/></Checkpoint>

"the FMU's outputs and state at communication points t < T do not depend on ``gain`` and ``offset``, where T is
the value of the parameter ``t_switch`` [s]". This module knows nothing else of any model.

Instances in a process of their own (``isolate``) and Model Exchange FMUs (their integrator state is the
master's) are refused, as are FMUs without ``canGetAndSetFMUstate`` and ``canSerializeFMUstate``.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from . import archive, xmlsafe
from .errors import CosimError, SspError
from .modelexchange import ModelExchangeInstance
from .stepping import GRID_RTOL, Grid

TOOL = "ifntsm-cosim.checkpoint"  # the vendor annotation's tool name (FMI 3.0: the annotation type)


def _margin(t: float) -> float:
    """How much earlier than ``t`` [s] a grid time must be to count as before it (rounding of t0 + k h)."""
    return GRID_RTOL * max(1.0, abs(t))


def is_before(t: float, when: float) -> bool:
    """Is the grid time ``t`` [s] before ``when`` [s], by more than the rounding margin of ``t0 + k h``?"""
    return t + _margin(when) < when


def last_step_before(grid: Grid, when: float) -> int:
    """The largest step counter k < n_steps whose grid time is before ``when`` [s] (:func:`is_before`); -1: none."""
    k = min(grid.n_steps - 1, math.floor((when - grid.t0) / grid.h))
    while k >= 0 and not is_before(grid.t0 + k * grid.h, when):
        k -= 1
    return k


# ------------------------------------------------------------------------------------------ declarations


def declared_acts_from(system) -> dict[str, str]:
    """``"comp.var" -> "comp.param"``: the parameters each FMU declares to act only from the time held by
    ``param`` (the annotation of the module docstring), for every component of ``system``.

    Raises :class:`~orchestrator.errors.SspError` for a declaration naming an unknown variable or a time
    parameter that is not a Real parameter.
    """
    out: dict[str, str] = {}
    for comp in system.components:
        fmu = comp.fmu
        data = archive.read_member(fmu.path, "modelDescription.xml", fmu.label, fmu.limits)
        root = xmlsafe.parse_xml(data, f"{fmu.label}:modelDescription.xml")
        holders = [t for t in root.findall("VendorAnnotations/Tool") if t.get("name") == TOOL]
        holders += [a for a in root.findall("Annotations/Annotation") if a.get("type") == TOOL]
        for node in (n for h in holders for n in h.iter("ActsFrom")):
            param, names = node.get("parameter", ""), node.get("variables", "").split()
            var = fmu.variables.get(param)
            if var is None or var.causality != "parameter" or var.type != "Real":
                raise SspError(f"{fmu.label}: checkpoint annotation: '{param}' is not a Real parameter of the FMU")
            for name in names:
                if name not in fmu.variables:
                    raise SspError(f"{fmu.label}: checkpoint annotation names no variable '{name}'")
                out[f"{comp.name}.{name}"] = f"{comp.name}.{param}"
    return out


def check_supported(system, instances: Mapping | None = None) -> None:
    """Raise :class:`CosimError` naming the first component whose state cannot be saved and restored."""
    for comp in system.components:
        inst = instances.get(comp.name) if instances else None
        part = comp.fmu.md.coSimulation
        if comp.fmu.interface != "CoSimulation" or isinstance(inst, ModelExchangeInstance):
            why = "is a Model Exchange FMU (its integrator state is the master's)"
        elif inst is not None and inst.raw is None:
            why = "runs in a process of its own (isolate)"
        elif part is None or not (part.canGetAndSetFMUstate and part.canSerializeFMUstate):
            why = "does not declare canGetAndSetFMUstate and canSerializeFMUstate"
        else:
            continue
        raise CosimError(f"checkpoint: component '{comp.name}' ({comp.fmu.label}) {why}; run without a checkpoint")


# ------------------------------------------------------------------------------------------ the data


@dataclass
class Checkpoint:
    """The state of a whole Simulation after step :attr:`k` (plain data: pickles, travels to workers).

    Attributes
    ----------
    k : int
        Steps done; the run continues with step ``k`` from ``time = t0 + k h`` [s].
    grid : tuple
        ``(t0, h, n_steps, every, stop, last_h)`` of the run (a run from the checkpoint must have the same).
    algorithm, order : str, tuple of str
    columns, types : tuple of str
        The result columns (``time`` first) and their FMI types.
    rows : ndarray, shape (rows, columns)
        The result rows up to ``time``, as the recorder wrote them (String columns hold 0, texts in ``texts``).
    rvals, ivals : ndarray
        The values read from the FMUs at ``time`` (:class:`~orchestrator.plan.Plan` buffers).
    states : dict
        Component -> serialized FMU state (bytes).
    values : dict
        ``"comp.var"`` -> value of every parameter the checkpoint's run set.
    acts_from : dict
        The FMUs' declarations (:func:`declared_acts_from`) at saving time.
    trusted : bool
        The user declared the time (the declarations are then only enforced where they exist).
    """

    k: int
    time: float
    grid: tuple
    algorithm: str
    order: tuple[str, ...]
    columns: tuple[str, ...]
    types: tuple[str, ...]
    rows: np.ndarray
    texts: list | None
    rvals: np.ndarray
    ivals: np.ndarray
    strings: dict[str, list[str]]
    states: dict[str, bytes]
    guids: dict[str, str]
    values: dict[str, object]
    acts_from: dict[str, str]
    init_passes: int = 0
    trusted: bool = False

    @property
    def nbytes(self) -> int:
        """Size of the checkpoint's arrays and FMU states [bytes]."""
        return int(self.rows.nbytes + self.rvals.nbytes + sum(len(b) for b in self.states.values()))


@dataclass
class SaveAt:
    """Ask :meth:`Simulation.run <orchestrator.master.Simulation.run>` to stop at the last grid time <= ``time``
    [s] and keep the whole state in :attr:`saved` (``trusted``: see :attr:`Checkpoint.trusted`)."""

    time: float
    trusted: bool = False
    saved: Checkpoint | None = field(default=None, repr=False)

    def step(self, grid: Grid) -> int:
        """The step counter k of the checkpoint on ``grid``; CosimError when it is not inside the run."""
        t = float(self.time)
        k = math.floor((t - grid.t0) / grid.h + GRID_RTOL * max(1.0, abs(t - grid.t0) / grid.h))
        if not (math.isfinite(t) and 1 <= k < grid.n_steps):
            raise CosimError(
                f"checkpoint time {self.time!r} s must be at least one step after the start ({grid.t0:g} s) and "
                f"before the stop time ({grid.stop:g} s)"
            )
        return k


class _Runs(Protocol):
    def run(self, options=None, *, params=None, parameter_sets=(), checkpoint=None, **overrides): ...


def save_checkpoint(sim: _Runs, time: float, *, params=None, trusted: bool = False, **overrides) -> Checkpoint:
    """Run ``sim`` from its start to the last grid time <= ``time`` [s] and return the :class:`Checkpoint`.

    ``params`` and ``overrides`` as for ``Simulation.run``; a run from the checkpoint must have the same grid,
    algorithm and recorded variables. The instances stay in step mode: the next checkpointed run of ``sim``
    restores its state into them instead of initializing.
    """
    request = SaveAt(time, trusted)
    sim.run(params=params, checkpoint=request, **{**overrides, "output": None, "keep_array": True})
    return request.saved


# ------------------------------------------------------------------------------------------ master hooks


@dataclass(frozen=True)
class RunContext:
    """What the master's hooks below see of one run (its system, instances, buffers, grid, parameters, writer)."""

    system: object
    instances: dict
    plan: object
    grid: Grid
    assignments: Mapping
    writer: object
    info: object


def begin(request, ctx: RunContext, warm: bool, initialize: Callable[[], None]) -> tuple[int, int]:
    """Called by the master before the steps: initialize, or restore a checkpoint; the steps ``(first, end)``.

    ``request``: None, a :class:`SaveAt` or a :class:`Checkpoint`. ``warm``: the instances are in step mode after a
    checkpointed run, so a state is set into them without initializing.
    """
    system, instances, plan, grid, writer, info = ctx.system, ctx.instances, ctx.plan, ctx.grid, ctx.writer, ctx.info
    if request is None:
        initialize()
        return 0, grid.n_steps
    check_supported(system, instances)
    if isinstance(request, SaveAt):
        k = request.step(grid)
        initialize()
        return 0, k
    cp: Checkpoint = request
    _check_same_run(cp, system, grid, writer, info, plan)
    changes = _changes(cp, system, ctx.assignments)
    if not warm:
        initialize()
    for name, data in cp.states.items():
        _restore_state(instances[name], data, cp.time)
    plan.rvals[:], plan.ivals[:] = cp.rvals, cp.ivals
    for name, texts in cp.strings.items():
        plan.units[name].strings.texts[:] = texts
    for j, row in enumerate(cp.rows):
        writer.append(row, cp.texts[j] if cp.texts is not None else ())
    info.steps, info.init_passes = cp.k, cp.init_passes
    for a in changes:
        instances[a.component].set_values(a.variable.type, [a.variable.vr], [a.value], cp.time)
    return cp.k, grid.n_steps


def end(request, ctx: RunContext) -> None:
    """Called by the master after the steps: a :class:`SaveAt` request gets its :class:`Checkpoint`."""
    if not isinstance(request, SaveAt):
        return
    system, instances, plan, grid, writer, info = ctx.system, ctx.instances, ctx.plan, ctx.grid, ctx.writer, ctx.info
    k = request.step(grid)
    if info.ended_by is not None:
        raise CosimError(f"checkpoint: {info.ended_text()}, before the checkpoint at {grid.time(k):g} s")
    t = grid.time(k)
    values = {f"{c}.{v}": a.value for (c, v), a in ctx.assignments.items()}
    data = writer.array()
    rows = np.zeros((len(data), len(writer.columns)))
    for i, (c, type_) in enumerate(zip(writer.columns, writer.types, strict=True)):
        if type_ != "String":
            rows[:, i] = data[c]
    str_cols = [c for c, type_ in zip(writer.columns, writer.types, strict=True) if type_ == "String"]
    texts = list(zip(*(data[c] for c in str_cols), strict=True)) if str_cols else None
    request.saved = Checkpoint(
        k=k,
        time=t,
        grid=_grid_key(grid),
        algorithm=info.algorithm,
        order=tuple(info.order),
        columns=tuple(writer.columns),
        types=tuple(writer.types),
        rows=rows,
        texts=texts,
        rvals=plan.rvals.copy(),
        ivals=plan.ivals.copy(),
        strings={n: list(u.strings.texts) for n, u in plan.units.items() if u.strings is not None},
        states={c.name: _save_state(instances[c.name], t) for c in system.components},
        guids={c.name: c.fmu.guid for c in system.components},
        values=values,
        acts_from=declared_acts_from(system),
        init_passes=info.init_passes,
        trusted=request.trusted,
    )


def _grid_key(grid: Grid) -> tuple:
    return (grid.t0, grid.h, grid.n_steps, grid.every, grid.stop, grid.last_h)


def _check_same_run(cp: Checkpoint, system, grid: Grid, writer, info, plan) -> None:
    """Refuse a checkpoint of another system, grid, algorithm or recording (one line saying which)."""
    guids = {c.name: c.fmu.guid for c in system.components}
    what = None
    if guids != cp.guids:
        what = "FMUs"
    elif _grid_key(grid) != cp.grid:
        what = "time grid (start, stop, step, output interval)"
    elif (info.algorithm, tuple(info.order)) != (cp.algorithm, cp.order):
        what = "algorithm or stepping order"
    elif tuple(writer.columns) != cp.columns or len(plan.rvals) != len(cp.rvals) or len(plan.ivals) != len(cp.ivals):
        what = "recorded variables"
    if what is not None:
        raise CosimError(f"checkpoint at {cp.time:g} s was saved with other {what}; save one for this run")


def _start(system, name: str):
    """The FMU's start value of ``"comp.var"`` (what a run that sets nothing has)."""
    comp, _, var = name.partition(".")
    return system.component(comp).fmu.variables[var].start


def _changes(cp: Checkpoint, system, assignments) -> list:
    """The assignments of this run that differ from the checkpoint's run; CosimError if one may not differ."""
    mine = {f"{c}.{v}": a for (c, v), a in assignments.items()}
    changes = []
    for name in sorted(set(mine) | set(cp.values)):
        a = mine.get(name)
        new = a.value if a is not None else _start(system, name)
        old = cp.values[name] if name in cp.values else _start(system, name)
        if new == old or (isinstance(new, float) and isinstance(old, float) and math.isnan(new) and math.isnan(old)):
            continue
        where = f"checkpoint at {cp.time:g} s: {name} = {new!r} differs from the checkpoint's run ({old!r})"
        if a is None:
            raise CosimError(f"{where}; set it explicitly or save a checkpoint for this run")
        if a.variable.variability != "tunable":
            raise CosimError(f"{where} and is not tunable ({a.variable.variability}); run without the checkpoint")
        src = cp.acts_from.get(name)
        if src is None and not cp.trusted:
            raise CosimError(
                f"{where} and its FMU does not declare from when it acts; give the checkpoint time explicitly "
                "(--checkpoint-time, taking responsibility) or run without the checkpoint"
            )
        if src is not None:
            when = mine[src].value if src in mine else _start(system, src)
            if not is_before(cp.time, when):
                raise CosimError(f"{where} and acts from {src} = {when:g} s, not after the checkpoint")
        changes.append(a)
    return changes


# ------------------------------------------------------------------------------------------ FMU states


def _save_state(inst, t: float) -> bytes:
    """fmi2GetFMUstate, fmi2SerializeFMUstate, fmi2FreeFMUstate: the instance's state as bytes."""
    raw, comp = inst.raw, inst.fmu.component
    state = fmi2FMUstate()
    inst.check("fmi2GetFMUstate", raw["fmi2GetFMUstate"](comp, ctypes.byref(state)), t)
    try:
        size = ctypes.c_size_t()
        inst.check("fmi2SerializedFMUstateSize", raw["fmi2SerializedFMUstateSize"](comp, state, ctypes.byref(size)), t)
        buf = ctypes.create_string_buffer(size.value)
        inst.check("fmi2SerializeFMUstate", raw["fmi2SerializeFMUstate"](comp, state, buf, size), t)
        return buf.raw
    finally:
        raw["fmi2FreeFMUstate"](comp, ctypes.byref(state))


def _restore_state(inst, data: bytes, t: float) -> None:
    """fmi2DeSerializeFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate."""
    raw, comp = inst.raw, inst.fmu.component
    state = fmi2FMUstate()
    buf = ctypes.create_string_buffer(bytes(data), size=len(data))
    inst.check("fmi2DeSerializeFMUstate", raw["fmi2DeSerializeFMUstate"](comp, buf, len(data), ctypes.byref(state)), t)
    try:
        inst.check("fmi2SetFMUstate", raw["fmi2SetFMUstate"](comp, state), t)
    finally:
        raw["fmi2FreeFMUstate"](comp, ctypes.byref(state))
