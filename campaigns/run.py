"""Run a campaign: sweeps and Monte Carlo over any parameters of an SSP, from one core to a Dask cluster.

Each run is a full co-simulation of the SSP with its own parameter values; its metrics (the campaign's plug-in,
:mod:`campaigns.metrics`) are computed in the worker and written, with the parameters and a status, to one
table. Python API::

    from campaigns.run import CampaignOptions, run_campaign
    from campaigns.spec import CampaignSpec, Distribution, Variant

    spec = CampaignSpec(
        "montecarlo",
        distributions=(Distribution("plant.k_I", "uniform", -0.3, 0.3),),
        samples=200, seed=1,
        variants=(Variant("IFNTSM-ESO", (("controller.law", "2"),)), Variant("NTSM-ESO", (("controller.law", "0"),))),
    )
    res = run_campaign("models.ssp", spec, "mc/", CampaignOptions(jobs=2))
    res.table          # mc/runs.csv, one row per (sample, variant), sorted by run_id
    res.summary.text   # mc/summary.md

``spec.metrics`` (default ``auto``) names the metrics plug-in. The folder layout and the guarantees (nothing lost,
resume, byte-identical tables) are in :mod:`campaigns.store`; executors in :mod:`campaigns.executor` and
:mod:`campaigns.cluster` (chosen by :func:`make_executor`); the CLI in :mod:`campaigns.cli`.
"""

from __future__ import annotations

import hashlib
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

from orchestrator import ValidationError, load_ssp, make_grid, parameter_layers

from .checkpoint import AUTO as AUTO_CHECKPOINT
from .checkpoint import CheckpointChoice, checkpoint_for
from .errors import CampaignError
from .executor import LocalExecutor
from .metrics import AUTO, check_metric_names, choose_plugin, load_plugin
from .spec import CampaignSpec, Requirement, RunSpec, resolve_spec
from .store import CampaignFolder
from .summary import Summary, write_summary
from .worker import RunTask, WorkerConfig, load_sets

STATUSES = ("ok", "failed", "timeout")


class Progress(Protocol):
    """What a campaign reports while it runs (the CLI's progress bar implements it)."""

    def start(self, total: int, done: int, counts: Counter) -> None: ...

    def update(self, record: dict) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class CampaignOptions:
    """How to run a campaign (nothing here changes its results, except ``timeout``).

    Attributes
    ----------
    jobs : int, optional
        Worker processes (local) or LocalCluster workers; default: the usable cores.
    scheduler : str, optional
        ``None``: local processes; ``"local"``: a Dask LocalCluster; ``"tcp://host:8786"``: a Dask cluster.
    timeout : float, optional
        Wall-clock limit per run [s]; the run is recorded as ``timeout``.
    series : bool
        Also keep each run's full time series (every output) in ``series/<run_id>.csv``.
    resume, retry_failed, overwrite : bool
        Continue the campaign in the folder (``retry_failed``: also re-run failed and timed-out runs);
        replace the campaign in the folder.
    requires : tuple of Requirement
        Limits whose pass rate the summary gives.
    worst_by : str, optional
        Metric ranking the worst cases (default: the first focus metric).
    focus : tuple of str
        Metrics of the scatter plot and the comparison table (default: the required ones, else the metrics
        plug-in's choice).
    plots : bool
        Write the PNG figures.
    progress : Progress, optional
    checkpoint : CheckpointChoice
        Start each run from its variant's checkpoint where the FMUs say the sampled parameters act only later
        (default), at a time the user gives, or never (:mod:`campaigns.checkpoint`; the results are the same).
    """

    jobs: int | None = None
    scheduler: str | None = None
    timeout: float | None = None
    series: bool = False
    resume: bool = False
    retry_failed: bool = False
    overwrite: bool = False
    requires: tuple[Requirement, ...] = ()
    worst_by: str | None = None
    focus: tuple[str, ...] = ()
    plots: bool = True
    progress: Progress | None = None
    checkpoint: CheckpointChoice = AUTO_CHECKPOINT


@dataclass
class CampaignResult:
    """What :func:`run_campaign` did; ``summary`` is None when the campaign did not finish."""

    spec: CampaignSpec
    folder: Path
    table: Path
    counts: Counter
    n_runs: int
    ran: int
    wall_time: float
    executor: str
    summary: Summary | None = None
    parquet: Path | None = None
    statuses: dict[int, str] = field(default_factory=dict)
    checkpoint: str = ""  # one line: where the runs started from a checkpoint, or why not

    @property
    def complete(self) -> bool:
        return sum(self.counts.values()) == self.n_runs


