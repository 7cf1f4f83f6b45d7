"""``cosim reproduce``: every figure and table of Section 4, and a report that sets them beside the paper's.

The runs (:func:`paper_runs`) are the paper's configurations under the main reading (surface error in degrees,
observer fed the achieved moment B U_ach) and under the alternatives (error in radians; observer fed B U_cmd, the
paper's literal eq. 17). They run in a process pool: each worker loads the SSP once and reuses its FMU instances
(``fmi2Reset`` between runs); each run's CSV is written as it goes, so nothing computed is lost on a failure or
an interrupt. Figures, ``metrics.csv`` and ``report.md`` follow (verdicts :mod:`studies.claims`, text
:mod:`studies.report`).

Layout of the output folder (default ``results/paper``)::

    runs/<run>.csv       recorded columns of every run (SI units)
    metrics.csv          every metric of every run (degrees at this boundary, ``_deg``)
    figures/*.png        the paper's figure groups and the alternative readings
    report.md            measured values next to the paper's
"""

from __future__ import annotations

import atexit
import csv
import logging
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator import CosimError

from . import figures
from .analysis import CHANNELS, SURFACES, Timing, run_metrics, timing_from_parameters, to_display
from .scenarios import Run, Scenario

STOP_TIME = 15.0  # s: the paper's pulses end at 8 s; 7 s more show the return and the ESO after the edge
FIGURE_DPI = 80  # 12 figures of about 60 kB: small enough for docs/figures
PLOT_EVERY = 5  # keep every 5th 1 ms sample for figures (metrics use every sample, in the worker)
RECORDED = (
    [f"plant.{ch}" for ch in CHANNELS]
    + [f"command.{ch}_ref" for ch in CHANNELS]
    + [f"plant.D_{ch}" for ch in CHANNELS]
    + [f"eso.D_hat_{ch}" for ch in CHANNELS]
    + [f"plant.{s}" for s in SURFACES]
)


class ReproduceError(CosimError, RuntimeError):
    """The reproduction could not go on (a worker process died); finished runs' CSVs stay on disk."""


# --------------------------------------------------------------------------------------------- the runs


def _block(radians: bool) -> list[Scenario]:
    """The configurations of Section 4 under one error unit (observer fed B U_ach unless said)."""
    S = Scenario
    laws = ("ntsm", "fntsm", "ifntsm")
    out = [S(law, eso=False, plant="nominal", radians=radians) for law in laws]  # Figs 2-4, Table 4, Table 5
    out += [S(law, eso=False, plant="plus", radians=radians) for law in laws]  # Figs 5-7, Table 5 'with'
    out += [S("fntsm_mn", eso=False, plant="nominal", radians=radians)]  # Table 3's FNTSM m, n reading
    out += [S("ifntsm", eso=False, plant="minus", radians=radians)]  # the 5x claim, lower bound
    out += [S("ifntsm", plant=p, radians=radians) for p in ("plus", "minus")]  # Figs 8-10, 13, 16-18
    out += [S("ntsm", plant="plus", radians=radians)]  # Figs 11-12
    out += [S("ifntsm", plant="plus", radians=radians, epsilon=e) for e in (6.0, 10.0)]  # Figs 14-15
    out += [S("ifntsm", plant="nominal", radians=radians, epsilon=e) for e in (6.0, 10.0)]
    out += [S("ifntsm", plant="nominal", radians=radians)]  # epsilon = 20 on the nominal plant
    out += [S("ifntsm", plant=p, radians=radians, eso_input_command=True) for p in ("plus", "minus")]
    return out


def paper_runs() -> list[Run]:
    """Every run ``cosim reproduce`` makes: the degree block, then the radian block (36 runs)."""
    return [s.run() for s in _block(False) + _block(True)]


def claim_runs() -> list[Run]:
    """The runs the default claims need (Table 4 and the 5x / ESO / limits claims, degrees, B U_ach)."""
    S = Scenario
    out = [S(law, eso=False, plant="nominal") for law in ("ntsm", "fntsm", "ifntsm")]
    out += [S("ifntsm", eso=False, plant=p) for p in ("plus", "minus")]
    out += [S("ifntsm", plant=p) for p in ("plus", "minus")]
    return [s.run() for s in out]


# ------------------------------------------------------------------------------------------ execution


@dataclass
class Outcome:
    """What one run gave: metrics (SI, :func:`studies.analysis.run_metrics`), timing, failure, decimated data."""

    run: Run
    metrics: dict[str, float] = field(default_factory=dict)
    wall_time: float = 0.0
    real_time_factor: float = 0.0
    error: str | None = None
    failed_at: float | None = None
    data: np.ndarray | None = None
    csv: Path | None = None
    step: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


