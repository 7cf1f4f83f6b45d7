"""``cosim worstcase`` and ``cosim robustness`` (entry point ``cosim.commands`` ``robustness``).

``worstcase`` works on any SSP (:mod:`studies.worstcase`); ``robustness`` is the aircraft's study
(:mod:`studies.robustness_report`). User errors are :class:`orchestrator.CosimError` (exit 1), bad arguments
argparse errors (exit 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from campaigns.cli import add_checkpoint_arguments, checkpoint_choice
from orchestrator.cli import add_subcommand
from orchestrator.cli.types import assignment, positive_int, positive_number

WORST_EXAMPLE = """examples:
  cosim worstcase models.ssp --maximize peak_err_unc_deg --over plant.k_I=-0.3,0.3 --over plant.k_C=-0.3,0.3 \\
      --param controller.law=2 --evaluations 200 --corners --jobs 2 -o worst-kI-kC
  cosim worstcase ... -o worst-kI-kC --resume                  # after an interruption
  cosim worstcase ... --compare mc --compare-variant IFNTSM-ESO  # against a Monte Carlo's worst
"""
ROBUST_EXAMPLE = """size: the defaults (--samples 100 --evaluations 2000 --iterations 6 --stop-time 10; 10 s runs,
  the pulse 2-8 s, the uncertainty from 5 s) make 792 box runs (6 variants: IFNTSM, FNTSM and NTSM, each with and
  without the observer, x (32 corners + 100 interior samples)), 2057 evaluations of the worst-case search
  (IFNTSM-ESO; 32 corners + differential evolution) and at most 165 single runs (margins, noise, settling):
  about 3000 runs. A run took 1.24 s of CPU in the second example below (--jobs 2 on a shared 2-core VM; its
  report's header states it), so the defaults need about 3700 s of CPU: some 30 min on 2 idle cores, more on a
  busy machine (docs/robustness.md's header states what its own invocation took). Campaigns and single runs are
  kept in --work-dir: an interrupted or repeated study continues them.

examples:
  cosim robustness models.ssp --samples 100 --evaluations 2000 --jobs 2   # docs/robustness.md, README table
  cosim robustness models.ssp --samples 4 --evaluations 20 --iterations 2 --jobs 2 --work-dir scratch \\
      --docs scratch --no-readme                                # at most 361 runs: the report renders
"""


def _bound(text: str):
    from .worstcase import Bound

    name, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(",")
    if not (sep and sep2 and name):
        raise argparse.ArgumentTypeError(f"'{text}': give COMP.VAR=LO,HI (e.g. plant.k_I=-0.3,0.3)")
    try:
        lo_v, hi_v = float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': LO and HI must be numbers") from None
    try:
        return Bound(name, lo_v, hi_v)
    except ValueError as exc:  # CampaignError: lo >= hi or not finite
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(sub, common) -> None:
    """Add ``worstcase`` and ``robustness`` to the ``cosim`` subparsers."""
    p = add_subcommand(
        sub,
        "worstcase",
        common,
        cmd_worstcase,
        "search the parameter box for the worst case",
        "Maximize one metric of the campaign metrics plug-in over a box of parameters with "
        "differential evolution, each generation run in parallel on the campaign executors; every "
        "evaluation is journaled (--resume continues).",
        WORST_EXAMPLE,
    )
    p.add_argument("ssp", help="the system")
    p.add_argument("--maximize", required=True, metavar="METRIC", help="the metric to maximize")
    p.add_argument(
        "--over",
        type=_bound,
        action="append",
        required=True,
        metavar="COMP.VAR=LO,HI",
        help="a searched parameter and its bounds, SI units (repeatable)",
    )
    p.add_argument("--evaluations", type=positive_int, default=200, help="budget of the search (default 200)")
    p.add_argument("--popsize", type=positive_int, default=0, help="population multiplier (default: from budget)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--corners", action="store_true", help="also evaluate every corner of the box first")
    p.add_argument("--param", type=assignment("--param"), action="append", default=[], metavar="COMP.VAR=VALUE")
    p.add_argument("--parameter-set", action="append", default=[], metavar="SSV")
    p.add_argument("--stop-time", type=positive_number)
    p.add_argument("--step", type=positive_number)
    p.add_argument("--metrics", default="auto", help="metrics plug-in (as cosim montecarlo)")
    p.add_argument("--jobs", type=positive_int)
    p.add_argument("--scheduler", help="Dask: 'local' or tcp://host:8786")
    p.add_argument("--timeout", type=positive_number)
    p.add_argument("-o", "--output-dir", type=Path)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--compare", metavar="CAMPAIGN", help="a campaign folder whose worst run is compared")
    p.add_argument("--compare-variant", metavar="LABEL")
    add_checkpoint_arguments(p)

    r = add_subcommand(
        sub,
        "robustness",
        common,
        cmd_robustness,
        "the robustness study: box, worst case, margins",
        "Run the whole-box campaigns (IFNTSM, FNTSM and NTSM, each with and without the observer), the "
        "worst-case search, the margins, the noise study, the Theorem 1 check, the law comparison and the "
        "settling bands; write docs/robustness.md and README's table.",
        ROBUST_EXAMPLE,
    )
    r.add_argument("ssp", nargs="?", default="models.ssp")
    r.add_argument("--samples", type=positive_int, default=100, help="interior samples per law (default 100)")
    r.add_argument("--evaluations", type=int, default=2000, help="worst-case search budget (0: none)")
    r.add_argument("--iterations", type=positive_int, default=6, help="bisection halvings (default 6)")
    r.add_argument("--stop-time", type=positive_number, default=10.0)
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--jobs", type=positive_int)
    r.add_argument("--work-dir", type=Path, default=Path("results/robustness"), help="the campaign folders")
    r.add_argument("--docs", type=Path, default=Path("docs"))
    r.add_argument("--readme", type=Path, default=Path("README.md"))
    r.add_argument("--no-readme", action="store_true")


def cmd_worstcase(args) -> int:
    from .worstcase import SearchOptions, SearchSpec, run_worstcase

    spec = SearchSpec(
        args.maximize,
        tuple(args.over),
        evaluations=args.evaluations,
        seed=args.seed,
        popsize=args.popsize,
        corners=args.corners,
        params=tuple(tuple(a.split("=", 1)) for a in args.param),
        parameter_sets=tuple(args.parameter_set),
        stop_time=args.stop_time,
        step=args.step,
        metrics=args.metrics,
    )
    out = args.output_dir or Path(f"{Path(args.ssp).stem}-worstcase")
    res = run_worstcase(
        args.ssp,
        spec,
        out,
        SearchOptions(
            args.jobs, args.scheduler, args.timeout, args.resume, args.overwrite, args.compare, args.compare_variant,
            checkpoint_choice(args),
        ),
    )  # fmt: skip
    if not args.quiet:
        print(res.text())
        print(res.checkpoint)
        print(f"evaluations: {out / 'evaluations.csv'}")
    return 0


def cmd_robustness(args) -> int:
    from .robustness_report import Sizes, run_report

    sizes = Sizes(args.samples, args.evaluations, args.iterations, args.jobs, args.stop_time, args.seed)
    log = (lambda *a: None) if args.quiet else print
    out = run_report(args.ssp, args.work_dir, args.docs, sizes, None if args.no_readme else args.readme, log=log)
    log(f"wrote {out}")
    return 0
