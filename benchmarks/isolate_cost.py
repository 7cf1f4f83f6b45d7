"""Cost of ``cosim run --isolate`` per step: each FMU instance in a process of its own (``orchestrator.isolate``).

Runs ``models.ssp`` (five FMUs, h = 1 ms, Gauss-Seidel) in this process with and without isolation, for two
stop times; the per-step cost is the slope (wall time of the longer run minus the shorter, over the extra
steps), so loading, forking and instantiating cancel out. Best of ``--repeat`` runs each. The isolated run costs
one pipe round trip per FMU and step (two context switches, two small pickles); the figure depends on the
machine's scheduler, so it is wall time, not callgrind (which sees one process only). Run from the repository
root after ``make build``: ``.venv/bin/python -m benchmarks.isolate_cost`` (about a minute).
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

from benchmarks.scenario import DEFAULT_SSP
from orchestrator import Simulation, load_ssp


def run_time(ssp: Path, stop: float, isolate: bool, repeat: int) -> tuple[float, int]:
    """Best wall time [s] of ``repeat`` runs to ``stop`` [s], and the number of FMUs."""
    best = float("inf")
    with load_ssp(ssp) as system:
        n_fmus = len(system.components)
        for _ in range(repeat):
            with Simulation(system, reuse=False) as sim:
                t0 = time.perf_counter()
                sim.run(stop_time=stop, keep_array=False, isolate=isolate)
                best = min(best, time.perf_counter() - t0)
    return best, n_fmus


def pipe_round_trip(n: int = 5000) -> float:
    """Seconds per round trip of a small message between this process and a forked child (the floor)."""
    from multiprocessing.connection import Pipe

    a, b = Pipe()
    pid = os.fork()
    if pid == 0:
        a.close()
        try:
            while True:
                b.send_bytes(b.recv_bytes())
        except EOFError:
            os._exit(0)
    b.close()
    t0 = time.perf_counter()
    for _ in range(n):
        a.send_bytes(b"x" * 64)
        a.recv_bytes()
    dt = (time.perf_counter() - t0) / n
    a.close()
    os.waitpid(pid, 0)
    return dt


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ssp", type=Path, default=DEFAULT_SSP)
    parser.add_argument("--short", type=float, default=0.5, help="stop time of the short run [s]")
    parser.add_argument("--long", type=float, default=3.0, help="stop time of the long run [s]")
    parser.add_argument("--step", type=float, default=1e-3, help="the SSP's step [s], to count the steps")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    logging.getLogger("orchestrator").setLevel(logging.ERROR)
    steps = round((args.long - args.short) / args.step)
    per_step = {}
    for isolate in (False, True):
        short, n = run_time(args.ssp, args.short, isolate, args.repeat)
        long, _ = run_time(args.ssp, args.long, isolate, args.repeat)
        per_step[isolate] = (long - short) / steps
        print(f"{'isolated' if isolate else 'in-process':>10}: {per_step[isolate] * 1e6:8.1f} us per step "
              f"({short:.3g} s to {args.short:g} s, {long:.3g} s to {args.long:g} s; {n} FMUs)")  # fmt: skip
    extra = per_step[True] - per_step[False]
    print(f"pipe round trip to a forked child: {pipe_round_trip() * 1e6:.1f} us (load average "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores)")  # fmt: skip
    print(f"--isolate costs {extra * 1e6:.1f} us per step, {extra / n * 1e6:.1f} us per FMU and step "
          f"({per_step[True] / per_step[False]:.2f}x)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
