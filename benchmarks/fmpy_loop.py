"""A minimal hand-written fmpy master over models.ssp's four FMUs: the speed limit of any fmpy-based master.

Per step and FMU, in the Gauss-Seidel order of the SSP: one batched ``fmi2SetReal`` of the connected inputs,
one ``fmi2DoStep`` and one batched ``fmi2GetReal`` of the outputs that other FMUs read; nothing recorded, no
NaN check, status checked only for > warning. Two flavours:

* ``raw``: ctypes arrays allocated once, fmpy's ctypes functions called directly (what a tuned master does);
* ``api``: fmpy's ``FMU2Slave.setReal`` / ``doStep`` / ``getReal`` (new ctypes arrays on every call).

``timed=True`` wraps every call in ``perf_counter`` to split the wall time into time inside each FMU's
``fmi2DoStep``, inside its ``fmi2SetReal``/``fmi2GetReal`` and the loop's own work. Loading and unpacking use
the orchestrator's SSP reader (parameters exactly as the SSD binds them); instantiation and initialization are
plain fmpy. Run: ``.venv/bin/python -m benchmarks.fmpy_loop``.
"""

from __future__ import annotations

import argparse
import ctypes
import time
from dataclasses import dataclass, field
from pathlib import Path

from fmpy.fmi2 import FMU2Slave

from .scenario import DEFAULT_SSP, STEP, STOP_TIME

_SETTERS = {"Real": "setReal", "Integer": "setInteger", "Boolean": "setBoolean"}


@dataclass
class Node:
    """One FMU instance and its buffers."""

    name: str
    fmu: FMU2Slave
    in_vrs: list[int] = field(default_factory=list)
    sources: list[tuple[str, int]] = field(default_factory=list)  # per input: (source component, index)
    out_vrs: list[int] = field(default_factory=list)
    out_index: dict[str, int] = field(default_factory=dict)  # output name -> position in out_vrs


@dataclass
class Timing:
    """Seconds spent per component in doStep and in set/get, and in total."""

    do_step: dict[str, float]
    get_set: dict[str, float]
    wall: float = 0.0


def _instantiate(system, order) -> dict[str, Node]:
    comps = {c.name: c for c in system.components}
    nodes: dict[str, Node] = {}
    for name in order:
        c = comps[name]
        c.fmu.extract(system.workspace)
        fmu = FMU2Slave(
            guid=c.fmu.guid,
            unzipDirectory=str(c.fmu.unzipdir),
            modelIdentifier=c.fmu.model_identifier,
            instanceName=name,
        )
        fmu.instantiate()
        nodes[name] = Node(name, fmu)
    for lk in system.links:
        if lk.parameter or lk.type != "Real" or not lk.identity:
            raise RuntimeError(f"{lk}: this minimal loop handles identity Real connections only")
        src = nodes[lk.src]
        if lk.src_var not in src.out_index:
            src.out_index[lk.src_var] = len(src.out_vrs)
            src.out_vrs.append(comps[lk.src].fmu.variables[lk.src_var].vr)
        dst = nodes[lk.dst]
        dst.in_vrs.append(comps[lk.dst].fmu.variables[lk.dst_var].vr)
        dst.sources.append((lk.src, src.out_index[lk.src_var]))
    return nodes


def _initialize(system, nodes: dict[str, Node], t0: float, stop: float) -> dict[str, list[float]]:
    """setupExperiment, parameters, initialization mode with two passes of outputs -> inputs, and two after."""
    for node in nodes.values():
        node.fmu.setupExperiment(startTime=t0, stopTime=stop)
    for (comp, _), a in system.resolve_parameters().items():
        getattr(nodes[comp].fmu, _SETTERS[a.variable.type])([a.variable.vr], [a.value])
    for node in nodes.values():
        node.fmu.enterInitializationMode()
    outs = {n: node.fmu.getReal(node.out_vrs) if node.out_vrs else [] for n, node in nodes.items()}

    def settle() -> None:
        for _ in range(2):  # the SSP's initial values converge in one pass; the second one checks
            for n, node in nodes.items():
                if node.in_vrs:
                    node.fmu.setReal(node.in_vrs, [outs[s][j] for s, j in node.sources])
                outs[n] = node.fmu.getReal(node.out_vrs) if node.out_vrs else []

    settle()
    for node in nodes.values():
        node.fmu.exitInitializationMode()
    settle()
    return outs


