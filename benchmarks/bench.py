"""``make bench``: models.ssp against its performance criteria, printed as tables (figures, not a test).

The IFNTSM-ESO scenario with uncertainty (models.ssp's default), 15 s at a 1 ms communication step, on this
machine in one run, every configuration in a fresh process (its own peak RSS), median of several runs:

1. ``cosim run models.ssp`` (Gauss-Seidel and Jacobi): the orchestrator with the CLI's options (CSV of every
   output, no in-memory array), timed as the CLI reports it (instantiation, initialization and loop), plus the
   whole ``cosim run`` process once (interpreter start, imports, unpacking);
2. the five cores called directly in one Python loop, no FMI (``cores_loop.py``);
3. a minimal hand-written fmpy loop over the same FMUs (``fmpy_loop.py``, batched get/set, nothing recorded);
4. libcosim running models.ssp (``libcosim_run.py``, C++ master, Jacobi);
5. where the time goes: each core alone, each FMU's ``fmi2DoStep`` and ``fmi2SetReal``/``fmi2GetReal`` through
   the orchestrator, and the orchestrator's own work (copies, NaN check, recording), as fractions of the wall;
   and the hand-off floor of one FMI call (an ``fmi2GetReal`` of no values), the least any master pays per call.

Then how the cost grows with the step count (0.5 / 1 / 2 ms) and with the recorded variables, and whether
memory stays flat in the run length (15 s vs 60 s, CSV only). Run: ``make bench`` or
``.venv/bin/python -m benchmarks.bench [--runs 5] [--ssp models.ssp] [--quick] [--markdown docs/performance.md]``;
``--markdown PAGE`` also rewrites the ``bench`` block of PAGE with what was printed (``benchmarks.docblock``).
The performance criteria printed beside the ratios (``target``) are those of the speed work: ``cosim run`` at most
1.3x the minimal fmpy loop and 0.5x libcosim, the FMI layer at most 15 % of the wall, and (second round) 0.75 s
for the 15 s run (20x real time; stretch 0.5 s).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .docblock import replace_block
from .scenario import DEFAULT_SSP, REPO, STEP, STOP_TIME

# The configurations of the main table, in the order printed (tests/docs/test_performance_doc.py checks that
# docs/performance.md's block lists the same lines)
CONFIGURATIONS = {
    "gs": "1  cosim run, Gauss-Seidel (CSV, every output)",
    "jacobi": "1j cosim run, Jacobi (CSV, every output)",
    "cli": "   cosim run, whole CLI process (GS)",
    "cores": "2  five cores in one Python loop, no FMI",
    "fmpy": "3  fmpy loop, preallocated ctypes, no recording",
    "fmpy_api": "3b fmpy loop, FMU2Slave get/set API",
    "libcosim": "4  libcosim 0.0.6 (Jacobi, C++ master)",
}
SECTIONS = (  # how the headings of the printed sections begin, in order
    "# models.ssp benchmark:",
    "## 1-4:",
    "## 5: where the time goes",
    "## cost vs step count",
    "## cost vs recorded variables",
    "## memory vs run length",
)

# ----------------------------------------------------------------------------------------- children


def _cosim_options(spec: dict, folder: Path):
    from orchestrator import RunOptions

    output = folder / "run.csv" if spec.get("csv", True) else None
    return RunOptions(
        stop_time=spec["stop"],
        step=spec["step"],
        algorithm=spec.get("algorithm", "gauss-seidel"),
        variables=spec.get("variables"),
        output=output,
        keep_array=spec.get("keep_array", False),
        handle_signals=True,
    )


def child_cosim(spec: dict) -> dict:
    """The orchestrator as ``cosim run`` drives it: one load, then ``runs`` fresh Simulations (reuse=False)."""
    import logging

    from orchestrator import Simulation, load_ssp

    logging.getLogger("orchestrator").setLevel(logging.ERROR)
    walls, rows = [], 0
    with tempfile.TemporaryDirectory(prefix="bench_") as tmp, load_ssp(spec["ssp"]) as system:
        options = _cosim_options(spec, Path(tmp))
        for _ in range(spec["runs"]):
            sim = Simulation(system, options, reuse=False)
            try:
                sim.run()
            finally:
                sim.close()
            walls.append(sim.info.wall_time)
            rows = sim.info.rows
        csv_bytes = (Path(tmp) / "run.csv").stat().st_size if options.output else 0
    return {"walls": walls, "rows": rows, "csv_bytes": csv_bytes}


def child_cosim_split(spec: dict) -> dict:
    """One instrumented orchestrator run: time inside each FMU's doStep and set/get, recording, the rest.

    The orchestrator is not changed: its per-unit ctypes functions are wrapped after ``Unit.__init__`` and
    ``ResultWriter.append`` is timed, in this process only. The wrappers' own cost is measured (the same run
    uninstrumented) and reported separately. The cores loop then runs in the same process, timed per core.
    """
    import logging

    from orchestrator import Simulation, load_ssp, master, plan, results

    logging.getLogger("orchestrator").setLevel(logging.ERROR)
    clock = time.perf_counter
    spent: dict[str, float] = {}

    def timed(fn, key):
        def call(*args):
            c = clock()
            try:
                return fn(*args)
            finally:
                spent[key] = spent.get(key, 0.0) + clock() - c

        return call

    unit_init, append, initialize = plan.Unit.__init__, results.ResultWriter.append, master.Simulation._initialize

    def init(self, name, inst, check_finite):
        unit_init(self, name, inst, check_finite)
        self.do_step = timed(self.do_step, f"{name}.doStep")
        self.set_real = timed(self.set_real, f"{name}.set/get")
        self.get_real = timed(self.get_real, f"{name}.set/get")

    with tempfile.TemporaryDirectory(prefix="bench_") as tmp, load_ssp(spec["ssp"]) as system:
        options = _cosim_options(spec, Path(tmp))
        plain = []
        for _ in range(2):
            sim = Simulation(system, options, reuse=False)
            sim.run()
            sim.close()
            plain.append(sim.info.wall_time)
        plan.Unit.__init__ = init
        results.ResultWriter.append = timed(append, "recording")
        master.Simulation._initialize = timed(initialize, "initialization")
        best = None
        try:
            for _ in range(2):  # the less disturbed of two instrumented runs
                spent.clear()
                sim = Simulation(system, options, reuse=False)
                sim.run()
                sim.close()
                if best is None or sim.info.wall_time < best[0]:
                    best = (sim.info.wall_time, dict(spent))
        finally:
            plan.Unit.__init__, results.ResultWriter.append = unit_init, append
            master.Simulation._initialize = initialize
    # the cores alone, in this process right after (same machine state): the FMI layer is the difference
    from .cores_loop import make_cores, run_loop_timed
    from .scenario import load_scenario

    cores = make_cores(load_scenario(Path(spec["ssp"])))
    core_runs = [run_loop_timed(cores, spec["stop"], spec["step"]) for _ in range(2)]
    core_spent = min(core_runs, key=lambda d: sum(d.values()))
    return {"wall": best[0], "plain": min(plain), "spent": best[1], "cores": core_spent, "steps": sim.info.steps}


def child_cores(spec: dict) -> dict:
    from .cores_loop import make_cores, run_loop
    from .scenario import load_scenario

    cores = make_cores(load_scenario(Path(spec["ssp"])))
    walls = []
    for _ in range(spec["runs"]):
        t0 = time.perf_counter()
        run_loop(cores, spec["stop"], spec["step"])
        walls.append(time.perf_counter() - t0)
    return {"walls": walls}


def child_fmpy(spec: dict) -> dict:
    from .fmpy_loop import run

    walls, timing, _ = run(Path(spec["ssp"]), spec["stop"], spec["step"], spec["flavour"], False, spec["runs"])
    return {"walls": walls}


def child_libcosim(spec: dict) -> dict:
    from .libcosim_run import run

    load, sim, _ = run(Path(spec["ssp"]), spec["stop"], spec["step"])
    return {"walls": [sim], "load": load}


def child_floor(spec: dict) -> dict:
    """The FMI hand-off alone: per FMU, an ``fmi2GetReal`` of no values (ctypes, pythonfmu's C++, one Python
    call that returns ``[]``), timed on the orchestrator's bare functions; and the FMI calls per step."""
    import ctypes
    import logging

    from orchestrator import Simulation, load_ssp
    from orchestrator.plan import bare_function

    logging.getLogger("orchestrator").setLevel(logging.ERROR)
    per_call: dict[str, float] = {}
    calls = 0
    with load_ssp(spec["ssp"]) as system, Simulation(system, reuse=True) as sim:
        sim.run(stop_time=spec["step"], step=spec["step"], keep_array=False)  # instances kept (terminated)
        inputs = {lk.dst for lk in system.links if not lk.parameter}
        reads = {lk.src for lk in system.links if not lk.parameter}
        for name, inst in sim._instances.items():
            calls += 1 + (name in inputs) + (name in reads)
            get = bare_function(inst.raw["fmi2GetReal"])
            comp, vr, n0, buf = ctypes.c_void_p(inst.fmu.component), (ctypes.c_uint * 1)(), ctypes.c_size_t(0), (
                ctypes.c_double * 1)()  # fmt: skip
            best = float("inf")
            for _ in range(5):
                t0 = time.perf_counter()
                for _ in range(20000):
                    get(comp, vr, n0, buf)
                best = min(best, (time.perf_counter() - t0) / 20000)
            per_call[name] = best
    return {"per_call": per_call, "calls_per_step": calls}


