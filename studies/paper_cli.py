"""``cosim scenario`` and ``cosim reproduce``: the paper's subcommands of the ``cosim`` CLI.

Registered through the entry-point group ``cosim.commands`` (``paper = "studies.paper_cli:register"``): the
orchestrator calls :func:`register` with its subparsers and the common options (``--debug``, ``-q``, ``-v``).
Each command returns an exit code; user errors are :class:`orchestrator.CosimError` (exit 1), bad arguments are
argparse errors (exit 2). Degrees appear only here, in what is printed (``_deg``).
"""

from __future__ import annotations

import argparse
import math
import shlex
import time
from pathlib import Path

from orchestrator import SimulationError, SspError
from orchestrator.cli import add_subcommand
from orchestrator.cli.types import assignment, positive_int, positive_number

from .scenarios import GRAMMAR, ScenarioError, named_scenarios, parse_scenario, run_for

SCENARIO_EXAMPLE = """examples:
  cosim scenario                                   # models.ssp's default: IFNTSM-ESO, +30 % uncertainty
  cosim scenario models.ssp --scenario ntsm-eso-minus --output-dir results
  cosim scenario --scenario ifntsm-plus-rad --param controller.sigma=0.1 --stop-time 10
  cosim scenario --list
"""
REPRODUCE_EXAMPLE = """examples:
  cosim reproduce                                  # every figure and table of Section 4 into results/paper
  cosim reproduce models.ssp --jobs 2 --docs docs  # also docs/reproduction.md and docs/figures/
"""

# ---------------------------------------------------------------------------------------- arguments


def _scenario_name(text: str) -> str:
    try:
        parse_scenario(text)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def register(sub, common) -> None:
    """Add ``scenario`` and ``reproduce`` to the ``cosim`` subparsers ``sub`` (``cosim build``: ``fmus.cli``)."""
    p = add_subcommand(
        sub,
        "scenario",
        common,
        cmd_scenario,
        "run one configuration of the paper and print its metrics",
        "Run one closed-loop configuration of Section 4 through the orchestrator; write <name>.csv, "
        "<name>_attitude.png, <name>_deflections.png, <name>_disturbance.png and <name>_metrics.csv into the "
        "output folder and print the metrics (degrees) and the real-time factor. Names: " + GRAMMAR + ".",
        SCENARIO_EXAMPLE,
    )
    p.add_argument("ssp", nargs="?", default="models.ssp", help="the system (default models.ssp)")
    p.add_argument(
        "--scenario",
        type=_scenario_name,
        default="default",
        metavar="NAME",
        help="configuration (default: the SSP's own default, IFNTSM-ESO with +30 %% uncertainty)",
    )
    p.add_argument(
        "--param",
        type=assignment("--param", "COMPONENT.VARIABLE=VALUE (e.g. controller.sigma=0.1)"),
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="override one parameter after the scenario's (repeatable)",
    )
    p.add_argument("--stop-time", type=positive_number, metavar="S", help="default: the SSP's (15 s)")
    p.add_argument("--output-dir", type=Path, default=Path("results"), metavar="DIR", help="default: results")
    p.add_argument("--list", action="store_true", help="list the paper's named configurations and exit")

    p = add_subcommand(
        sub,
        "reproduce",
        common,
        cmd_reproduce,
        "regenerate every figure and table of Section 4",
        "Run the paper's configurations (and the alternative readings: error in radians, observer fed B U_cmd) "
        "in parallel, then write runs/*.csv, metrics.csv, figures/*.png and report.md (measured values next to "
        "the paper's) into the output folder.",
        REPRODUCE_EXAMPLE,
    )
    p.add_argument("ssp", nargs="?", default="models.ssp", help="the system (default models.ssp)")
    p.add_argument(
        "--output-dir", type=Path, default=Path("results/paper"), metavar="DIR", help="default: results/paper"
    )
    p.add_argument("--jobs", type=positive_int, metavar="N", help="worker processes (default: every core)")
    p.add_argument(
        "--docs",
        type=Path,
        metavar="DIR",
        help="also write DIR/reproduction.md and DIR/figures/*.png (the committed report)",
    )
    p.add_argument(
        "--robustness",
        action="store_true",
        help="also run the Monte Carlo over the paper's uncertainty box (studies.robustness)",
    )
    p.add_argument("--samples", type=positive_int, metavar="N", help="Monte Carlo samples for --robustness")


# ------------------------------------------------------------------------------------------ scenario


def _check_ssp(path: str) -> None:
    if not Path(path).exists():
        raise SspError(f"{path}: no such file; build it with `make build` (or `cosim build`)")


def cmd_scenario(args) -> int:
    """Run one configuration; write CSV, figures and metrics; print the table."""
    from orchestrator import RunOptions, Simulation, load_ssp, parse_assignment

    from .analysis import run_metrics, timing_from_parameters

    if args.list:
        print(_scenario_list())
        return 0
    _check_ssp(args.ssp)
    run = run_for(args.scenario)
    params = run.params_dict()
    for text in args.param:  # the user's values come last and win
        value = parse_assignment(text)
        params[value.name] = value
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{run.name}.csv"
    with load_ssp(args.ssp, parameter_sets=run.parameter_sets, params=params) as system:
        timing = timing_from_parameters(system.parameters)
        options = RunOptions(stop_time=args.stop_time, output=csv_path, handle_signals=True)
        with Simulation(system, options, reuse=False) as sim:
            try:
                data = sim.run()
            except SimulationError as exc:
                exc.results_path = csv_path  # the CLI says where the rows up to the failure are
                raise
            info = sim.info
    metrics = run_metrics(data, timing, eso="eso.D_hat_phi" in data.dtype.names)
    written = [csv_path, *_scenario_figures(data, out, run), _write_metrics(metrics, out / f"{run.name}_metrics.csv")]
    if not args.quiet:
        print(f"scenario {run.name}: {run.label or 'as set in the SSP'} ({args.ssp}, {info.stop_time:g} s)")
        print(format_metrics(metrics, timing))
        print(
            f"real-time factor {info.real_time_factor:.3g} ({info.simulated_time:g} s simulated in "
            f"{info.wall_time:.3g} s wall, {info.steps} steps of {info.step:g} s)"
        )
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _scenario_list() -> str:
    lines = ["configurations of Section 4 (any combination of the grammar below also works):"]
    lines.append(f"  {'default':<28} models.ssp's own default: IFNTSM-ESO, +30 % uncertainty")
    lines += [f"  {s.name:<28} {s.label}" for s in named_scenarios()]
    lines.append("names: " + GRAMMAR)
    return "\n".join(lines)