def _raw_loop(nodes: dict[str, Node], outs, t0: float, h: float, n: int, timing: Timing | None) -> None:
    """The step loop on preallocated ctypes arrays (the fast flavour)."""
    units = []
    bufs = {}
    for name, node in nodes.items():
        f = node.fmu._functions
        out_buf = (ctypes.c_double * max(1, len(node.out_vrs)))(*outs[name])
        bufs[name] = out_buf
        units.append([name, node, f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"], node.fmu.component, out_buf])
    for u in units:
        node = u[1]
        ni, no = len(node.in_vrs), len(node.out_vrs)
        copies = [(i, bufs[s], j) for i, (s, j) in enumerate(node.sources)]
        u += [(ctypes.c_uint * max(1, ni))(*node.in_vrs), ni, (ctypes.c_double * max(1, ni))(), copies,
              (ctypes.c_uint * max(1, no))(*node.out_vrs), no]  # fmt: skip
    clock = time.perf_counter
    for k in range(n):
        t = t0 + k * h
        for name, _, set_real, do_step, get_real, comp, out_buf, in_vr, ni, in_buf, copies, out_vr, no in units:
            if timing is not None:
                c0 = clock()
            if ni:
                for i, src, j in copies:
                    in_buf[i] = src[j]
                if set_real(comp, in_vr, ni, in_buf) > 1:
                    raise RuntimeError(f"{name}: fmi2SetReal failed at t = {t}")
            if timing is not None:
                c1 = clock()
            if do_step(comp, t, h, 1) > 1:
                raise RuntimeError(f"{name}: fmi2DoStep failed at t = {t}")
            if timing is not None:
                c2 = clock()
            if no and get_real(comp, out_vr, no, out_buf) > 1:
                raise RuntimeError(f"{name}: fmi2GetReal failed at t = {t}")
            if timing is not None:
                c3 = clock()
                timing.do_step[name] += c2 - c1
                timing.get_set[name] += (c1 - c0) + (c3 - c2)
    for name, node in nodes.items():
        outs[name] = list(bufs[name])[: len(node.out_vrs)]


def _api_loop(nodes: dict[str, Node], outs, t0: float, h: float, n: int) -> None:
    """The step loop through fmpy's FMU2Slave methods (arrays built per call)."""
    seq = list(nodes.items())
    for k in range(n):
        t = t0 + k * h
        for name, node in seq:
            if node.in_vrs:
                node.fmu.setReal(node.in_vrs, [outs[s][j] for s, j in node.sources])
            node.fmu.doStep(t, h)
            if node.out_vrs:
                outs[name] = node.fmu.getReal(node.out_vrs)


def run(
    ssp: Path = DEFAULT_SSP,
    stop_time: float = STOP_TIME,
    step: float = STEP,
    flavour: str = "raw",
    timed: bool = False,
    runs: int = 1,
) -> tuple[list[float], Timing | None, dict[str, list[float]]]:
    """Wall times [s] of ``runs`` loops (instantiation excluded; initialization included), the timing split of
    the last one (``timed``) and the final outputs (name -> values in ``Node.out_vrs`` order)."""
    from orchestrator import load_ssp
    from orchestrator.order import gauss_seidel_order

    walls: list[float] = []
    timing = None
    with load_ssp(ssp) as system:
        order, _ = gauss_seidel_order(system.components, system.links)
        n = round(stop_time / step)
        for _ in range(runs):
            nodes = _instantiate(system, order)
            timing = Timing({k: 0.0 for k in order}, {k: 0.0 for k in order}) if timed else None
            w0 = time.perf_counter()
            outs = _initialize(system, nodes, 0.0, stop_time)
            if flavour == "raw":
                _raw_loop(nodes, outs, 0.0, step, n, timing)
            else:
                _api_loop(nodes, outs, 0.0, step, n)
            walls.append(time.perf_counter() - w0)
            if timing is not None:
                timing.wall = walls[-1]
            for node in nodes.values():
                node.fmu.terminate()
                node.fmu.freeInstance()
            final = {name: dict(zip(node.out_index, outs[name], strict=True)) for name, node in nodes.items()}
    return walls, timing, final


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)
    parser.add_argument("--step", type=float, default=STEP)
    parser.add_argument("--flavour", choices=("raw", "api"), default="raw")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--timed", action="store_true")
    args = parser.parse_args(argv)
    walls, timing, _ = run(args.ssp, args.stop_time, args.step, args.flavour, args.timed, args.runs)
    n = round(args.stop_time / args.step)
    med = sorted(walls)[len(walls) // 2]
    print(f"fmpy loop ({args.flavour}): {n} steps in {med:.3f} s (median of {len(walls)}), {med / n * 1e6:.1f} us/step")
    if timing is not None:
        inside = 0.0
        for name in timing.do_step:
            d, g = timing.do_step[name], timing.get_set[name]
            inside += d + g
            print(f"  {name:11s} doStep {d / n * 1e6:6.1f} us/step   set+get {g / n * 1e6:6.1f} us/step")
        print(f"  loop's own work {(timing.wall - inside) / n * 1e6:6.1f} us/step")


if __name__ == "__main__":
    main()