def child_memory(spec: dict) -> dict:
    """Peak Python allocations (tracemalloc) of one orchestrator run (tracing slows it: not a timing)."""
    import tracemalloc

    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    out = child_cosim(dict(spec, runs=1))
    out["traced_peak_mb"] = (tracemalloc.get_traced_memory()[1] - base) / 2**20
    tracemalloc.stop()
    return out


CHILDREN = {
    "cosim": child_cosim,
    "cosim_split": child_cosim_split,
    "cores": child_cores,
    "fmpy": child_fmpy,
    "libcosim": child_libcosim,
    "floor": child_floor,
    "memory": child_memory,
}


def spawn(spec: dict) -> dict:
    """Run one configuration in a fresh interpreter; its JSON result (with the child's own peak RSS [MiB])."""
    cmd = [sys.executable, "-m", "benchmarks.bench", "--child", json.dumps(spec)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child {spec['kind']} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_child(spec_json: str) -> None:
    from .scenario import peak_rss_mb

    spec = json.loads(spec_json)
    result = CHILDREN[spec["kind"]](spec)
    result["rss_mb"] = peak_rss_mb()
    print(json.dumps(result))


def cli_process(ssp: Path, algorithm: str = "gauss-seidel") -> tuple[float, float]:
    """Wall time of a whole ``cosim run`` process [s] and its peak RSS [MiB] (``os.wait4``)."""
    with tempfile.TemporaryDirectory(prefix="bench_cli_") as tmp:
        cmd = [sys.executable, "-m", "orchestrator", "run", str(ssp), "--algorithm", algorithm,
               "--output", str(Path(tmp) / "run.csv"), "--quiet"]  # fmt: skip
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {proc.returncode}")
    return wall, usage.ru_maxrss / 1024.0


# -------------------------------------------------------------------------------------------- report


def median(xs) -> float:
    return float(statistics.median(xs))


class Report:
    """Collects rows and prints them as aligned text tables."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def out(self, text: str = "") -> None:
        print(text, flush=True)
        self.lines.append(text)

    def table(self, header: list[str], rows: list[list[str]]) -> None:
        widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
        fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(widths))
        self.out(fmt.format(*header))
        for r in rows:
            self.out(fmt.format(*r))


def _row(
    label: str, wall: float, steps: int, stop: float, rss: float, extra: str = "", walls=None
) -> list[str]:
    spread = f"{min(walls):.3f}-{max(walls):.3f}" if walls and len(walls) > 1 else ""
    return [label, f"{wall:.3f}", spread, f"{wall / steps * 1e6:.1f}", f"{stop / wall:.1f}", f"{rss:.0f}", extra]


def main_table(rep: Report, ssp: Path, runs: int, stop: float, step: float, lib_runs: int) -> dict:
    """Configurations 1-4 with their ratios; returns the medians for the later sections."""
    n = round(stop / step)
    base = {"ssp": str(ssp), "stop": stop, "step": step}
    res = {
        "gs": spawn(dict(base, kind="cosim", runs=runs)),
        "jacobi": spawn(dict(base, kind="cosim", runs=runs, algorithm="jacobi")),
        "cores": spawn(dict(base, kind="cores", runs=runs)),
        "fmpy": spawn(dict(base, kind="fmpy", runs=runs, flavour="raw")),
        "fmpy_api": spawn(dict(base, kind="fmpy", runs=runs, flavour="api")),
    }
    fmi3_ssp = ssp.with_name(ssp.stem + "-fmi3.ssp")  # models-fmi3.ssp: the FMI 3.0 editions (make build)
    if fmi3_ssp.is_file():
        res["gs_fmi3"] = spawn(dict(base, ssp=str(fmi3_ssp), kind="cosim", runs=runs))
    lib = [spawn(dict(base, kind="libcosim")) for _ in range(lib_runs)]
    cli = [cli_process(ssp) for _ in range(max(1, min(runs, 3)))]
    w = {k: median(v["walls"]) for k, v in res.items()}
    w["libcosim"] = median([r["walls"][0] for r in lib])
    rep.out(f"## 1-4: {stop:g} s at {step * 1e3:g} ms = {n} steps, median of {runs} runs (libcosim: {lib_runs})")
    rep.out()
    label = CONFIGURATIONS
    rows = [
        _row(label["gs"], w["gs"], n, stop, res["gs"]["rss_mb"], f"{res['gs']['rows']} rows x 64 columns",
             res["gs"]["walls"]),
        _row(label["jacobi"], w["jacobi"], n, stop, res["jacobi"]["rss_mb"], "", res["jacobi"]["walls"]),
        _row(label["cli"], median([c[0] for c in cli]), n, stop, max(c[1] for c in cli),
             "interpreter start, imports, unpacking", [c[0] for c in cli]),
        _row(label["cores"], w["cores"], n, stop, res["cores"]["rss_mb"], "", res["cores"]["walls"]),
        _row(label["fmpy"], w["fmpy"], n, stop, res["fmpy"]["rss_mb"], "", res["fmpy"]["walls"]),
        _row(label["fmpy_api"], w["fmpy_api"], n, stop, res["fmpy_api"]["rss_mb"], "", res["fmpy_api"]["walls"]),
        _row(label["libcosim"], w["libcosim"], n, stop, max(r["rss_mb"] for r in lib),
             f"+ {median([r['load'] for r in lib]):.2f} s load", [r["walls"][0] for r in lib]),
    ]  # fmt: skip
    if "gs_fmi3" in res:  # beside 1: the same loop, every FMU its FMI 3.0 edition (docs/fmi3.md#performance)
        rows.insert(1, _row(f"1 with the FMI 3.0 editions ({fmi3_ssp.name})", w["gs_fmi3"], n, stop,
                            res["gs_fmi3"]["rss_mb"], "fmi2 calls adapted to fmi3 (ctypes callbacks)",
                            res["gs_fmi3"]["walls"]))  # fmt: skip
    rep.table(["configuration", "wall [s]", "min-max [s]", "us/step", "RTF", "peak RSS [MiB]", ""], rows)
    rep.out()
    if "gs_fmi3" in res:
        rep.out(f"FMI 3.0 / FMI 2.0 (1): {w['gs_fmi3'] / w['gs']:.2f}, "
                f"{(w['gs_fmi3'] - w['gs']) / n * 1e6:+.1f} us/step")  # fmt: skip
    rep.out(f"ratios: 1/2 = {w['gs'] / w['cores']:.2f}   1/3 = {w['gs'] / w['fmpy']:.2f} (target <= 1.3)   "
            f"1/4 = {w['gs'] / w['libcosim']:.2f} (target <= 0.5)   1j/4 = {w['jacobi'] / w['libcosim']:.2f}   "
            f"FMI layer (1-2)/1 = {(w['gs'] - w['cores']) / w['gs']:.0%} (target <= 15%)")  # fmt: skip
    rep.out(f"wall target: 1 = {w['gs']:.2f} s (target <= 0.75 s, 20x real time; stretch 0.5 s, 30x)")
    return {"w": w, "n": n}


def split_table(rep: Report, ssp: Path, stop: float, step: float, main: dict) -> None:
    """Section 5: per component, core alone vs through FMI, and the orchestrator's own share."""
    n = main["n"]
    r = spawn({"kind": "cosim_split", "ssp": str(ssp), "stop": stop, "step": step})
    wall, spent = r["wall"], r["spent"]
    overhead = max(0.0, wall - r["plain"])  # what the timing wrappers cost (0 when lost in the noise)
    rep.out(f"## 5: where the time goes (one instrumented `cosim run`, GS; wall {wall:.3f} s, of which "
            f"{overhead / n * 1e6:.1f} us/step are the timing wrappers)")  # fmt: skip
    rep.out()
    rows, fmi_total = [], 0.0
    for comp in [c for c in ("command", "eso", "plant", "sensors", "controller") if c in r["cores"]]:
        core = r["cores"][comp]
        ds, gs = spent.get(f"{comp}.doStep", 0.0), spent.get(f"{comp}.set/get", 0.0)
        fmi_total += ds + gs
        rows.append([comp, f"{core / n * 1e6:.1f}", f"{ds / n * 1e6:.1f}", f"{gs / n * 1e6:.1f}",
                     f"{(ds - core) / n * 1e6:.1f}", f"{(ds + gs) / wall:.1%}"])  # fmt: skip
    rep.table(["component", "core alone [us]", "doStep via FMI [us]", "set+get [us]", "doStep - core [us]",
               "share of wall"], rows)  # fmt: skip
    init, rec = spent.get("initialization", 0.0), spent.get("recording", 0.0)
    rest = wall - fmi_total - init - rec - overhead
    rep.out()
    floor = spawn({"kind": "floor", "ssp": str(ssp), "step": step})
    hand_off = median(floor["per_call"].values())
    least = hand_off * floor["calls_per_step"]
    core_step = sum(r["cores"].values()) / n
    rep.out("hand-off floor of one FMI call (fmi2GetReal of no values: ctypes + pythonfmu's C++ + a Python call): "
            + ", ".join(f"{c} {t * 1e6:.2f}" for c, t in floor["per_call"].items()) + " us")  # fmt: skip
    rep.out(f"{floor['calls_per_step']} FMI calls per step -> at least {least * 1e6:.1f} us/step of FMI layer with "
            f"no master and empty slaves: {least / (least + core_step):.0%} of the wall over these cores "
            f"({core_step * 1e6:.1f} us/step)")  # fmt: skip
    rep.out(f"inside FMUs (doStep + set/get): {fmi_total / wall:.1%}; recording (CSV row + array): "
            f"{rec / wall:.1%} ({rec / n * 1e6:.1f} us/step); master's other work (copies, NaN check, loop): "
            f"{rest / wall:.1%} ({rest / n * 1e6:.1f} us/step); instantiation + initialization: "
            f"{init / wall:.1%}")  # fmt: skip


def scaling_tables(rep: Report, ssp: Path, runs: int, stop: float) -> None:
    """Step count (h = 0.5, 1, 2 ms) and recorded variables."""
    rep.out("## cost vs step count (cosim run GS, CSV of every output; cores loop)")
    rep.out()
    rows = []
    for h in (0.5e-3, 1e-3, 2e-3):
        n = round(stop / h)
        c = spawn({"kind": "cosim", "ssp": str(ssp), "stop": stop, "step": h, "runs": runs})
        k = spawn({"kind": "cores", "ssp": str(ssp), "stop": stop, "step": h, "runs": runs})
        wc, wk = median(c["walls"]), median(k["walls"])
        rows.append([f"{h * 1e3:g} ms", str(n), f"{wc:.3f}", f"{wc / n * 1e6:.1f}", f"{wk:.3f}", f"{wk / n * 1e6:.1f}"])
    rep.table(["step", "steps", "cosim [s]", "cosim us/step", "cores [s]", "cores us/step"], rows)
    rep.out("(plant and observer sub-step at most 1 ms: at 2 ms each does two RK4 sub-steps per step)")
    rep.out()
    rep.out(f"## cost vs recorded variables (cosim run GS, {stop:g} s at 1 ms)")
    rep.out()
    cases = [
        ("1 (plant.theta), no CSV, no array", {"variables": ["plant.theta"], "csv": False}),
        ("1 (plant.theta), CSV", {"variables": ["plant.theta"]}),
        ("10 (plant angles, rates, D_hat_*), CSV", {"variables": ["plant.phi", "plant.theta", "plant.psi",
         "plant.p", "plant.q", "plant.r", "eso.D_hat_*", "controller.M_cmd"]}),
        ("63 (every output), CSV (the CLI default)", {}),
        ("63 (every output), in-memory array only", {"csv": False, "keep_array": True}),
    ]  # fmt: skip
    rows = []
    n = round(stop / STEP)
    for label, extra in cases:
        r = spawn(dict({"kind": "cosim", "ssp": str(ssp), "stop": stop, "step": STEP, "runs": runs}, **extra))
        wr = median(r["walls"])
        rows.append([label, f"{wr:.3f}", f"{wr / n * 1e6:.1f}", f"{r['rss_mb']:.0f}"])
    rep.table(["recorded variables", "wall [s]", "us/step", "peak RSS [MiB]"], rows)


def memory_table(rep: Report, ssp: Path, stop: float) -> None:
    """Peak RSS and traced Python allocations for a run and a 4x longer one."""
    rep.out(f"## memory vs run length (cosim run GS, every output; {stop:g} s vs {4 * stop:g} s)")
    rep.out()
    rows = []
    for label, extra in (("CSV only (the CLI)", {}), ("CSV + in-memory array", {"keep_array": True})):
        for t in (stop, 4 * stop):
            r = spawn(dict({"kind": "cosim", "ssp": str(ssp), "stop": t, "step": STEP, "runs": 1}, **extra))
            rows.append([label, f"{t:g}", f"{r['rss_mb']:.1f}", f"{r['csv_bytes'] / 2**20:.1f}"])
    rep.table(["results", "stop time [s]", "peak RSS [MiB]", "CSV [MiB]"], rows)
    short = 2.0
    traced = [spawn({"kind": "memory", "ssp": str(ssp), "stop": t, "step": STEP}) for t in (short, 4 * short)]
    rep.out(f"tracemalloc peak of the run itself, CSV only: {traced[0]['traced_peak_mb']:.2f} MiB ({short:g} s) vs "
            f"{traced[1]['traced_peak_mb']:.2f} MiB ({4 * short:g} s)")  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP, help="SSP under test (default models.ssp)")
    parser.add_argument("--runs", type=int, default=5, help="runs per configuration (median; libcosim: 3)")
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)
    parser.add_argument("--quick", action="store_true", help="smoke test: 2 s, one run each")
    parser.add_argument(
        "--markdown", type=Path, metavar="PAGE", help="also rewrite the 'bench' block of PAGE (docs/performance.md)"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_child(args.child)
        return 0
    if not args.ssp.is_file():
        print(f"error: {args.ssp}: no such file; build it first (make build)", file=sys.stderr)
        return 1
    if args.markdown is not None and not args.markdown.is_file():
        print(f"error: {args.markdown}: no such file (the page whose 'bench' block to rewrite)", file=sys.stderr)
        return 1
    runs, stop, lib_runs = (1, 2.0, 1) if args.quick else (args.runs, args.stop_time, min(3, args.runs))
    rep = Report()
    t0 = time.perf_counter()
    load = os.getloadavg()
    rep.out(f"# models.ssp benchmark: IFNTSM-ESO with uncertainty ({args.ssp.name})")
    rep.out(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; load average {load[0]:.2f} at start")  # fmt: skip
    rep.out()
    ssp = args.ssp.resolve()
    main_res = main_table(rep, ssp, runs, stop, STEP, lib_runs)
    rep.out()
    split_table(rep, ssp, stop, STEP, main_res)
    rep.out()
    scaling_tables(rep, ssp, max(1, min(runs, 3)), stop)
    rep.out()
    memory_table(rep, ssp, stop)
    rep.out()
    rep.out(f"(benchmark took {time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f} at the end)")
    if args.markdown is not None:
        replace_block(args.markdown, "bench", rep.lines)
        print(f"wrote the 'bench' block of {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