_WORKER: dict[str, object] = {}


def _init_worker(ssp: str) -> None:
    """Load the SSP once per worker process; the FMU instances are created at the first run and kept."""
    from orchestrator import Simulation, load_ssp

    # Ctrl-C is the parent's business: it cancels what has not started and lets running runs finish (a
    # KeyboardInterrupt raised inside an FMU's Python code would turn into fmi2Fatal)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("orchestrator").setLevel(logging.ERROR)  # unconnected-input warnings, once per worker
    system = load_ssp(ssp)
    _WORKER.update(system=system, sim=Simulation(system), timing=timing_from_parameters(system.parameters))
    atexit.register(_close_worker)


def _close_worker() -> None:
    sim, system = _WORKER.pop("sim", None), _WORKER.pop("system", None)
    if sim is not None:
        sim.close()
    if system is not None:
        system.close()


def _execute(run: Run, stop_time: float, csv_path: Path | None, variables: Sequence[str] | None) -> Outcome:
    """Run one configuration in this worker; a failing run is an :class:`Outcome` with ``error``, not a crash."""
    from orchestrator import SimulationError

    sim, timing = _WORKER["sim"], _WORKER["timing"]
    outcome = Outcome(run, csv=csv_path)
    try:
        data = sim.run(
            params=run.params_dict(),
            parameter_sets=run.parameter_sets,
            stop_time=stop_time,
            output=csv_path,
            variables=list(variables) if variables else None,
            handle_signals=False,
        )
    except SimulationError as exc:
        data, outcome.error, outcome.failed_at = exc.results, str(exc), exc.time
    except CosimError as exc:  # refused before the first step (a parameter value, say): a result too
        data, outcome.error = None, str(exc)
    outcome.wall_time = sim.info.wall_time
    outcome.real_time_factor = sim.info.real_time_factor
    outcome.step = sim.info.step
    if data is not None and data.size > 1:
        outcome.metrics = run_metrics(data, timing)
        outcome.data = data[::PLOT_EVERY].copy()
    return outcome


def execute_runs(
    ssp: Path,
    runs: Sequence[Run],
    *,
    jobs: int | None = None,
    csv_dir: Path | None = None,
    stop_time: float = STOP_TIME,
    variables: Sequence[str] | None = tuple(RECORDED),
    on_done: Callable[[Outcome, int, int], None] | None = None,
) -> dict[str, Outcome]:
    """Run every ``run`` in ``jobs`` worker processes (default: every core); return name -> :class:`Outcome`.

    ``csv_dir``: each run streams ``<name>.csv`` there. ``on_done(outcome, k, n)`` is called as runs finish.
    Ctrl-C cancels the runs not started yet; finished CSVs stay on disk.
    """
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(runs)))
    if csv_dir is not None:
        Path(csv_dir).mkdir(parents=True, exist_ok=True)
    out: dict[str, Outcome] = {}
    # spawn, not fork: the parent may already hold pythonfmu instances or threads (pytest, a notebook)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_init_worker, initargs=(str(ssp),)) as pool:
        futures = {
            pool.submit(_execute, r, stop_time, Path(csv_dir) / f"{r.name}.csv" if csv_dir else None, variables): r
            for r in runs
        }
        try:
            for k, fut in enumerate(as_completed(futures), 1):
                outcome = fut.result()
                out[outcome.run.name] = outcome
                if on_done is not None:
                    on_done(outcome, k, len(runs))
        except BrokenProcessPool as exc:
            where = f"; the CSVs of the {len(out)} finished runs are in {csv_dir}" if csv_dir else ""
            raise ReproduceError(f"a worker process running {ssp} died ({exc}){where}") from None
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return {r.name: out[r.name] for r in runs}


# ------------------------------------------------------------------------------------------ artefacts


def write_metrics_csv(outcomes: dict[str, Outcome], path: Path) -> Path:
    """One row per run: name, status, wall time, real-time factor and every metric in display units."""
    rows = []
    for name, o in outcomes.items():
        row = {"run": name, "status": "ok" if o.ok else f"failed at t={o.failed_at} s"}
        row.update(wall_time_s=o.wall_time, real_time_factor=o.real_time_factor)
        row.update(to_display(o.metrics))
        rows.append(row)
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return path