def inputs_digest(ssp: str | Path, parameter_sets: tuple[str, ...] = ()) -> str:
    """SHA-256 over the SSP (a file, or every file of an SSP folder) and the external ``.ssv`` files."""
    h = hashlib.sha256()
    p = Path(ssp)
    root = p.parent if p.suffix == ".ssd" else p
    files = sorted(q for q in root.rglob("*") if q.is_file()) if root.is_dir() else [root]
    files += [Path(s) for s in parameter_sets if not s.startswith("scenario:") and Path(s).is_file()]
    for f in files:
        h.update(str(f.relative_to(root) if root in f.parents else f.name).encode() + b"\0")
        h.update(f.read_bytes())
    return h.hexdigest()


def make_executor(scheduler: str | None, jobs: int | None):
    """``None``: local worker processes; ``"local"`` or an address: Dask (:mod:`campaigns.cluster`).

    The factory lives here, above both executors, so that neither imports the other; Dask is imported only when
    asked for (the ``cluster`` extra is optional). Both are context managers: ``with executor:`` is a session whose
    workers outlive each ``map`` (for a caller mapping many batches, as the worst-case search); a campaign makes
    one ``map`` and needs none.
    """
    if scheduler is None:
        return LocalExecutor(jobs)
    try:
        from .cluster import DaskExecutor
    except ImportError as exc:
        if exc.name not in ("distributed", "dask"):
            raise
        raise CampaignError("--scheduler needs Dask distributed: pip install 'ifntsm-cosim[cluster]'") from None
    return DaskExecutor(scheduler, jobs)


def prepare_spec(ssp: str | Path, spec: CampaignSpec, metrics_used: Sequence[tuple[str, str]] = ()) -> CampaignSpec:
    """Check ``spec`` against the SSP (names, time grid, fixed and variant values, metrics plug-in, the metric
    names ``metrics_used`` as ``(option, name)``); return it resolved (qualified names, sampled types, the
    plug-in chosen for ``auto``, the SSP's digest)."""
    if not Path(ssp).exists():
        raise CampaignError(f"{ssp}: no such SSP file or folder")
    with load_ssp(ssp, parameter_sets=load_sets(spec.parameter_sets)) as system:
        spec = resolve_spec(spec, system)
        spec = replace(spec, metrics=choose_plugin(spec.metrics, set(system.variable_names())))
        check_metric_names(load_plugin(spec.metrics), system.variable_names(), metrics_used)
        exp = system.experiment
        stop = spec.stop_time if spec.stop_time is not None else exp.stop
        step = spec.step if spec.step is not None else exp.step
        if stop is None or step is None:
            raise CampaignError(
                f"{system.label}: no {'stop time' if stop is None else 'step'}; give --stop-time/--step"
            )
        make_grid(exp.start or 0.0, stop, step, None)
        for v in spec.variants:
            values = {**dict(spec.params), **dict(v.params)}
            try:
                system.resolve_parameters(parameter_layers(system.root, (), values))
            except ValidationError as exc:
                where = f"variant '{v.label}'" if v.params else "--param"
                raise CampaignError(f"{where}: {'; '.join(exc.problems)}") from None
    return replace(spec, ssp_sha256=inputs_digest(ssp, spec.parameter_sets))


def _metrics_used(o: CampaignOptions) -> list[tuple[str, str]]:
    """The metric names the options refer to, with the option that names each (checked before the first run)."""
    used = [("--require", q.metric) for q in o.requires] + [("--plot-metric", m) for m in o.focus]
    return used + ([("--worst-by", o.worst_by)] if o.worst_by else [])


def _finished(rec: dict | None, retry_failed: bool) -> bool:
    return rec is not None and (rec["status"] == "ok" or not retry_failed)


def _journal_record(out: dict, run: RunSpec) -> dict:
    return {
        "run_id": run.run_id,
        "sample": run.sample,
        "variant": run.variant,
        "status": out["status"],
        "error": out["error"],
        "wall_time": out.get("wall_time", 0.0),
        "cpu_time": out.get("cpu_time", 0.0),
        "worker": out.get("worker", ""),
        "metrics": out.get("metrics") or {},
    }


def campaign_checkpoint(ssp: str | Path, spec: CampaignSpec, choice: CheckpointChoice = AUTO_CHECKPOINT):
    """``(CheckpointPlan or None, one line)`` of a resolved campaign: the sampled parameters set after the
    checkpoint, one checkpoint per variant (:mod:`campaigns.checkpoint`)."""
    groups = [{**dict(spec.params), **dict(v.params)} for v in spec.variants]
    return checkpoint_for(
        ssp, load_sets(spec.parameter_sets), spec.sampled_names, groups, spec.stop_time, spec.step, choice
    )


