"""Per-run buffers of the master: value-reference and value arrays of every FMU, and the copy lists between them.

Built once per run by :func:`build_plan`; the step loop then only indexes preallocated ctypes arrays. All Real
values read from the FMUs live in one numpy array (``rvals``), each FMU's part shared with the ctypes array that
``fmi2GetReal`` writes into, so that recording a result row is one ``numpy.take`` and gathering an FMU's Real
inputs is another.

The per-step FMI functions are called through prototypes without ``argtypes`` on arguments built once (a
``c_void_p`` component, ``c_size_t`` counts, ``c_double`` times whose ``.value`` is updated): ctypes then
converts nothing per call, 0.3-0.5 us less per call than fmpy's typed functions (``benchmarks/bench.py``).
"""

from __future__ import annotations

import ctypes
import fnmatch
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import CosimError, SimulationError, did_you_mean
from .fmi import FmuInstance
from .system import System

_INT_TYPES = ("Integer", "Enumeration", "Boolean")
# numpy's take into ``out=`` buffers the result (a temporary array and a copy-back) in its default mode "raise";
# "clip" writes straight into ``out``, about a third of the cost per call (docs/performance.md). The plan's indices
# are in range by construction, so no index is ever clipped and the values are the same.
TAKE_MODE = "clip"
_BARE = ctypes.CFUNCTYPE(ctypes.c_int)  # returns fmi2Status; arguments are passed as ready ctypes objects


def bare_function(fn):
    """The C function behind one of fmpy's typed ctypes functions, as a prototype without argtypes.

    Calls must pass ctypes objects of the exact C types (``c_void_p``, ``c_size_t``, ``c_double``, arrays).
    The FMU's library must stay loaded while the result is used (the :class:`FmuInstance` holds it).
    """
    return _BARE(ctypes.cast(fn, ctypes.c_void_p).value)


class Channel:
    """Integer/Enumeration or Boolean signals of one FMU: one set and one get call per step, when present."""

    __slots__ = (
        "type",
        "set_fn",
        "get_fn",
        "set_call",
        "get_call",
        "vr_in",
        "n_in",
        "buf_in",
        "copies",
        "vr_out",
        "n_out",
        "buf_out",
    )

    def __init__(self, type_: str, inst: FmuInstance):
        self.type = type_
        key = "Boolean" if type_ == "Boolean" else "Integer"
        self.set_call, self.get_call = f"fmi2Set{key}", f"fmi2Get{key}"
        self.set_fn = self.get_fn = None  # an isolated instance has no raw: its unit calls the FMU elsewhere
        if inst.raw is not None:
            self.set_fn, self.get_fn = bare_function(inst.raw[self.set_call]), bare_function(inst.raw[self.get_call])
        self.n_in = self.n_out = 0
        self.copies: list = []

    def push(self, unit: Unit, t: float) -> None:
        buf = self.buf_in
        for i, src, j in self.copies:
            buf[i] = src[j]
        if self.n_in:
            st = self.set_fn(unit.comp, self.vr_in, ctypes.c_size_t(self.n_in), buf)
            if st > 1:
                unit.inst.check(self.set_call, st, t)

    def pull(self, unit: Unit, t: float) -> None:
        if self.n_out:
            st = self.get_fn(unit.comp, self.vr_out, ctypes.c_size_t(self.n_out), self.buf_out)
            if st > 1:
                unit.inst.check(self.get_call, st, t)


class StringChannel:
    """The recorded String variables of one FMU: one fmi2GetString per step, decoded at once into ``texts``
    (the FMU's pointers are valid only until its next call)."""

    __slots__ = ("get_fn", "vr", "n", "buf", "texts")

    def __init__(self, inst: FmuInstance, vrs: Sequence[int]):
        self.get_fn = bare_function(inst.raw["fmi2GetString"]) if inst.raw is not None else None
        self.vr, self.n = _vr_array(vrs), ctypes.c_size_t(len(vrs))
        self.buf = (ctypes.c_char_p * len(vrs))()
        self.texts = [""] * len(vrs)

    def pull(self, unit: Unit, t: float) -> None:
        st = self.get_fn(unit.comp, self.vr, self.n, self.buf)
        if st > 1:
            unit.inst.check("fmi2GetString", st, t)
        self.texts[:] = [(b or b"").decode("utf-8", "replace") for b in self.buf]


