"""Campaign throughput (runs per minute), parallel efficiency of 1 vs 2 local workers (target >= 90 %) and the
gain of the shared-prefix checkpoint (target >= 1.4x on the 15 s scenario).

Each run is the paper's 15 s scenario (IFNTSM-ESO, +30 % uncertainty from 5 s) with one plant.k_I value of a
sweep, so every run is a distinct co-simulation; the time includes starting the workers and writing the table,
i.e. what a user waits for. Efficiency = (wall with 1 worker) / (2 x wall with 2 workers). The efficiency rows
run without the checkpoint (``--no-checkpoint``), the last row with it (each worker runs the 5 s every run
shares once, :mod:`campaigns.checkpoint`); its tables must be byte-identical to the others.

``--worstcase N`` also times the robustness study's worst-case search (IFNTSM-ESO over the paper's box, 10 s
runs, corners included) with N evaluations on 2 workers, with and without the checkpoint, and extrapolates the
seconds per evaluation to 2000 evaluations.

    .venv/bin/python -m benchmarks.campaign_throughput --runs 12 [--repeat 2] [--dask] [--worstcase 200]

Run it on an otherwise idle machine: other processes on the same cores show up as lost efficiency. ``overhead``
is the wall time not spent in runs (wall - runs x s/run / workers): starting the workers, checking the SSP,
writing the table; it is what the campaign machinery itself costs. ``cpu s/run`` below ``s/run`` means the
workers waited for a core (other load). With ``--repeat`` the fastest repetition counts.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from campaigns.checkpoint import CheckpointChoice
from campaigns.run import CampaignOptions, run_campaign
from campaigns.spec import CampaignSpec, GridAxis

REPO = Path(__file__).resolve().parents[1]


def measure(ssp: Path, runs: int, stop_time: float, jobs: int, scheduler: str | None, checkpoint: bool = False):
    """(wall [s] of the campaign, mean wall and CPU time [s] of one run, table bytes)."""
    spec = CampaignSpec(
        "sweep", grid=(GridAxis("plant.k_I", tuple(np.linspace(-0.3, 0.3, runs))),), stop_time=stop_time
    )
    choice = CheckpointChoice(enabled=checkpoint)
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as d:
        options = CampaignOptions(jobs=jobs, scheduler=scheduler, plots=False, checkpoint=choice)
        res = run_campaign(ssp, spec, d, options)
        if checkpoint and not res.checkpoint.startswith("checkpoint at"):
            raise SystemExit(f"no checkpoint: {res.checkpoint}")
        if res.counts["ok"] != runs:
            raise SystemExit(f"benchmark runs failed: {dict(res.counts)}")
        with open(Path(d) / "timings.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        wall = float(np.mean([float(r["wall_time"]) for r in rows]))
        cpu = float(np.mean([float(r["cpu_time"]) for r in rows]))
        return res.wall_time, wall, cpu, res.table.read_bytes()


def search_seconds(ssp: Path, evaluations: int, jobs: int, checkpoint: bool) -> tuple[float, int, float]:
    """(wall [s], evaluations made, mean CPU time per evaluation [s]) of the robustness study's worst-case search
    (``studies.robustness_report``)."""
    from studies import box
    from studies.robustness_metrics import PLUGIN_NAME
    from studies.worstcase import Bound, SearchOptions, SearchSpec, run_worstcase

    bounds = tuple(Bound(n, -h, h) for n, h in box.HALF_RANGES.items())
    spec = SearchSpec(
        "peak_err_unc_deg", bounds, evaluations=evaluations, seed=1, corners=True,
        params=box.BOX_VARIANTS[0].params, stop_time=10.0, metrics=PLUGIN_NAME,
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as d:
        options = SearchOptions(jobs=jobs, checkpoint=CheckpointChoice(enabled=checkpoint))
        t0 = time.perf_counter()
        res = run_worstcase(ssp, spec, d, options)
        wall = time.perf_counter() - t0
        with open(Path(d) / "journal.jsonl") as f:
            cpu = [json.loads(line).get("cpu_time", 0.0) for line in f if line.strip()]
        return wall, res.evaluations, float(np.mean(cpu))


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def report_search(ssp: Path, evaluations: int) -> None:
    """The worst-case search with and without the checkpoint on 2 workers, extrapolated to 2000 evaluations."""
    per = {}
    for on in (False, True):
        wall, n, cpu = search_seconds(ssp, evaluations, 2, on)
        per[on] = wall / n
        label = "checkpoint" if on else "no checkpoint"
        print(
            f"worst-case search, {label:<13}: {n} evaluations in {wall:.1f} s on 2 workers = {per[on]:.3f} s each "
            f"(CPU {cpu:.3f} s per evaluation); 2000 would take {2000 * per[on] / 60:.1f} min, "
            f"{2000 * cpu / 2 / 60:.1f} min on 2 idle cores (load average {_load():.2f})"
        )
    print(f"worst-case search, checkpoint gain: {per[False] / per[True]:.2f}x")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ssp", type=Path, default=REPO / "models.ssp")
    p.add_argument("--runs", type=int, default=12, help="runs per measurement (default 12)")
    p.add_argument("--stop-time", type=float, default=15.0)
    p.add_argument("--repeat", type=int, default=1, help="repetitions per executor; the fastest counts")
    p.add_argument("--dask", action="store_true", help="also measure a Dask LocalCluster of 2 workers")
    p.add_argument("--worstcase", type=int, default=0, metavar="N", help="also time an N-evaluation worst-case search")
    args = p.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.runs} runs of {args.stop_time:g} s, {os.cpu_count()} cores, load average {load:.2f} at start")
    print(f"{'executor':<24} {'wall s':>8} {'runs/min':>9} {'s/run':>7} {'cpu s/run':>10} {'overhead s':>11}")
    rows, cpus = {}, {}
    cases = [("1 local worker", 1, None, False), ("2 local workers", 2, None, False)]
    if args.dask:
        cases.append(("Dask LocalCluster, 2", 2, "local", False))
    cases.append(("2 local, checkpoint", 2, None, True))
    for label, jobs, scheduler, ckpt in cases:
        wall, per_run, cpu, table = min(
            measure(args.ssp, args.runs, args.stop_time, jobs, scheduler, ckpt) for _ in range(args.repeat)
        )
        rows[label] = (wall, table)
        cpus[label] = cpu
        overhead = wall - args.runs * per_run / jobs
        print(f"{label:<24} {wall:8.2f} {args.runs / wall * 60:9.1f} {per_run:7.2f} {cpu:10.2f} {overhead:11.2f}")
    t1, t2 = rows["1 local worker"][0], rows["2 local workers"][0]
    print(f"parallel efficiency, 2 vs 1 local workers: {100 * t1 / (2 * t2):.1f} % (target >= 90 %)")
    tc = rows["2 local, checkpoint"][0]
    print(
        f"runs per minute per core: {args.runs / t2 * 30:.1f} without the checkpoint, {args.runs / tc * 30:.1f} "
        f"with it: {t2 / tc:.2f}x (target >= 1.4x); CPU per run {cpus['2 local workers']:.2f} s and "
        f"{cpus['2 local, checkpoint']:.2f} s: {cpus['2 local workers'] / cpus['2 local, checkpoint']:.2f}x"
    )
    same = len({table for _, table in rows.values()}) == 1
    print(f"tables byte-identical across executors and with the checkpoint: {same}")
    print(f"load average {_load():.2f} at the end")
    if args.worstcase:
        report_search(args.ssp, args.worstcase)


if __name__ == "__main__":
    main()