def _worker_config(ssp: str | Path, spec: CampaignSpec, folder: CampaignFolder, options: CampaignOptions):
    if options.series:
        folder.series_dir.mkdir(exist_ok=True)
    return WorkerConfig(
        ssp=str(Path(ssp).resolve()),
        digest=spec.ssp_sha256,
        parameter_sets=spec.parameter_sets,
        fixed=spec.params,
        stop_time=spec.stop_time,
        step=spec.step,
        timeout=options.timeout,
        series_dir=str(folder.series_dir.resolve()) if options.series else None,
        envelope_interval=spec.envelope_interval,
        metrics=spec.metrics,
    )


def _open_folder(output_dir: str | Path, spec: CampaignSpec, options: CampaignOptions) -> CampaignFolder:
    folder = CampaignFolder(output_dir)
    try:
        if options.resume:
            folder.reopen(spec)
        else:
            folder.create(spec, options.overwrite)
    except BaseException:
        folder.unlock()
        raise
    return folder


def run_campaign(
    ssp: str | Path, spec: CampaignSpec, output_dir: str | Path, options: CampaignOptions = CampaignOptions()
) -> CampaignResult:
    """Run (or continue) a campaign; the table is rewritten even when interrupted (KeyboardInterrupt passes).

    Resuming with ``spec.metrics == "auto"`` takes the plug-in stored in the folder, as the seed is.
    """
    if options.resume and spec.metrics == AUTO:
        spec = replace(spec, metrics=CampaignFolder(output_dir).stored_metrics() or AUTO)
    spec = prepare_spec(ssp, spec, _metrics_used(options))
    checkpoint = campaign_checkpoint(ssp, spec, options.checkpoint)  # a refused --checkpoint-time writes nothing
    executor = make_executor(options.scheduler, options.jobs)  # before any file: a bad --scheduler writes nothing
    folder = _open_folder(output_dir, spec, options)  # locked: a second process working here is refused
    try:
        return _run_locked(spec, folder, executor, ssp, options, checkpoint)
    finally:
        folder.unlock()


def _run_locked(
    spec: CampaignSpec, folder: CampaignFolder, executor, ssp, options: CampaignOptions, checkpoint: tuple
) -> CampaignResult:
    """The body of :func:`run_campaign`, with the folder locked; ``checkpoint``: :func:`campaign_checkpoint`."""
    runs = spec.runs()
    by_id = {r.run_id: r for r in runs}
    records = folder.read_journal()
    todo = [r for r in runs if not _finished(records.get(r.run_id), options.retry_failed)]
    config = replace(_worker_config(ssp, spec, folder, options), checkpoint=checkpoint[0])
    progress = options.progress
    if progress is not None:
        progress.start(len(runs), len(runs) - len(todo), Counter(r["status"] for r in records.values()))
    t0, ran = time.perf_counter(), 0
    try:
        tasks = [RunTask(r.run_id, {**r.variant_params, **r.values}) for r in todo]
        for out in executor.map(config, tasks):
            rec = _journal_record(out, by_id[out["run_id"]])
            folder.record(rec, out.get("attitude"))
            ran += 1
            if progress is not None:
                progress.update(rec)
    finally:
        folder.close()
        if progress is not None:
            progress.close()
        records = folder.read_journal()  # the table is a function of the journal only, whatever happened
        folder.write_table(spec, runs, records)
    res = CampaignResult(
        spec=spec,
        folder=folder.path,
        table=folder.table_path,
        counts=Counter(records[r.run_id]["status"] for r in runs if r.run_id in records),
        n_runs=len(runs),
        ran=ran,
        wall_time=time.perf_counter() - t0,
        executor=executor.label,
        parquet=folder.parquet_path if folder.parquet_path.is_file() else None,
        statuses={i: rec["status"] for i, rec in records.items()},
        checkpoint=checkpoint[1],
    )
    if res.complete:
        res.summary = _summarize(folder, spec, runs, records, options)
    return res


def _summarize(
    folder: CampaignFolder, spec: CampaignSpec, runs: list[RunSpec], records: dict[int, dict], options: CampaignOptions
) -> Summary:
    """summary.md and the figures, the focus metrics defaulting to the metrics plug-in's."""
    plugin = load_plugin(spec.metrics)
    o = options
    return write_summary(
        folder,
        spec,
        runs,
        records,
        o.requires,
        o.worst_by,
        o.focus,
        o.plots,
        default_focus=plugin.default_focus,
        describe=plugin.describe,
    )
