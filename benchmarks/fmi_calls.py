"""Per-call cost of an FMU's FMI 2.0 and FMI 3.0 edition, as the master calls them (prints a table).

Where the FMI 3.0 loop's extra wall time in ``make bench`` comes from (``docs/performance.md``): on one FMU
(default ``AttitudeCommand``: no inputs, 9 outputs, a cheap step, so the call overhead is most of the cost) it
times, per call, reading all outputs and one ``doStep``, three ways:

- ``fmi2``: the FMI 2.0 edition through the master's bare C calls (``FmuInstance.raw``: pythonfmu's C functions);
- ``fmi3 via table``: the FMI 3.0 edition through the same FMI 2.0 call table (``Fmi3Instance.raw``: for these two
  calls a Python adapter exposed as a C callback, which then calls the FMI 3.0 function), what the master does;
- ``fmi3 direct``: the FMI 3.0 C functions (``fmi3GetFloat64``, ``fmi3DoStep``) called bare, without the adapter.

``fmi3 via table - fmi3 direct`` is the adapter's cost; ``fmi3 direct - fmi2`` is pythonfmu3's own (its C++
wrapper and Python slave base). Each figure is the median of ``--repeats`` blocks of ``--calls`` calls; the
three ways take turns block by block.

``--all`` prints instead, for every FMI 2.0 FMU of ``--fmi2-dir``, what one step of the master costs per call:
a read of no values (the hand-off floor: ctypes, the FMU's binary, no work), the read of all its outputs, the
write of all its Real inputs (their current values, so the state does not change) and one ``doStep``, with the
FMUs taking turns block by block. Run from the repository root after ``make build``::

    .venv/bin/python -m benchmarks.fmi_calls                      # build/fmus and build/fmus/fmi3
    .venv/bin/python -m benchmarks.fmi_calls --fmu NonlinearEso --calls 20000
    .venv/bin/python -m benchmarks.fmi_calls --all --calls 5000   # every FMU, per call
    .venv/bin/python -m benchmarks.fmi_calls --all --instructions --calls 2000   # the same in instructions

``--instructions`` counts with valgrind's callgrind instead of timing (immune to the machine's load; the
instructions inside the ctypes calls, so the Python loop around them is left out; two processes per FMU and
way, about 10 minutes for the five FMUs).
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from orchestrator import archive
from orchestrator.fmi import FmuInstance
from orchestrator.fmi3 import open_fmu
from orchestrator.plan import bare_function

REPO = Path(__file__).resolve().parents[1]
H = 1e-3


def _instance(path: Path, workspace: archive.Workspace):
    model = open_fmu(path, path.name)
    model.extract(workspace)
    inst = getattr(model, "instance_class", FmuInstance)(model, "bench")  # as the master picks it
    inst.instantiate()
    inst.setup_experiment(0.0, None)
    inst.enter_initialization(0.0)
    inst.exit_initialization(0.0)
    return model, inst


def _block_us(call: Callable[[int], None], first: int, calls: int) -> float:
    """Time per call of ``call(k)``, k = first .. first+calls-1, in microseconds."""
    start = time.perf_counter()
    for k in range(first, first + calls):
        call(k)
    return (time.perf_counter() - start) / calls * 1e6


def _calls(way: str, model, inst) -> tuple[Callable[[int], None], Callable[[int], None]]:
    """(read all outputs, one doStep at t = k h) of ``inst`` for ``way``."""
    vrs = [model.variables[n].vr for n in model.output_names()]
    n = len(vrs)
    vr_arr, values = (ctypes.c_uint * n)(*vrs), (ctypes.c_double * n)()
    c = inst.fmu.component
    if way == "fmi3 direct":
        get_f, step_f = inst.fmu._functions["fmi3GetFloat64"], inst.fmu._functions["fmi3DoStep"]
        flags, last = [ctypes.c_bool() for _ in range(3)], ctypes.c_double()
        refs = (*(ctypes.byref(f) for f in flags), ctypes.byref(last))
        return (lambda _k: get_f(c, vr_arr, n, values, n)), (lambda k: step_f(c, k * H, H, True, *refs))
    get_f, step_f = inst.raw["fmi2GetReal"], inst.raw["fmi2DoStep"]
    return (lambda _k: get_f(c, vr_arr, n, values)), (lambda k: step_f(c, k * H, H, 1))


def measure(fmu2: Path, fmu3: Path, calls: int, repeats: int) -> dict[str, tuple[float, float]]:
    """``way -> (us per read of all outputs, us per doStep)``, medians over ``repeats`` rounds.

    The three ways of the module docstring run in one process, one instance each, and take turns within every
    round (one block of ``calls`` reads, then of ``calls`` steps, per way), so that a change of the machine's
    load during the run falls on all of them alike.
    """
    ways = {"fmi2": fmu2, "fmi3 via table": fmu3, "fmi3 direct": fmu3}
    ws = archive.Workspace()
    instances = []
    try:
        runs = {}
        for way, path in ways.items():
            model, inst = _instance(path, ws)
            instances.append(inst)
            runs[way] = _calls(way, model, inst)
        reads: dict[str, list[float]] = {w: [] for w in ways}
        steps: dict[str, list[float]] = {w: [] for w in ways}
        for r in range(repeats):
            for way, (read, step) in runs.items():
                reads[way].append(_block_us(read, r * calls, calls))
                steps[way].append(_block_us(step, r * calls, calls))
        return {w: (statistics.median(reads[w]), statistics.median(steps[w])) for w in ways}
    finally:
        for inst in instances:
            inst.terminate()
            inst.free()
        ws.close()


PER_FMU = ("floor", "read outputs", "write inputs", "doStep")


def _fmi2_calls(model, inst) -> dict[str, Callable[[int], None]]:
    """The master's per-step calls of one FMI 2.0 instance, as ``way -> call(k)`` (see ``--all``): the bare C
    functions on ctypes arguments built once, as ``orchestrator.plan.Unit`` calls them."""
    c = ctypes.c_void_p(inst.fmu.component)
    get_f, set_f, step_f = (bare_function(inst.raw[f]) for f in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
    outs = [model.variables[n].vr for n in model.output_names()]
    ins = [v.vr for v in model.variables.values() if v.causality == "input" and v.type == "Real"]
    out_vr, out_val = (ctypes.c_uint * max(1, len(outs)))(*outs), (ctypes.c_double * max(1, len(outs)))()
    in_vr, in_val = (ctypes.c_uint * max(1, len(ins)))(*ins), (ctypes.c_double * max(1, len(ins)))()
    n_out, n_in, none = ctypes.c_size_t(len(outs)), ctypes.c_size_t(len(ins)), ctypes.c_size_t(0)
    get_f(c, in_vr, n_in, in_val)  # the current inputs: writing them back changes nothing
    t, h = ctypes.c_double(), ctypes.c_double(H)

    def step(k: int) -> None:
        t.value = k * H
        step_f(c, t, h, 1)

    return {
        "floor": lambda _k: get_f(c, out_vr, none, out_val),
        "read outputs": lambda _k: get_f(c, out_vr, n_out, out_val),
        "write inputs": lambda _k: set_f(c, in_vr, n_in, in_val),
        "doStep": step,
    }


def measure_all(fmu_dir: Path, calls: int, repeats: int) -> dict[str, dict[str, tuple[float, int]]]:
    """``model -> way -> (us per call, values in the call)`` for every FMI 2.0 FMU in ``fmu_dir`` (``--all``)."""
    ws = archive.Workspace()
    instances, runs, sizes = [], {}, {}
    try:
        for path in sorted(fmu_dir.glob("*.fmu")):
            model, inst = _instance(path, ws)
            instances.append(inst)
            runs[path.stem] = _fmi2_calls(model, inst)
            n_in = sum(1 for v in model.variables.values() if v.causality == "input" and v.type == "Real")
            sizes[path.stem] = {"floor": 0, "read outputs": len(model.output_names()), "write inputs": n_in,
                                "doStep": 0}  # fmt: skip
        times = {m: {w: [] for w in PER_FMU} for m in runs}
        for r in range(repeats):
            for m, ways in runs.items():
                for w in PER_FMU:
                    times[m][w].append(_block_us(ways[w], r * calls, calls))
        return {m: {w: (statistics.median(times[m][w]), sizes[m][w]) for w in PER_FMU} for m in runs}
    finally:
        for inst in instances:
            inst.terminate()
            inst.free()
        ws.close()


def _print_all(res: dict[str, dict[str, tuple[float, int]]], title: str, fmt: str) -> None:
    print(title)
    print("| FMU | " + " | ".join(PER_FMU) + " |")
    print("|---" * (len(PER_FMU) + 1) + "|")
    for m, ways in res.items():
        cells = [format(x, fmt) + (f" ({n})" if w in PER_FMU[1:3] else "") for w, (x, n) in ways.items()]
        print(f"| {m} | " + " | ".join(cells) + " |")


def _run_child(path: Path, way: str, calls: int) -> None:
    """``--child``: ``calls`` calls of ``way`` (or of ``noop``, a Python call doing nothing) on one instance."""
    ws = archive.Workspace()
    model, inst = _instance(path, ws)
    ways = _fmi2_calls(model, inst)
    ways["noop"] = lambda _k: None
    call = ways[way]
    for k in range(calls):
        call(k)


def _count(path: Path, way: str, calls: int) -> int:
    """Instructions inside the ctypes calls (``PyCFuncPtr_call``: argument conversion, the FMU's binary and the
    slave's Python) of a ``--child`` process under valgrind's callgrind."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", "--toggle-collect=PyCFuncPtr_call",
           sys.executable, "-m", "benchmarks.fmi_calls", "--child", str(path), way, str(calls)]  # fmt: skip
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=dict(os.environ, PYTHONHASHSEED="0"))
    m = re.search(r"Collected : (\d+)", done.stderr)
    if done.returncode != 0 or m is None:
        raise RuntimeError(f"{path.name} {way} under valgrind failed (exit {done.returncode}):\n{done.stderr[-1500:]}")
    return int(m.group(1))