class Unit:
    """One FMU instance with its preallocated value-reference and value arrays (built once per run).

    ``do_step``, ``set_real`` and ``get_real`` are the bare C functions (:func:`bare_function`): ``do_step`` takes
    ``(c_void_p component, c_double t, c_double h, int)``.
    """

    __slots__ = (
        "name",
        "inst",
        "comp",
        "do_step",
        "set_real",
        "get_real",
        "rvr_in",
        "n_rin",
        "c_rin",
        "rset",
        "rset_np",
        "gather",
        "rsrc",
        "raff",
        "rvr_out",
        "n_rout",
        "c_rout",
        "rget",
        "rget_mv",
        "rnames",
        "channels",
        "strings",
        "check_finite",
        "init_links",
        "c_t",
        "c_h",
    )

    def __init__(self, name: str, inst: FmuInstance, check_finite: bool):
        self.name, self.inst, self.comp = name, inst, ctypes.c_void_p(inst.fmu.component)
        raw = inst.raw
        self.do_step, self.set_real, self.get_real = (
            bare_function(raw[f]) for f in ("fmi2DoStep", "fmi2SetReal", "fmi2GetReal")
        )
        self.n_rin = self.n_rout = 0
        self.gather = None  # rvals.take
        self.rsrc = np.zeros(0, dtype=np.intp)  # per Real input: its source's index in rvals
        self.raff: list = []  # (input index, a, b): input = a * source + b, after the gather
        self.rnames: list[str] = []
        self.channels: list[Channel] = []
        self.strings: StringChannel | None = None  # recorded String variables, when there are any
        self.check_finite = check_finite
        self.init_links: list = []  # (type, vr, src buffer, index, a, b) of parameter links
        self.c_t, self.c_h = ctypes.c_double(), ctypes.c_double()

    def push(self, t: float) -> None:
        """Set this FMU's connected inputs from the current outputs of their sources."""
        if self.n_rin:
            self.gather(self.rsrc, out=self.rset_np, mode=TAKE_MODE)
            rset = self.rset
            for i, a, b in self.raff:
                rset[i] = a * rset[i] + b
            st = self.set_real(self.comp, self.rvr_in, self.c_rin, rset)
            if st > 1:
                self.inst.check("fmi2SetReal", st, t)
        for ch in self.channels:
            ch.push(self, t)

    def step(self, t: float, h: float) -> None:
        self.c_t.value, self.c_h.value = t, h
        st = self.do_step(self.comp, self.c_t, self.c_h, 1)
        if st > 1:
            if st == 2:  # discard: the FMU may be ending the simulation (EndedByFmu), else an error
                self.inst.step_discarded(t)
            self.inst.check("fmi2DoStep", st, t)

    def pull(self, t: float) -> None:
        """Read this FMU's outputs (and recorded variables) into its buffers."""
        if self.n_rout:
            st = self.get_real(self.comp, self.rvr_out, self.c_rout, self.rget)
            if st > 1:
                self.inst.check("fmi2GetReal", st, t)
            if self.check_finite:
                s = sum(self.rget_mv)  # a memoryview: 10x faster to sum than the ctypes array
                if s - s:  # NaN (or Inf, since inf - inf is NaN; or a finite overflow): find which
                    self._raise_non_finite(t)
        for ch in self.channels:
            ch.pull(self, t)
        if self.strings is not None:
            self.strings.pull(self, t)

    def _raise_non_finite(self, t: float) -> None:
        """Raise naming the first NaN/Inf output; return if there is none (the sum of finite values overflowed)."""
        for name, x in zip(self.rnames, self.rget, strict=False):
            if x != x or x in (float("inf"), float("-inf")):
                self.inst.failed = True
                raise SimulationError(
                    self.name,
                    "fmi2GetReal",
                    t,
                    self.inst.last_message,
                    status=f"{x!r}".replace("nan", "NaN").replace("inf", "Inf"),
                    variable=name,
                )