FIGURES: dict[str, str] = {
    "laws_nominal": "Figs. 2-4: NTSM, FNTSM, IFNTSM on the nominal plant",
    "ifntsm_uncertain": "Figs. 5-7: IFNTSM (no ESO) with the +-30 % uncertainty from 5 s",
    "ifntsm_eso_uncertain": "Figs. 8-10: IFNTSM-ESO with the +-30 % uncertainty (IFNTSM alone dotted for reference)",
    "eso_laws": "Figs. 11-12: IFNTSM-ESO vs NTSM-ESO, +30 % uncertainty",
    "deflections": "Fig. 13: IFNTSM-ESO surface deflections, +30 % uncertainty",
    "epsilon": "Figs. 14-15: IFNTSM-ESO with epsilon = 6, 10, 20, +30 % uncertainty",
    "disturbance_plus": "Figs. 16-18: D and its ESO estimate, +30 % uncertainty",
    "disturbance_minus": "Figs. 16-18: D and its ESO estimate, -30 % uncertainty",
    "rad_laws_nominal": "Figs. 2-4 with the error in radians",
    "rad_eso_uncertain": "Figs. 5-10 with the error in radians: IFNTSM and IFNTSM-ESO, +30 %",
    "bucmd": "Observer fed B U_cmd (paper's literal eq. 17) vs B U_ach, +30 %, degrees and radians",
    "bucmd_disturbance": "D and the estimate of an ESO fed B U_cmd, degrees, +30 %",
}


def _data(outcomes: dict[str, Outcome], *names: str | tuple[str, str]) -> dict[str, np.ndarray]:
    """Label -> decimated data of the named runs that produced data (failed runs up to their failure).

    A name may be ``(name, label)`` to replace the run's own label in the legend.
    """
    out = {}
    for item in names:
        n, label = item if isinstance(item, tuple) else (item, None)
        o = outcomes.get(n)
        if o is not None and o.data is not None:
            out[(label or o.run.label) + ("" if o.ok else " (failed)")] = o.data
    return out


HOLD = (4.5, 7.95)  # the uncertainty's effect while the pulse is held
SETTLE = (2.0, 7.95)  # the approach to the commanded step
BAND = {"phi": 0.3, "theta": 0.3}  # deg half-height of the settling zoom (the 2 % bands are 0.1 and 0.08 deg)


_LAWS = ("ntsm-nominal", "fntsm-nominal", "ifntsm-nominal")
_ALL = ("phi", "theta", "psi")
# figure key -> (runs, title, channels, zoom window)
ATTITUDE_FIGURES: dict[str, tuple[tuple, str, tuple[str, ...], tuple[float, float] | None]] = {
    "laws_nominal": (_LAWS, FIGURES["laws_nominal"], _ALL, SETTLE),
    "ifntsm_uncertain": (("ifntsm-plus", "ifntsm-minus"), FIGURES["ifntsm_uncertain"], _ALL, HOLD),
    "ifntsm_eso_uncertain": (
        ("ifntsm-eso-plus", "ifntsm-eso-minus", "ifntsm-plus"),
        "Figs. 8-10: IFNTSM-ESO",
        _ALL,
        HOLD,
    ),
    "eso_laws": (("ifntsm-eso-plus", "ntsm-eso-plus"), FIGURES["eso_laws"], ("phi", "theta"), SETTLE),
    "epsilon": (
        (
            ("ifntsm-eso-plus-eps6", "epsilon = 6"),
            ("ifntsm-eso-plus-eps10", "epsilon = 10"),
            ("ifntsm-eso-plus", "epsilon = 20 (Table 3)"),
        ),
        FIGURES["epsilon"],
        ("phi", "theta"),
        SETTLE,
    ),
    "rad_laws_nominal": (tuple(f"{n}-rad" for n in _LAWS), FIGURES["rad_laws_nominal"], _ALL, SETTLE),
    "rad_eso_uncertain": (("ifntsm-plus-rad", "ifntsm-eso-plus-rad"), "IFNTSM vs IFNTSM-ESO, e in rad", _ALL, HOLD),
    "bucmd": (
        ("ifntsm-eso-plus", "ifntsm-eso-plus-bucmd", "ifntsm-eso-plus-rad-bucmd"),
        "ESO fed B U_ach vs B U_cmd",
        _ALL,
        None,
    ),
}


def write_figures(
    outcomes: dict[str, Outcome], fig_dir: Path, delta_max_deg: float = 20.0, dpi: int = FIGURE_DPI
) -> dict[str, Path]:
    """Every figure group of :data:`FIGURES` that has data; key -> PNG path (``dpi``: small enough to commit)."""
    fig_dir = Path(fig_dir)
    written = {}
    for key, (names, title, channels, zoom) in ATTITUDE_FIGURES.items():
        runs = _data(outcomes, *names)
        if runs:
            height = BAND if zoom == SETTLE else None
            written[key] = figures.plot_attitude(
                runs, fig_dir / f"{key}.png", channels, title, zoom, dpi=dpi, zoom_height_deg=height
            )
    for key, name in (
        ("deflections", "ifntsm-eso-plus"),
        ("disturbance_plus", "ifntsm-eso-plus"),
        ("disturbance_minus", "ifntsm-eso-minus"),
        ("bucmd_disturbance", "ifntsm-eso-plus-bucmd"),
    ):
        o = outcomes.get(name)
        if o is None or o.data is None:
            continue
        path = fig_dir / f"{key}.png"
        if key == "deflections":
            written[key] = figures.plot_deflections(o.data, path, FIGURES[key], limit_deg=delta_max_deg, dpi=dpi)
        else:
            written[key] = figures.plot_disturbance(o.data, path, title=FIGURES[key], dpi=dpi)
    return written


