"""Worst-case search over a box of parameters (``cosim worstcase``): differential evolution driving the campaign
executors, every evaluation journaled so that an interrupted search resumes where it stopped.

The objective is one metric of the campaign's metrics plug-in, maximized over ``lo <= x_i <= hi``. Global
method: :func:`scipy.optimize.differential_evolution` with ``updating="deferred"`` and ``workers=`` a map over
the campaign executors (local worker processes or Dask), so each generation's population runs in parallel. It is
derivative-free, handles a non-smooth objective (peaks, settling times, limits) and needs nothing but
evaluations, which is what a co-simulation gives; ``polish`` (a local gradient search) is off: it would evaluate
one point at a time outside the executors.

The whole search (corners and every generation) is one executor session (``with executor:``): the worker
processes, their loaded SSP, FMU instances and shared-prefix checkpoint serve every generation instead of being
started again for each one (:mod:`campaigns.executor`); which worker runs an evaluation never changes its value.

Resume: a search with the same spec is deterministic (seeded population, the same values fed back), so
evaluation ``i`` of a resumed search is evaluation ``i`` of the interrupted one. Evaluations found in the journal
with the same parameter values are taken from it instead of being run again; one with other values means the
search is not the same any more and is refused.

Failed runs (an FMU error, NaN, a metric that cannot be computed) are kept and reported; the optimizer gives them
the energy ``+inf`` (never chosen as the worst), so the worst point found is always a run that completed.

Folder layout (``output_dir``): ``search.json`` (the spec), ``journal.jsonl`` (one line per evaluation, written
by :class:`campaigns.store.CampaignFolder`, flushed and fsynced), ``evaluations.csv`` (rebuilt from the journal,
sorted by evaluation index) and ``worst.json`` (the result).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from campaigns.checkpoint import AUTO as AUTO_CHECKPOINT
from campaigns.checkpoint import CheckpointChoice, checkpoint_for
from campaigns.errors import CampaignError
from campaigns.run import make_executor, prepare_spec
from campaigns.spec import CampaignSpec, Distribution
from campaigns.store import CampaignFolder, write_atomic
from campaigns.worker import RunTask, WorkerConfig, load_sets

SEARCH_FORMAT = 1
CORNER_LIMIT = 10  # parameters: 2**10 = 1024 corner runs at most


@dataclass(frozen=True)
class Bound:
    """One searched parameter ``name`` (``component.variable``, SI units) on ``[lo, hi]``."""

    name: str
    lo: float
    hi: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "lo", float(self.lo))
        object.__setattr__(self, "hi", float(self.hi))
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)) or self.lo >= self.hi:
            raise CampaignError(f"--over {self.name}={self.lo:g},{self.hi:g}: give finite bounds with lo < hi")


@dataclass(frozen=True)
class SearchSpec:
    """A worst-case search (plain data, stored as ``search.json`` and compared on resume).

    Attributes
    ----------
    metric : str
        The maximized metric (a name the metrics plug-in returns).
    bounds : tuple of Bound
    evaluations : int
        Budget of differential-evolution evaluations (corners not included).
    seed : int
        Seed of the population (``numpy.random.default_rng`` inside scipy).
    popsize : int
        Population size multiplier (scipy's ``popsize``: ``popsize * len(bounds)`` members), 0: chosen from the
        budget (:func:`de_plan`).
    corners : bool
        Also evaluate every corner of the box (``2**len(bounds)`` runs) before the search.
    params : tuple of (str, str)
        Values set in every run (``--param``), text.
    parameter_sets : tuple of str
    stop_time, step : float, optional
    metrics : str
        The metrics plug-in (as ``cosim montecarlo --metrics``).
    ssp_sha256 : str
    """

    metric: str
    bounds: tuple[Bound, ...]
    evaluations: int = 200
    seed: int = 1
    popsize: int = 0
    corners: bool = False
    params: tuple[tuple[str, str], ...] = ()
    parameter_sets: tuple[str, ...] = ()
    stop_time: float | None = None
    step: float | None = None
    metrics: str = "auto"
    ssp_sha256: str = ""
    format: int = field(default=SEARCH_FORMAT)

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.bounds]

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> SearchSpec:
        d = json.loads(text)
        if d.get("format") != SEARCH_FORMAT:
            raise CampaignError(f"worst-case search format {d.get('format')!r} is not {SEARCH_FORMAT}")
        d["bounds"] = tuple(Bound(**b) for b in d["bounds"])
        d["params"] = tuple(map(tuple, d["params"]))
        d["parameter_sets"] = tuple(d["parameter_sets"])
        return cls(**d)


@dataclass(frozen=True)
class SearchOptions:
    """How to run a search (nothing here changes its result except ``timeout``)."""

    jobs: int | None = None
    scheduler: str | None = None
    timeout: float | None = None
    resume: bool = False
    overwrite: bool = False
    compare: str | None = None  # a campaign folder whose runs.csv worst is compared
    compare_variant: str | None = None
    checkpoint: CheckpointChoice = AUTO_CHECKPOINT  # every evaluation from the shared prefix where derivable


@dataclass
class SearchResult:
    """What :func:`run_worstcase` found (values in the metric's own unit; ``x`` in SI as the variables)."""

    metric: str
    worst_value: float
    worst_x: dict[str, float]
    worst_index: int
    evaluations: int
    failed: int
    ran: int
    corner_value: float | None = None
    corner_x: dict[str, float] | None = None
    campaign_value: float | None = None
    campaign_x: dict[str, float] | None = None
    campaign_run: int | None = None
    de_message: str = ""
    folder: Path = Path()
    checkpoint: str = ""  # where the evaluations started from a checkpoint, or why not (not in worst.json)

    def to_json(self) -> str:
        d = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items() if k != "checkpoint"}
        return json.dumps(d, indent=2, sort_keys=True, default=float) + "\n"

    def text(self) -> str:
        """A few lines for the terminal and the report."""
        lines = [
            f"worst {self.metric} found: {self.worst_value:.6g} at {_point(self.worst_x)} "
            f"(evaluation {self.worst_index} of {self.evaluations}, {self.failed} failed, {self.ran} run now)"
        ]
        if self.corner_value is not None:
            lines.append(f"worst box corner: {self.corner_value:.6g} at {_point(self.corner_x or {})}")
        if self.campaign_value is not None:
            lines.append(
                f"sampled campaign's worst: {self.campaign_value:.6g} at {_point(self.campaign_x or {})} "
                f"(run {self.campaign_run})"
            )
        ref = [v for v in (self.corner_value, self.campaign_value) if v is not None]
        if ref:
            best = max(ref)
            verdict = "worse than" if self.worst_value > best else "not worse than"
            lines.append(f"the search's worst is {verdict} the corners/sample ({self.worst_value - best:+.3g})")
        return "\n".join(lines)


def _point(x: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.6g}" for k, v in x.items())


def de_plan(evaluations: int, n: int, popsize: int = 0) -> tuple[int, int]:
    """``(popsize, maxiter)`` of scipy's differential evolution spending at least ``evaluations`` runs (less than
    one generation more) over ``n`` parameters: ``popsize * n * (maxiter + 1)`` evaluations (the initial
    population, then one per generation; fewer if every member ends equal).

    ``popsize`` 0 chooses 15 (scipy's default) when the budget allows at least 4 generations, else the largest
    multiplier giving 4 (at least 5 members in all).
    """
    if evaluations < 1 or n < 1:
        raise CampaignError("a worst-case search needs --evaluations >= 1 and at least one --over")
    if popsize <= 0:
        popsize = max(math.ceil(5 / n), min(15, evaluations // (4 * n)))
    maxiter = max(0, math.ceil(evaluations / (popsize * n)) - 1)
    return popsize, maxiter


def corners(bounds: Sequence[Bound]) -> list[list[float]]:
    """Every corner of the box, shape (2**n, n), the first parameter varying slowest."""
    if len(bounds) > CORNER_LIMIT:
        raise CampaignError(f"--corners: {len(bounds)} parameters give 2**{len(bounds)} runs; at most {CORNER_LIMIT}")
    return [list(p) for p in itertools.product(*((b.lo, b.hi) for b in bounds))]


# -------------------------------------------------------------------------------------------- evaluator


class Evaluator:
    """Runs batches of points through a campaign executor, journaling each evaluation (index, values, metric).

    Also the ``workers=`` map of scipy's differential evolution: ``evaluator(func, points)`` ignores ``func``
    (the objective is the journaled co-simulation) and returns the energies ``-metric`` (``+inf`` on failure).
    """

    def __init__(self, spec: SearchSpec, folder: CampaignFolder, executor, config: WorkerConfig):
        self.spec = spec
        self.folder = folder
        self.executor = executor
        self.config = config
        self.records = folder.read_journal()
        self.next_index = 0
        self.ran = 0

    def __call__(self, func, points: Iterable) -> list[float]:
        return [-v if math.isfinite(v) else math.inf for v in self.evaluate([list(p) for p in points])]

    def evaluate(self, points: list[list[float]]) -> list[float]:
        """The metric at each point (``nan`` for a failed run), in order; runs only those not journaled."""
        indices = list(range(self.next_index, self.next_index + len(points)))
        self.next_index += len(points)
        todo = []
        for i, p in zip(indices, points, strict=True):
            values = dict(zip(self.spec.names, (float(v) for v in p), strict=True))
            rec = self.records.get(i)
            if rec is not None and rec.get("x") != values:
                raise CampaignError(
                    f"{self.folder.path}: evaluation {i} in the journal is at another point; the search is not the "
                    "same any more (scipy version?): use another --output-dir or --overwrite"
                )
            if rec is None:
                todo.append(RunTask(i, values))
        asked = {t.run_id: t.params for t in todo}
        for out in self.executor.map(self.config, todo):
            i = out["run_id"]
            rec = {
                "run_id": i,
                "x": asked[i],
                "status": out["status"],
                "error": out["error"],
                "value": _metric(out, self.spec.metric),
                "wall_time": out.get("wall_time", 0.0),
                "cpu_time": out.get("cpu_time", 0.0),
                "worker": out.get("worker", ""),
            }
            self.folder.record(rec, None)
            self.records[i] = rec
            self.ran += 1
        return [_value(self.records[i]) for i in indices]


def _metric(out: dict, metric: str) -> float | None:
    if out["status"] != "ok":
        return None
    v = (out.get("metrics") or {}).get(metric)
    return None if v is None else float(v)


def _value(rec: dict) -> float:
    v = rec.get("value")
    return float("nan") if v is None or rec["status"] != "ok" else float(v)


# ------------------------------------------------------------------------------------------------ search


def _prepare(ssp: str | Path, spec: SearchSpec) -> tuple[SearchSpec, WorkerConfig]:
    """Check the names, the time grid and the plug-in against the SSP; the worker configuration."""
    probe = CampaignSpec(
        "montecarlo",
        distributions=tuple(Distribution(b.name, "uniform", b.lo, b.hi) for b in spec.bounds),
        samples=1,
        params=spec.params,
        parameter_sets=spec.parameter_sets,
        stop_time=spec.stop_time,
        step=spec.step,
        metrics=spec.metrics,
    )
    resolved = prepare_spec(ssp, probe, [("--maximize", spec.metric)])
    names = resolved.sampled_names
    bounds = tuple(Bound(n, b.lo, b.hi) for n, b in zip(names, spec.bounds, strict=True))
    spec = replace(spec, bounds=bounds, metrics=resolved.metrics, ssp_sha256=resolved.ssp_sha256)
    config = WorkerConfig(
        ssp=str(Path(ssp).resolve()),
        digest=spec.ssp_sha256,
        parameter_sets=spec.parameter_sets,
        fixed=spec.params,
        stop_time=spec.stop_time,
        step=spec.step,
        envelope_interval=None,
        metrics=spec.metrics,
    )
    return spec, config


def _open(output_dir: str | Path, spec: SearchSpec, options: SearchOptions) -> CampaignFolder:
    folder = CampaignFolder(output_dir)
    folder.lock()
    path = folder.path / "search.json"
    try:
        if options.resume:
            if not path.is_file():
                raise CampaignError(f"{folder.path}: no search to resume (no search.json); start it without --resume")
            stored = SearchSpec.from_json(path.read_text())
            if stored != spec:
                diff = [k for k, v in asdict(stored).items() if v != asdict(spec)[k]]
                raise CampaignError(f"{folder.path} holds a search with a different {', '.join(diff)}")
        else:
            if path.exists() or folder.journal_path.exists():
                if not options.overwrite:
                    raise CampaignError(
                        f"{folder.path} already holds a search: continue it with --resume, replace it with "
                        "--overwrite, or choose another --output-dir"
                    )
                for name in ("search.json", "journal.jsonl", "evaluations.csv", "worst.json"):
                    (folder.path / name).unlink(missing_ok=True)
            write_atomic(path, spec.to_json())
    except BaseException:
        folder.unlock()
        raise
    return folder


def run_worstcase(
    ssp: str | Path, spec: SearchSpec, output_dir: str | Path, options: SearchOptions = SearchOptions()
) -> SearchResult:
    """Maximize ``spec.metric`` over ``spec.bounds`` (see the module docstring); write and return the result.

    The journal keeps every evaluation; ``evaluations.csv`` is rewritten even when interrupted.
    """
    from scipy.optimize import differential_evolution

    spec, config = _prepare(ssp, spec)
    plan, note = checkpoint_for(
        ssp, load_sets(spec.parameter_sets), spec.names, [dict(spec.params)], spec.stop_time, spec.step,
        options.checkpoint,
    )  # fmt: skip
    config = replace(config, timeout=options.timeout, checkpoint=plan)
    executor = make_executor(options.scheduler, options.jobs)
    folder = _open(output_dir, spec, options)
    try:
        with executor:  # one session: the same workers (SSP loaded, checkpoint saved) for corners and generations
            ev = Evaluator(spec, folder, executor, config)
            corner_pts = corners(spec.bounds) if spec.corners else []
            corner_vals = ev.evaluate(corner_pts) if corner_pts else []
            popsize, maxiter = de_plan(spec.evaluations, len(spec.bounds), spec.popsize)
            res = differential_evolution(
                lambda x: 0.0,  # never called: the map evaluates (see Evaluator)
                [(b.lo, b.hi) for b in spec.bounds],
                popsize=popsize,
                maxiter=maxiter,
                tol=0.0,
                seed=spec.seed,
                polish=False,
                init="latinhypercube",
                updating="deferred",
                workers=ev,
            )
        result = _result(spec, ev, corner_pts, corner_vals, str(res.message))
    finally:
        folder.close()
        _write_table(folder, spec, folder.read_journal())
        folder.unlock()
    if options.compare:
        _compare(result, Path(options.compare), spec, options.compare_variant)
    result.folder, result.checkpoint = folder.path, note
    write_atomic(folder.path / "worst.json", result.to_json())
    return result


def _result(spec: SearchSpec, ev: Evaluator, pts: list, vals: list[float], message: str) -> SearchResult:
    recs = [ev.records[i] for i in sorted(ev.records) if i < ev.next_index]
    ok = [r for r in recs if math.isfinite(_value(r))]
    if not ok:
        raise CampaignError(f"no evaluation of the search gave {spec.metric}: every run failed (see evaluations.csv)")
    best = max(ok, key=lambda r: (_value(r), -r["run_id"]))
    out = SearchResult(
        metric=spec.metric,
        worst_value=_value(best),
        worst_x=best["x"],
        worst_index=best["run_id"],
        evaluations=len(recs),
        failed=len(recs) - len(ok),
        ran=ev.ran,
        de_message=message,
    )
    finite = [(v, p) for v, p in zip(vals, pts, strict=True) if math.isfinite(v)]
    if finite:
        v, p = max(finite, key=lambda vp: vp[0])
        out.corner_value, out.corner_x = v, dict(zip(spec.names, p, strict=True))
    return out


def campaign_worst(table: Path, metric: str, names: Sequence[str], variant: str | None = None):
    """``(value, {name: value}, run_id)`` of the largest ``metric`` among the ok runs of a campaign's runs.csv."""
    if not table.is_file():
        raise CampaignError(f"{table}: no campaign table to compare with")
    with open(table, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok" and (variant is None or r["variant"] == variant)]
    rows = [r for r in rows if r.get(metric) not in (None, "") and math.isfinite(float(r[metric]))]
    if not rows:
        raise CampaignError(f"{table}: no ok run with {metric}{f' in variant {variant}' if variant else ''}")
    r = max(rows, key=lambda r: float(r[metric]))
    return float(r[metric]), {n: float(r[n]) for n in names if r.get(n) not in (None, "")}, int(r["run_id"])


def _compare(result: SearchResult, folder: Path, spec: SearchSpec, variant: str | None) -> None:
    table = folder / "runs.csv" if folder.is_dir() else folder
    result.campaign_value, result.campaign_x, result.campaign_run = campaign_worst(
        table, spec.metric, spec.names, variant
    )


def _write_table(folder: CampaignFolder, spec: SearchSpec, records: dict[int, dict]) -> None:
    cols = ["evaluation", *spec.names, "status", "error", spec.metric, "wall_time"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for i in sorted(records):
        r = records[i]
        v = r.get("value")
        w.writerow(
            [
                i,
                *(repr(r["x"][n]) for n in spec.names),
                r["status"],
                r["error"],
                "" if v is None else repr(v),
                repr(r.get("wall_time", 0.0)),
            ]
        )
    write_atomic(folder.path / "evaluations.csv", buf.getvalue())


def as_array(x: dict[str, float], names: Sequence[str]) -> np.ndarray:
    """The point ``x`` as a vector in the order of ``names``, shape (n,)."""
    return np.array([x[n] for n in names], dtype=float)