def _vr_array(vrs: Sequence[int]):
    return (ctypes.c_uint * max(1, len(vrs)))(*vrs)


def _c_view(array: np.ndarray, ctype, offset: int, n: int):
    """A ctypes array of ``n`` items sharing memory with ``array`` from item ``offset``."""
    if n == 0:
        return (ctype * 1)()
    return (ctype * n).from_buffer(array, offset * array.itemsize)


@dataclass
class Plan:
    """Buffers of one run: ``rvals``/``ivals`` hold every Real / integer-like value read from the FMUs."""

    units: dict[str, Unit]
    rvals: np.ndarray
    ivals: np.ndarray
    rec_real: np.ndarray  # indices into rvals, one per Real column
    rec_real_cols: np.ndarray  # their column positions in a result row (time is column 0)
    rec_int: np.ndarray
    rec_int_cols: np.ndarray
    rec_str: list = field(default_factory=list)  # (text list of a StringChannel, index), one per String column


def _reads(system: System, record) -> dict[str, dict[str, list]]:
    """Per component and kind (Real, Integer, Boolean, String): the variables read each step (link sources, records)."""
    comps = {c.name: c for c in system.components}
    reads: dict[str, dict[str, list]] = {c: {"Real": [], "Integer": [], "Boolean": [], "String": []} for c in comps}
    wanted = [(lk.src, comps[lk.src].fmu.variables[lk.src_var]) for lk in system.links] + list(record)
    for comp, var in wanted:
        kind = var.type if var.type in ("Real", "Boolean", "String") else "Integer"
        if var not in reads[comp][kind]:
            reads[comp][kind].append(var)
    return reads


def build_plan(system: System, instances: dict[str, FmuInstance], record, check_finite: bool) -> Plan:
    """Allocate every buffer and copy list once; the step loop only indexes into them."""
    reads = _reads(system, record)
    rvals = np.zeros(sum(len(r["Real"]) for r in reads.values()))
    ivals = np.zeros(sum(len(r["Integer"]) + len(r["Boolean"]) for r in reads.values()), dtype=np.int32)
    where: dict[tuple[str, str], tuple] = {}  # (comp, var) -> (buffer, index, index in rvals/ivals)
    units: dict[str, Unit] = {}
    r_off = i_off = 0
    for name, kinds in reads.items():
        # the instance's own unit class: orchestrator.isolate's for an FMU in a process of its own
        u = units[name] = getattr(instances[name], "unit_class", Unit)(name, instances[name], check_finite)
        rv = kinds["Real"]
        u.rvr_out, u.n_rout, u.rnames = _vr_array([v.vr for v in rv]), len(rv), [v.name for v in rv]
        u.c_rout = ctypes.c_size_t(len(rv))
        u.rget = _c_view(rvals, ctypes.c_double, r_off, len(rv))
        u.rget_mv = memoryview(rvals[r_off : r_off + len(rv)])
        where.update({(name, v.name): (u.rget, j, r_off + j) for j, v in enumerate(rv)})
        r_off += len(rv)
        for kind in ("Integer", "Boolean"):
            iv = kinds[kind]
            ch = Channel(kind, instances[name])
            ch.vr_out, ch.n_out = _vr_array([v.vr for v in iv]), len(iv)
            ch.buf_out = _c_view(ivals, ctypes.c_int, i_off, len(iv))
            where.update({(name, v.name): (ch.buf_out, j, i_off + j) for j, v in enumerate(iv)})
            i_off += len(iv)
            u.channels.append(ch)
        if kinds["String"]:
            u.strings = StringChannel(instances[name], [v.vr for v in kinds["String"]])
            where.update({(name, v.name): (u.strings.texts, j, None) for j, v in enumerate(kinds["String"])})
    _wire_inputs(system, {c.name: c for c in system.components}, units, where, rvals)
    for u in units.values():
        u.channels = [ch for ch in u.channels if ch.n_in or ch.n_out]
    rec_r = [(col, where[(c, v.name)][2]) for col, (c, v) in enumerate(record, 1) if v.type == "Real"]
    rec_i = [(col, where[(c, v.name)][2]) for col, (c, v) in enumerate(record, 1) if v.type not in ("Real", "String")]
    rec_s = [where[(c, v.name)][:2] for c, v in record if v.type == "String"]

    def idx(pairs, i):
        return np.array([p[i] for p in pairs], dtype=np.intp)

    return Plan(units, rvals, ivals, idx(rec_r, 1), idx(rec_r, 0), idx(rec_i, 1), idx(rec_i, 0), rec_s)