def _scenario_figures(data, out: Path, run) -> list[Path]:
    from . import figures

    title = run.label or run.name
    paths = [figures.plot_attitude({title: data}, out / f"{run.name}_attitude.png", title=title, zoom=(4.5, 7.95))]
    if all(f"plant.{s}" in data.dtype.names for s in ("delta_ie_l", "delta_dr_r")):
        paths.append(figures.plot_deflections(data, out / f"{run.name}_deflections.png", limit_deg=20.0))
    if "eso.D_hat_phi" in data.dtype.names and "plant.D_phi" in data.dtype.names:
        paths.append(figures.plot_disturbance(data, out / f"{run.name}_disturbance.png", title=title))
    return paths


def _write_metrics(metrics: dict[str, float], path: Path) -> Path:
    from .analysis import to_display

    lines = ["metric,value"] + [f"{k},{v!r}" for k, v in to_display(metrics).items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def format_metrics(metrics: dict[str, float], timing) -> str:
    """The table ``cosim scenario`` prints: per channel, then the surfaces (degrees, seconds)."""

    def cell(key: str, scale: float = 1.0, fmt: str = "{:.3f}") -> str:
        v = metrics.get(key)
        if v is None or math.isnan(v):
            return "-"
        return "never" if math.isinf(v) else fmt.format(v * scale)

    deg = 180.0 / math.pi
    rows = [
        ("settling time from the step (s)", "settling_{}", 1.0, "{:.3f}"),
        ("settling after the pulse (s)", "settling_off_{}", 1.0, "{:.3f}"),
        ("steady-state error (deg)", "sse_{}", deg, "{:.4f}"),
        (f"peak error after {timing.t_uncertainty:g} s (deg)", "peak_err_unc_{}", deg, "{:.4f}"),
        ("ESO convergence (s)", "eso_conv_{}", 1.0, "{:.3f}"),
        ("ESO RMS error (% of range of D)", "eso_rms_{}", 100.0, "{:.2f}"),
    ]
    lines = [f"{'':<34}{'roll':>10}{'pitch':>10}{'yaw':>10}"]
    for label, key, scale, fmt in rows:
        cells = [cell(key.format(ch), scale, fmt) for ch in ("phi", "theta", "psi")]
        if any(c != "-" for c in cells):
            lines.append(f"{label:<34}" + "".join(f"{c:>10}" for c in cells))
    lines.append(
        f"peak yaw {cell('peak_yaw', deg, '{:.4f}')} deg at {cell('t_peak_yaw', 1.0, '{:.2f}')} s; "
        f"peak deflection {cell('peak_deflection', deg, '{:.2f}')} deg (limit {timing.delta_max * deg:g}); "
        f"peak rate {cell('peak_rate', deg, '{:.1f}')} deg/s (limit {timing.rate_max * deg:g}); "
        f"at a deflection limit {cell('saturation_time', 1.0, '{:.3f}')} s"
    )
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------- reproduce


def cmd_reproduce(args) -> int:
    """Regenerate Section 4; optionally the robustness campaign."""
    from .reproduce import ReproduceOptions, reproduce

    _check_ssp(args.ssp)
    command = "cosim reproduce " + " ".join(shlex.quote(a) for a in _reproduce_argv(args))
    log = (lambda _msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    t0 = time.perf_counter()
    options = ReproduceOptions(Path(args.ssp), Path(args.output_dir), args.jobs, args.docs, command)
    outcomes = reproduce(options, log)
    if args.robustness:
        summary = _robustness(args, log)
        if summary is not None:
            from .reproduce import append_robustness

            append_robustness(options, summary)
    failed = [n for n, o in outcomes.items() if not o.ok]
    if failed and not args.quiet:
        print(f"note: {len(failed)} runs failed and are reported as results: {', '.join(failed)}")
    if not args.quiet:
        print(f"total wall time {time.perf_counter() - t0:.1f} s")
    return 0


def _reproduce_argv(args) -> list[str]:
    argv = [str(args.ssp), "--output-dir", str(args.output_dir)]
    argv += ["--jobs", str(args.jobs)] if args.jobs else []
    argv += ["--docs", str(args.docs)] if args.docs else []
    return argv


def _robustness(args, log) -> str | None:
    """Run the campaign helper's Monte Carlo over the paper's box; return its summary (markdown) or None."""
    from .robustness import run_robustness  # imports the campaigns package only when asked for

    out = Path(args.output_dir) / "robustness"
    kwargs = {"samples": args.samples} if args.samples else {}
    log(f"robustness: Monte Carlo over the paper's uncertainty box -> {out}")
    table, summary, figs = run_robustness(args.ssp, out, jobs=args.jobs, **kwargs)
    log(f"robustness: {table}, {out / 'summary.md'}, {len(figs)} figures")
    return summary
