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
three ways take turns block by block. Run from the repository root after ``make build``::

    .venv/bin/python -m benchmarks.fmi_calls                      # build/fmus and build/fmus/fmi3
    .venv/bin/python -m benchmarks.fmi_calls --fmu NonlinearEso --calls 20000
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from orchestrator import archive
from orchestrator.fmi import FmuInstance
from orchestrator.fmi3 import open_fmu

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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fmi_calls", description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu", default="AttitudeCommand", help="model identifier (default AttitudeCommand)")
    parser.add_argument("--fmi2-dir", type=Path, default=REPO / "build" / "fmus", help="the FMI 2.0 editions")
    parser.add_argument("--fmi3-dir", type=Path, default=REPO / "build" / "fmus" / "fmi3", help="the FMI 3.0 ones")
    parser.add_argument("--calls", type=int, default=20000, help="calls per block (default 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="blocks; the median is printed (default 5)")
    args = parser.parse_args(argv)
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