def _wire_inputs(system: System, comps, units: dict[str, Unit], where, rvals: np.ndarray) -> None:
    """Per consumer: the arrays it sets each step and the gather/copies that fill them from the producers'."""
    incoming: dict[str, list] = {name: [] for name in comps}
    for lk in system.links:
        incoming[lk.dst].append(lk)
    for name, links in incoming.items():
        u = units[name]
        fmu_vars = comps[name].fmu.variables
        real = [lk for lk in links if not lk.parameter and fmu_vars[lk.dst_var].type == "Real"]
        u.rvr_in, u.n_rin = _vr_array([fmu_vars[lk.dst_var].vr for lk in real]), len(real)
        u.c_rin = ctypes.c_size_t(len(real))
        u.rset_np = np.zeros(len(real))
        u.rset = _c_view(u.rset_np, ctypes.c_double, 0, len(real))
        u.gather = rvals.take  # the bound method: numpy.take's Python wrapper costs as much again
        # a Real input has a Real source (check.py refuses type mismatches): its value is in rvals
        u.rsrc = np.array([where[(lk.src, lk.src_var)][2] for lk in real], dtype=np.intp)
        u.raff = [(i, lk.a, lk.b) for i, lk in enumerate(real) if not lk.identity]
        for ch in u.channels:
            mine = [
                lk
                for lk in links
                if not lk.parameter
                and fmu_vars[lk.dst_var].type != "Real"
                and (fmu_vars[lk.dst_var].type == "Boolean") == (ch.type == "Boolean")
            ]
            ch.vr_in, ch.n_in = _vr_array([fmu_vars[lk.dst_var].vr for lk in mine]), len(mine)
            ch.buf_in = (ctypes.c_int * max(1, len(mine)))()
            ch.copies = [(i, *where[(lk.src, lk.src_var)][:2]) for i, lk in enumerate(mine)]
        for lk in links:
            if lk.parameter:
                var = fmu_vars[lk.dst_var]
                buf, j, _ = where[(lk.src, lk.src_var)]
                u.init_links.append((var.type, var.vr, buf, j, lk.a, lk.b))


def select_variables(system: System, patterns: Sequence[str] | None) -> list[tuple[str, object]]:
    """``(component, Variable)`` to record: every output by default, else those matching the glob patterns."""
    candidates = [
        (c.name, v)
        for c in system.components
        for v in c.fmu.variables.values()
        if v.type in ("Real", *_INT_TYPES, "String")
    ]
    if not patterns:
        return [(c, v) for c, v in candidates if v.causality == "output"]
    out, seen = [], set()
    for pat in patterns:
        hits = [(c, v) for c, v in candidates if fnmatch.fnmatchcase(f"{c}.{v.name}", pat)]
        if not hits:
            hint = did_you_mean(pat, [f"{c}.{v.name}" for c, v in candidates])
            raise CosimError(
                f"--variables '{pat}' matches no variable"
                + (hint or f" (outputs are e.g. {', '.join(system.variable_names()[:5])})")
            )
        for c, v in hits:
            if (c, v.name) not in seen:
                seen.add((c, v.name))
                out.append((c, v))
    return out
