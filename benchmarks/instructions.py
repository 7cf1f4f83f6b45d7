"""Instructions per step (valgrind's callgrind): a measure of the loop's cost that a shared machine cannot disturb.

Wall times on a shared VM move by 5-20 % between runs; instruction counts move by well under 1 %, so this is the
tool for comparing two versions of the code (an A/B of a speed-up). Each configuration runs twice under
``valgrind --tool=callgrind``, to ``--short`` and to ``--long`` simulated seconds; the difference of the two
totals divided by the difference of the step counts is the cost of one step, free of the start-up (interpreter,
imports, unpacking, initialization). Configurations, as in ``benchmarks/bench.py``:

* ``cosim``: the orchestrator, Gauss-Seidel, CSV of every output (what ``cosim run`` does);
* ``cores``: the five cores in one Python loop, no FMI (``cores_loop.py``);
* ``fmpy``: the minimal hand-written fmpy loop (``fmpy_loop.py``, preallocated ctypes, nothing recorded).

Run: ``.venv/bin/python -m benchmarks.instructions [--configs cosim,cores,fmpy] [--short 0.1] [--long 1.3]
[--markdown docs/performance.md]`` (about a minute per configuration; needs valgrind); ``--markdown PAGE`` also
rewrites the ``instructions`` block of PAGE. ``PYTHONHASHSEED`` is fixed so that dict layouts repeat.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from .docblock import replace_block
from .scenario import DEFAULT_SSP, REPO, STEP

CONFIGS = ("cosim", "cores", "fmpy")


def run_config(config: str, ssp: Path, stop: float) -> None:
    """The loop of one configuration to ``stop`` [s] (in the process valgrind watches)."""
    if config == "cosim":
        import logging

        from orchestrator import RunOptions, Simulation, load_ssp

        logging.getLogger("orchestrator").setLevel(logging.ERROR)
        with tempfile.TemporaryDirectory(prefix="instr_") as tmp, load_ssp(ssp) as system:
            options = RunOptions(stop_time=stop, step=STEP, output=Path(tmp) / "run.csv", keep_array=False)
            with Simulation(system, options) as sim:
                sim.run()
    elif config == "cores":
        from .cores_loop import make_cores, run_loop
        from .scenario import load_scenario

        run_loop(make_cores(load_scenario(ssp)), stop, STEP)
    elif config == "fmpy":
        from .fmpy_loop import run

        run(ssp, stop, STEP, "raw", False, 1)
    else:
        raise ValueError(f"unknown configuration {config!r} (choose from {', '.join(CONFIGS)})")


def count(config: str, ssp: Path, stop: float) -> int:
    """Instructions executed by a whole process running ``config`` to ``stop`` [s]."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, "-m",
           "benchmarks.instructions", "--child", config, "--ssp", str(ssp), "--short", str(stop)]  # fmt: skip
    env = dict(os.environ, PYTHONHASHSEED="0")
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=env)
    m = re.search(r"Collected : (\d+)", proc.stderr)
    if proc.returncode != 0 or m is None:
        raise RuntimeError(f"{config} under valgrind failed (exit {proc.returncode}):\n{proc.stderr[-1500:]}")
    return int(m.group(1))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.instructions", description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated (default: all)")
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--short", type=float, default=0.1, help="stop time of the short run [s]")
    parser.add_argument("--long", type=float, default=1.3, help="stop time of the long run [s]")
    parser.add_argument("--markdown", type=Path, metavar="PAGE", help="also rewrite the 'instructions' block of PAGE")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_config(args.child, args.ssp, args.short)
        return 0
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown or not args.long > args.short > 0.0:
        parser.error(f"unknown configuration {unknown}" if unknown else "need 0 < --short < --long")
    if shutil.which("valgrind") is None:
        print("error: valgrind is not installed (apt-get install valgrind); wall times: make bench", file=sys.stderr)
        return 1
    if not args.ssp.is_file():
        print(f"error: {args.ssp}: no such file; build it first (make build)", file=sys.stderr)
        return 1
    if args.markdown is not None and not args.markdown.is_file():
        print(f"error: {args.markdown}: no such file (the page whose 'instructions' block to rewrite)", file=sys.stderr)
        return 1
    steps = round(args.long / STEP) - round(args.short / STEP)
    lines = [f"instructions per step, {args.short:g} s -> {args.long:g} s ({steps} steps at {STEP * 1e3:g} ms)"]
    print(lines[0])
    for config in configs:
        per_step = (count(config, args.ssp, args.long) - count(config, args.ssp, args.short)) / steps
        lines.append(f"{config:6s} {per_step / 1e3:8.1f} k")
        print(lines[-1], flush=True)
    if args.markdown is not None:
        replace_block(args.markdown, "instructions", lines)
        print(f"wrote the 'instructions' block of {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