def instructions_all(fmu_dir: Path, calls: int) -> dict[str, dict[str, tuple[float, int]]]:
    """``model -> way -> (instructions per call, values in the call)``: per FMU and way, the instructions inside
    ctypes calls of one process making ``calls`` calls, minus those of one making as many calls of ``noop``
    (instantiation and initialization cancel out); what remains is the master's call from ctypes's argument
    conversion on: the FMU's binary, the shim or pythonfmu, the slave's Python and the core."""
    out = {}
    for path in sorted(fmu_dir.glob("*.fmu")):
        model = open_fmu(path, path.name)
        n_in = sum(1 for v in model.variables.values() if v.causality == "input" and v.type == "Real")
        sizes = {"floor": 0, "read outputs": len(model.output_names()), "write inputs": n_in, "doStep": 0}
        base = _count(path, "noop", calls)
        out[path.stem] = {w: ((_count(path, w, calls) - base) / calls, sizes[w]) for w in PER_FMU}
        print(f"  {path.stem}: done", file=sys.stderr, flush=True)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fmi_calls", description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", default="AttitudeCommand", help="model identifier (default AttitudeCommand)")
    parser.add_argument("--fmi2-dir", type=Path, default=REPO / "build" / "fmus", help="the FMI 2.0 editions")
    parser.add_argument("--fmi3-dir", type=Path, default=REPO / "build" / "fmus" / "fmi3", help="the FMI 3.0 ones")
    parser.add_argument("--calls", type=int, default=20000, help="calls per block (default 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="blocks; the median is printed (default 5)")
    parser.add_argument("--all", action="store_true", help="every FMI 2.0 FMU of --fmi2-dir, per call (see above)")
    parser.add_argument("--instructions", action="store_true", help="with --all: instructions per call (valgrind)")
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _run_child(Path(args.child[0]), args.child[1], int(args.child[2]))
        return 0
    if args.all:
        if not any(args.fmi2_dir.glob("*.fmu")):
            print(f"error: {args.fmi2_dir}: no FMU; run `make build` first")
            return 1
        if args.instructions:
            if shutil.which("valgrind") is None:
                print("error: valgrind is not installed (apt-get install valgrind)")
                return 1
            title = f"instructions per call (values in the call), {args.calls} calls minus as many no-ops"
            _print_all(instructions_all(args.fmi2_dir, args.calls), title, ".0f")
            return 0
        title = f"us per call (values in the call), median of {args.repeats} x {args.calls} calls"
        _print_all(measure_all(args.fmi2_dir, args.calls, args.repeats), title, ".2f")
        return 0
    fmu2, fmu3 = args.fmi2_dir / f"{args.fmu}.fmu", args.fmi3_dir / f"{args.fmu}.fmu"
    for p in (fmu2, fmu3):
        if not p.is_file():
            print(f"error: {p}: not found; run `make build` first (it builds both editions)")
            return 1
    res = measure(fmu2, fmu3, args.calls, args.repeats)
    n_out = len(open_fmu(fmu2, fmu2.name).output_names())
    print(f"{args.fmu}: us per call, median of {args.repeats} x {args.calls} calls")
    print(f"| way | read {n_out} outputs | doStep |")
    print("|---|---|---|")
    for way, (read_us, step_us) in res.items():
        print(f"| {way} | {read_us:.2f} | {step_us:.2f} |")
    (r2, s2), (rt, st), (rd, sd) = res["fmi2"], res["fmi3 via table"], res["fmi3 direct"]
    print(f"adapter (via table - direct): read {rt - rd:+.2f} us, doStep {st - sd:+.2f} us")
    print(f"pythonfmu3 (direct - fmi2):   read {rd - r2:+.2f} us, doStep {sd - s2:+.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
