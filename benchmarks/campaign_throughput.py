"""Campaign throughput (runs per minute) and parallel efficiency of 1 vs 2 local workers (target >= 90 %).

Each run is the paper's 15 s scenario (IFNTSM-ESO, +30 % uncertainty from 5 s) with one plant.k_I value of a
sweep, so every run is a distinct full co-simulation; the time includes starting the workers and writing the
table, i.e. what a user waits for. Efficiency = (wall with 1 worker) / (2 x wall with 2 workers).

    .venv/bin/python -m benchmarks.campaign_throughput --runs 12 [--repeat 2] [--dask] [--ssp models.ssp]

Run it on an otherwise idle machine: other processes on the same cores show up as lost efficiency. ``overhead``
is the wall time not spent in runs (wall - runs x s/run / workers): starting the workers, checking the SSP,
writing the table; it is what the campaign machinery itself costs. ``cpu s/run`` below ``s/run`` means the
workers waited for a core (other load). With ``--repeat`` the fastest repetition counts.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
from pathlib import Path

import numpy as np

from campaigns.run import CampaignOptions, run_campaign
from campaigns.spec import CampaignSpec, GridAxis

REPO = Path(__file__).resolve().parents[1]


def measure(ssp: Path, runs: int, stop_time: float, jobs: int, scheduler: str | None):
    """(wall [s] of the campaign, mean wall and CPU time [s] of one run, table bytes)."""
    spec = CampaignSpec(
        "sweep", grid=(GridAxis("plant.k_I", tuple(np.linspace(-0.3, 0.3, runs))),), stop_time=stop_time
    )
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as d:
        res = run_campaign(ssp, spec, d, CampaignOptions(jobs=jobs, scheduler=scheduler, plots=False))
        if res.counts["ok"] != runs:
            raise SystemExit(f"benchmark runs failed: {dict(res.counts)}")
        with open(Path(d) / "timings.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        wall = float(np.mean([float(r["wall_time"]) for r in rows]))
        cpu = float(np.mean([float(r["cpu_time"]) for r in rows]))
        return res.wall_time, wall, cpu, res.table.read_bytes()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ssp", type=Path, default=REPO / "models.ssp")
    p.add_argument("--runs", type=int, default=12, help="runs per measurement (default 12)")
    p.add_argument("--stop-time", type=float, default=15.0)
    p.add_argument("--repeat", type=int, default=1, help="repetitions per executor; the fastest counts")
    p.add_argument("--dask", action="store_true", help="also measure a Dask LocalCluster of 2 workers")
    args = p.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.runs} runs of {args.stop_time:g} s, {os.cpu_count()} cores, load average {load:.2f} at start")
    print(f"{'executor':<24} {'wall s':>8} {'runs/min':>9} {'s/run':>7} {'cpu s/run':>10} {'overhead s':>11}")
    rows = {}
    cases = [("1 local worker", 1, None), ("2 local workers", 2, None)]
    if args.dask:
        cases.append(("Dask LocalCluster, 2", 2, "local"))
    for label, jobs, scheduler in cases:
        wall, per_run, cpu, table = min(
            measure(args.ssp, args.runs, args.stop_time, jobs, scheduler) for _ in range(args.repeat)
        )
        rows[label] = (wall, table)
        overhead = wall - args.runs * per_run / jobs
        print(f"{label:<24} {wall:8.2f} {args.runs / wall * 60:9.1f} {per_run:7.2f} {cpu:10.2f} {overhead:11.2f}")
    t1, t2 = rows["1 local worker"][0], rows["2 local workers"][0]
    print(f"parallel efficiency, 2 vs 1 local workers: {100 * t1 / (2 * t2):.1f} % (target >= 90 %)")
    same = len({table for _, table in rows.values()}) == 1
    print(f"tables byte-identical across executors: {same}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.2f} at the end")


if __name__ == "__main__":
    main()
