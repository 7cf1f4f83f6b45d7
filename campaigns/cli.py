"""``cosim sweep`` and ``cosim montecarlo``: campaigns from the command line.

Registered into the ``cosim`` CLI through the ``cosim.commands`` entry point ``campaign`` (``register(sub,
common)``); the one module of :mod:`campaigns` that imports the orchestrator's CLI (its argparse types).
Exit codes as ``cosim run``: 0 done (failed runs are results, listed in the table), 1 a campaign that cannot
start or continue, or in which every run failed, 2 a usage error, 130/143 interrupted (the finished runs are in
the folder: ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import time
from collections import Counter
from pathlib import Path

from orchestrator.cli.types import from_parser, positive_int, positive_number

from .errors import CampaignError
from .metrics import AUTO, UnknownMetric, check_name, known_names
from .spec import (
    CampaignSpec,
    parse_distribution,
    parse_grid,
    parse_param,
    parse_requirement,
    parse_variant,
)

SWEEP_EXAMPLE = """example:
  cosim sweep models.ssp --grid plant.k_I=-0.3:0.3:7 --grid plant.k_C=-0.3,0,0.3 \\
      --variant IFNTSM-ESO:controller.law=2 --variant NTSM-ESO:controller.law=0 \\
      --require "settling_theta<3" --output-dir sweep-kI-kC --jobs 2

Names are component.variable (a bare variable name is accepted when only one component has it).
Output folder: runs.csv (one row per run, sorted by run_id), journal.jsonl, summary.md, *.png.
"""
MONTECARLO_EXAMPLE = """example:
  cosim montecarlo models.ssp --samples 1000 --seed 1 --lhs \\
      --uniform plant.k_I=-0.3,0.3 --uniform plant.k_C=-0.3,0.3 --uniform plant.dx_cg=0,0.78 \\
      --normal plant.dy_cg=0,0.05 --variant controller.law=0 --variant controller.law=2 \\
      --require "settling_theta<3" --require "peak_err_unc_theta_deg<=0.5" --output-dir mc

  on a Dask cluster:   ... --scheduler tcp://scheduler:8786
  after an interrupt:  the same command with --resume