# ----------------------------------------------------------------------------------------- top level


@dataclass(frozen=True)
class ReproduceOptions:
    """What ``cosim reproduce`` was asked: SSP, output folder, workers, docs folder, the command line shown."""

    ssp: Path
    output_dir: Path = Path("results/paper")
    jobs: int | None = None
    docs: Path | None = None
    command: str = "cosim reproduce"
    stop_time: float = STOP_TIME


def reproduce(options: ReproduceOptions, log: Callable[[str], None] = print) -> dict[str, Outcome]:
    """Run everything, write CSVs, figures, ``metrics.csv`` and ``report.md`` (and the docs copy); return outcomes."""
    from . import report

    t0 = time.perf_counter()
    out_dir = Path(options.output_dir)
    runs = paper_runs()
    jobs = max(1, min(options.jobs or os.cpu_count() or 1, len(runs)))
    log(f"reproduce: {len(runs)} runs of {options.stop_time:g} s on {jobs} worker(s) -> {out_dir}")

    def done(o: Outcome, k: int, n: int) -> None:
        status = "ok" if o.ok else f"FAILED at t={o.failed_at} s: {o.error}"
        log(f"  [{k:2d}/{n}] {o.run.name}: {status} ({o.wall_time:.1f} s, real-time factor {o.real_time_factor:.2g})")

    outcomes = execute_runs(
        options.ssp, runs, jobs=jobs, csv_dir=out_dir / "runs", stop_time=options.stop_time, on_done=done
    )
    t_runs = time.perf_counter() - t0
    write_metrics_csv(outcomes, out_dir / "metrics.csv")
    figs = write_figures(outcomes, out_dir / "figures", math.degrees(Timing().delta_max))
    meta = report.Meta(
        command=options.command,
        jobs=jobs,
        cores=os.cpu_count() or 1,
        runs_wall=t_runs,
        total_wall=time.perf_counter() - t0,
        stop_time=options.stop_time,
    )
    text = report.render(outcomes, {k: f"figures/{p.name}" for k, p in figs.items()}, meta)
    (out_dir / "report.md").write_text(text)
    log(f"wrote {out_dir / 'report.md'}, {len(figs)} figures, {out_dir / 'metrics.csv'}")
    if options.docs is not None:
        _write_docs(Path(options.docs), text, figs)
        docs = Path(options.docs)
        log(f"wrote {docs / 'reproduction.md'} and {len(figs)} figures in {docs / 'figures'}")
    log(f"reproduce: done in {time.perf_counter() - t0:.1f} s wall ({t_runs:.1f} s of runs)")
    return outcomes


def _write_docs(docs: Path, text: str, figs: dict[str, Path]) -> None:
    """The report as ``docs/reproduction.md`` with the same figures in ``docs/figures`` (same relative links)."""
    (docs / "figures").mkdir(parents=True, exist_ok=True)
    for path in figs.values():
        (docs / "figures" / path.name).write_bytes(path.read_bytes())
    (docs / "reproduction.md").write_text(text)


def append_robustness(options: ReproduceOptions, summary: str) -> None:
    """Add the robustness campaign's comparison table to ``report.md`` (and the docs copy)."""
    text = summary.split("## Comparison of the variants", 1)
    table = text[1].split("\n## ", 1)[0].strip() if len(text) == 2 else ""
    where = Path(options.output_dir) / "robustness" / "summary.md"
    section = [
        "",
        "## Beyond the paper: the whole uncertainty box (`--robustness`)",
        "",
        "The paper tests only the boundary values of the uncertainty. `studies.robustness` also ran a Monte Carlo "
        "(Latin hypercube) over k_I, k_C in [-30, 30] % and a CG offset up to [10, 2, 2] % c_A for IFNTSM-ESO, "
        f"IFNTSM and NTSM-ESO; the full summary is `{where}`.",
        "",
        table,
        "",
    ]
    targets = [Path(options.output_dir) / "report.md"]
    targets += [Path(options.docs) / "reproduction.md"] if options.docs is not None else []
    for path in targets:
        path.write_text(path.read_text() + "\n".join(section))