"""


def _common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("ssp", help="SSP as a .ssp zip, a directory with SystemStructure.ssd, or an .ssd file")
    _setting_arguments(p.add_argument_group("what every run sets"))
    _metrics_arguments(p.add_argument_group("what is measured"))
    _execution_arguments(p.add_argument_group("how it runs"))
    _summary_arguments(p.add_argument_group("summary"))


def _setting_arguments(g) -> None:
    g.add_argument(
        "--param",
        action="append",
        default=[],
        type=from_parser(parse_param),
        metavar="COMP.VAR=VALUE",
        help="a value set in every run (repeatable)",
    )
    g.add_argument(
        "--parameter-set",
        action="append",
        default=[],
        metavar="FILE_OR_NAME",
        help="an .ssv file, or the name of one inside the SSP, applied at load (repeatable)",
    )
    g.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME",
        help="the parameter set NAME.ssv inside the SSP (e.g. nominal)",
    )
    g.add_argument(
        "--variant",
        action="append",
        default=[],
        type=from_parser(parse_variant),
        metavar="[LABEL:]COMP.VAR=VALUE[,...]",
        help="a configuration to compare on the same samples (repeatable), e.g. "
        "'NTSM-ESO:controller.law=0,controller.use_eso=1'",
    )
    g.add_argument("--stop-time", type=positive_number, metavar="S", help="default: the SSP's DefaultExperiment")
    g.add_argument("--step", type=positive_number, metavar="S", help="default: the SSP's step annotation")


def _metrics_arguments(m) -> None:
    m.add_argument(
        "--metrics",
        type=from_parser(check_name),
        metavar="NAME",
        help=f"metrics plug-in: {', '.join(known_names())}, or module:attribute (default auto: a plug-in made for "
        "the SSP's outputs, else generic; with --resume: the campaign's own)",
    )


def _execution_arguments(e) -> None:
    e.add_argument("--output-dir", "-o", type=Path, metavar="DIR", help="campaign folder (default <ssp>-<command>)")
    e.add_argument("--jobs", "-j", type=positive_int, metavar="N", help="worker processes (default: cores)")
    e.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="run on Dask: tcp://host:8786, or 'local' for a LocalCluster (pip install '.[cluster]')",
    )
    e.add_argument("--timeout", type=positive_number, metavar="S", help="wall-clock limit per run")
    e.add_argument("--resume", action="store_true", help="continue the campaign in --output-dir")
    e.add_argument("--retry-failed", action="store_true", help="with --resume: run failed/timed-out runs again")
    e.add_argument("--overwrite", action="store_true", help="replace a campaign already in --output-dir")
    e.add_argument("--series", action="store_true", help="keep every run's full time series in series/")
    e.add_argument(
        "--envelope-interval",
        type=float,
        default=0.02,
        metavar="S",
        help="attitude sampling kept for the envelope plot (default 0.02; 0: none)",
    )
    add_checkpoint_arguments(e)


def add_checkpoint_arguments(g) -> None:
    """``--checkpoint-time`` and ``--no-checkpoint`` (also ``cosim worstcase`` and ``cosim robustness``)."""
    g.add_argument(
        "--checkpoint-time",
        type=positive_number,
        metavar="S",
        help="run the prefix every run shares once, up to this time, and start each run from it; you vouch that "
        "the varied parameters act only later (default: derived from what the FMUs declare, where they do)",
    )
    g.add_argument(
        "--no-checkpoint", action="store_true", help="run every run from the start (the results are the same)"
    )


def checkpoint_choice(args):
    """The :class:`~campaigns.checkpoint.CheckpointChoice` of the options above."""
    from .checkpoint import CheckpointChoice

    return CheckpointChoice(enabled=not args.no_checkpoint, time=args.checkpoint_time)


def _summary_arguments(s) -> None:
    s.add_argument(
        "--require",
        action="append",
        default=[],
        type=from_parser(parse_requirement),
        metavar="METRIC<VALUE",
        help="a limit whose pass rate is reported (<, <=, >, >=; repeatable)",
    )
    s.add_argument("--worst-by", metavar="METRIC", help="rank the worst cases by this metric")
    s.add_argument(
        "--plot-metric",
        action="append",
        default=[],
        metavar="METRIC",
        help="metric of the scatter plot and comparison (repeatable)",
    )
    s.add_argument("--no-plots", action="store_true", help="summary.md only")


def register(sub, common) -> None:
    """Add ``sweep`` and ``montecarlo`` to the ``cosim`` subcommands."""
    from orchestrator.cli import add_subcommand

    sweep = add_subcommand(
        sub,
        "sweep",
        common,
        cmd_campaign,
        "full-factorial parameter sweep",
        "Run the SSP once per point of a full-factorial grid (and per --variant); metrics per run in one table.",
        SWEEP_EXAMPLE,
    )
    varied = sweep.add_argument_group("what is varied")
    varied.add_argument(
        "--grid",
        action="append",
        default=[],
        type=from_parser(parse_grid),
        metavar="COMP.VAR=LO:HI:N|V1,V2,...",
        help="a swept parameter (repeatable; first is slowest)",
    )
    _common_arguments(sweep)
    sweep.set_defaults(kind="sweep", parser=sweep)
    mc = add_subcommand(
        sub,
        "montecarlo",
        common,
        cmd_campaign,
        "Monte Carlo over parameter distributions",
        "Run the SSP on random (or Latin hypercube) samples of the given distributions, per --variant.",
        MONTECARLO_EXAMPLE,
    )
    varied = mc.add_argument_group("what is varied")
    varied.add_argument("--samples", "-n", type=positive_int, metavar="N", help="number of samples (required)")
    varied.add_argument(
        "--uniform",
        action="append",
        default=[],
        type=from_parser(lambda t: parse_distribution("uniform", t)),
        metavar="COMP.VAR=LO,HI",
        help="uniform on [LO, HI) (repeatable)",
    )
    varied.add_argument(
        "--normal",
        action="append",
        default=[],
        type=from_parser(lambda t: parse_distribution("normal", t)),
        metavar="COMP.VAR=MEAN,STD",
        help="normal (repeatable)",
    )
    varied.add_argument("--lhs", action="store_true", help="Latin hypercube sampling instead of plain random")
    varied.add_argument("--seed", type=int, help="random seed (default: drawn, printed and stored in spec.json)")
    _common_arguments(mc)
    mc.set_defaults(kind="montecarlo", parser=mc)


# -------------------------------------------------------------------------------------------- command


def _usage_error(args, message: str) -> int:
    args.parser.print_usage(sys.stderr)
    print(f"{args.parser.prog}: error: {message}", file=sys.stderr)
    return 2


def _stored_seed(folder: Path) -> int | None:
    try:
        return int(json.loads((folder / "spec.json").read_text())["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _spec_from_args(args, folder: Path) -> CampaignSpec:
    sets = [str(Path(s).resolve()) if Path(s).is_file() else s for s in args.parameter_set]
    sets += [f"scenario:{s}" for s in args.scenario]
    common = dict(
        variants=tuple(args.variant) or CampaignSpec("sweep").variants,
        params=tuple(args.param),
        parameter_sets=tuple(sets),
        stop_time=args.stop_time,
        step=args.step,
        envelope_interval=args.envelope_interval or None,
        metrics=args.metrics or AUTO,
    )
    if args.kind == "sweep":
        return CampaignSpec("sweep", grid=tuple(args.grid), **common)
    seed = args.seed
    if seed is None:
        seed = _stored_seed(folder) if args.resume else None
        if seed is None:
            seed = secrets.randbelow(2**31)
            args.drawn_seed = seed
    return CampaignSpec(
        "montecarlo",
        distributions=(*args.uniform, *args.normal),
        samples=args.samples,
        seed=seed,
        method="lhs" if args.lhs else "random",
        **common,
    )


def _check_usage(args) -> str | None:
    if args.kind == "sweep" and not args.grid:
        return "give at least one --grid NAME=LO:HI:N or NAME=V1,V2,..."
    if args.kind == "montecarlo":
        if args.samples is None:
            return "give --samples N"
        if not args.uniform and not args.normal:
            return "give at least one --uniform NAME=LO,HI or --normal NAME=MEAN,STD"
    if args.resume and args.overwrite:
        return "--resume and --overwrite exclude each other"
    if args.retry_failed and not args.resume:
        return "--retry-failed goes with --resume"
    if args.envelope_interval < 0:
        return "--envelope-interval must be >= 0"
    if args.no_checkpoint and args.checkpoint_time is not None:
        return "--checkpoint-time and --no-checkpoint exclude each other"
    return None


def cmd_campaign(args) -> int:
    from .run import CampaignOptions, run_campaign

    problem = _check_usage(args)
    if problem:
        return _usage_error(args, problem)
    folder = args.output_dir or Path(f"{Path(args.ssp).stem}-{args.kind}")
    spec = _spec_from_args(args, folder)
    bar = ProgressBar(args.quiet)
    options = CampaignOptions(
        jobs=args.jobs,
        scheduler=args.scheduler,
        timeout=args.timeout,
        series=args.series,
        resume=args.resume,
        retry_failed=args.retry_failed,
        overwrite=args.overwrite,
        requires=tuple(args.require),
        worst_by=args.worst_by,
        focus=tuple(args.plot_metric),
        plots=not args.no_plots,
        progress=bar,
        checkpoint=checkpoint_choice(args),
    )
    try:
        res = run_campaign(args.ssp, spec, folder, options)
    except UnknownMetric as exc:  # a misspelt --require: a usage error, found before the first run
        return _usage_error(args, str(exc))
    except KeyboardInterrupt:
        n = bar.finished
        print(f"campaign stopped: {n} of {bar.total} runs are in {folder}; continue with --resume", file=sys.stderr)
        raise
    if not args.quiet:
        if getattr(args, "drawn_seed", None) is not None:
            print(f"seed {args.drawn_seed} (stored in spec.json; give --seed {args.drawn_seed} to repeat it)")
        _report(res, args.require)
    if res.counts["ok"] == 0 and res.n_runs:
        first = _first_error(res)
        raise CampaignError(f"every run failed; first error: {first} (all errors in {res.table})")
    return 0


def _first_error(res) -> str:
    import csv

    with open(res.table, newline="") as f:
        for row in csv.DictReader(f):
            if row["status"] != "ok":
                return row["error"]
    return "?"


def _report(res, requires) -> None:
    c = res.counts
    done = f"{res.n_runs} runs ({c['ok']} ok, {c['failed']} failed, {c['timeout']} timeout)"
    if res.ran:
        rate = res.ran / res.wall_time * 60 if res.wall_time > 0 else 0.0
        print(f"ok: {done}; {res.ran} made in {res.wall_time:.1f} s on {res.executor} ({rate:.1f} runs/min)")
        if res.checkpoint:
            print(res.checkpoint)
    else:
        print(f"ok: {done}; nothing left to run")
    print(f"table: {res.table}" + (f" (+ {res.parquet.name})" if res.parquet else ""))
    if res.summary is not None:
        figures = f", {len(res.summary.figures)} figures" if res.summary.figures else ""
        print(f"summary: {res.folder / 'summary.md'}{figures}")
        if requires:
            _print_rates(res, requires)


def _print_rates(res, requires) -> None:
    from .stats import pass_rates
    from .store import CampaignFolder

    rates = pass_rates(res.spec, res.spec.runs(), CampaignFolder(res.folder).read_journal(), requires)
    what = " and ".join(q.text for q in requires)
    for label, (_, every, n) in rates.items():
        print(f"  {label}: {100 * every / max(n, 1):.1f} % of {n} runs meet {what}")


class ProgressBar:
    """Progress: a tqdm bar on a terminal (runs, failures, ETA), a line per 10 % otherwise; nothing if quiet."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None
        self.total = self.finished = 0
        self.counts: Counter = Counter()
        self._t0 = 0.0
        self._next = 0
        self._start_done = 0

    def start(self, total: int, done: int, counts: Counter) -> None:
        self.total, self.finished, self.counts = total, done, Counter(counts)
        self._t0 = time.monotonic()
        self._start_done = done
        self._next = done + max(1, total // 10)
        if not self.quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", file=sys.stderr, dynamic_ncols=True)
            self._postfix()

    def _postfix(self) -> None:
        bad = self.counts["failed"] + self.counts["timeout"]
        self.bar.set_postfix_str(f"{bad} failed" if bad else "", refresh=False)

    def update(self, record: dict) -> None:
        self.finished += 1
        self.counts[record["status"]] += 1
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)
        elif not self.quiet and (self.finished >= self._next or self.finished == self.total):
            self._next += max(1, self.total // 10)
            elapsed = time.monotonic() - self._t0
            made = self.finished - self._start_done
            eta = elapsed / made * (self.total - self.finished) if made else 0.0
            bad = self.counts["failed"] + self.counts["timeout"]
            print(
                f"[campaign] {self.finished}/{self.total} runs ({bad} failed), {elapsed:.0f} s, ETA {eta:.0f} s",
                file=sys.stderr,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
