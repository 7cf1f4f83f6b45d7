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

from .scenarios import GRAMMAR, ScenarioError, describe_loop, named_scenarios, parse_scenario, run_for

SCENARIO_EXAMPLE = """examples:
  cosim scenario                                   # models.ssp as it is (IFNTSM-ESO, +30 % uncertainty)
  cosim scenario models.ssp --scenario ntsm-eso-minus --output-dir results
  cosim scenario --scenario ifntsm-plus-rad --param controller.sigma=0.1 --stop-time 10
  cosim scenario --list
"""
METRICS_EXAMPLE = """examples:
  cosim metrics results/pid.csv                    # the paper's times: step 2-8 s, uncertainty from 5 s
  cosim metrics results/pid.csv --ssp pid.ssp      # times read from the SSP's command and plant values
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
    p.add_argument(
        "--parameter-set",
        action="append",
        default=[],
        metavar="FILE_OR_NAME",
        help="apply an .ssv file, or one inside the SSP by name, after the configuration's (repeatable)",
    )
    p.add_argument("--stop-time", type=positive_number, metavar="S", help="default: the SSP's (15 s)")
    p.add_argument("--step", type=positive_number, metavar="S", help="default: the SSP's step annotation (1 ms)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    p.add_argument("--output-dir", type=Path, default=Path("results"), metavar="DIR", help="default: results")
    p.add_argument("--list", action="store_true", help="list the paper's named configurations and exit")
    _register_metrics(sub, common)
    _hint_run_scenarios(sub)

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

    from .analysis import timing_from_parameters
    from .results_metrics import judge_metrics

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
    sets = [*run.parameter_sets, *args.parameter_set]
    with load_ssp(args.ssp, parameter_sets=sets, params=params) as system:
        timing = timing_from_parameters(system.parameters)
        label = describe_loop(value_getter(system), _model_name(system, "controller"), args.param)
        eso = _uses_eso(value_getter(system))
        options = RunOptions(
            stop_time=args.stop_time, step=args.step, algorithm=args.algorithm, output=csv_path, handle_signals=True
        )
        with Simulation(system, options, reuse=False) as sim:
            try:
                data = sim.run()
            except SimulationError as exc:
                exc.results_path = csv_path  # the CLI says where the rows up to the failure are
                raise
            info = sim.info
    judged = judge_metrics(data, timing, eso=eso and "eso.D_hat_phi" in data.dtype.names)
    figures = _scenario_figures(data, out, run.name, label, timing)
    written = [csv_path, *figures, _write_metrics(judged, out / f"{run.name}_metrics.csv")]
    if not args.quiet:
        print(f"scenario {run.name}: {label} ({args.ssp}, {info.stop_time:g} s)")
        print(format_metrics(judged, timing))
        print(
            f"real-time factor {info.real_time_factor:.3g} ({info.simulated_time:g} s simulated in "
            f"{info.wall_time:.3g} s wall, {info.steps} steps of {info.step:g} s)"
        )
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def value_getter(system):
    """``get(component, variable)``: the value a loaded system runs with (its parameters, else the FMU's start
    value), ``None`` for a variable it does not have; what :func:`~.scenarios.describe_loop` reads."""
    components = {c.name: c for c in system.components}

    def get(comp: str, var: str):
        a = system.parameters.get((comp, var))
        if a is not None:
            return a.value
        c = components.get(comp)
        v = None if c is None else c.fmu.variables.get(var)
        return None if v is None else v.start

    return get


def _model_name(system, component: str) -> str | None:
    c = next((c for c in system.components if c.name == component), None)
    return None if c is None else c.fmu.model_name


def _uses_eso(get) -> bool:
    """Whether to judge the observer: the paper's controller says so (``use_eso``); another one does not
    read the estimate, but the observer still runs and its tracking is judged when its columns are there."""
    v = get("controller", "use_eso")
    return True if v is None else _truthy(v)


def _truthy(v: object) -> bool:
    return str(v).strip().lower() in ("1", "true", "yes", "on") if isinstance(v, str) else bool(v)


def _scenario_list() -> str:
    lines = ["configurations of Section 4 (any combination of the grammar below also works):"]
    lines.append(f"  {'default':<28} the SSP as it is (models.ssp: IFNTSM-ESO, +30 % uncertainty)")
    lines += [f"  {s.name:<28} {s.label}" for s in named_scenarios()]
    lines.append("names: " + GRAMMAR)
    return "\n".join(lines)


def _scenario_figures(data, out: Path, name: str, label: str, timing) -> list[Path]:
    from . import figures

    deg = 180.0 / math.pi
    paths = [figures.plot_attitude({label: data}, out / f"{name}_attitude.png", title=label, zoom=(4.5, 7.95))]
    if all(f"plant.{s}" in data.dtype.names for s in ("delta_ie_l", "delta_dr_r")):
        limit = timing.delta_max * deg
        title = f"Surface deflections: {label}"
        paths.append(figures.plot_deflections(data, out / f"{name}_deflections.png", title=title, limit_deg=limit))
    if "eso.D_hat_phi" in data.dtype.names and "plant.D_phi" in data.dtype.names:
        paths.append(figures.plot_disturbance(data, out / f"{name}_disturbance.png", title=label))
    return paths


def _write_metrics(judged, path: Path) -> Path:
    """``metric,value,note``: display units (``_deg``), ``nan`` and the reason where a metric is n/a."""
    import csv

    from .analysis import to_display

    shown = to_display({k: j.value for k, j in judged.items()})
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["metric", "value", "note"])
        for (k, v), j in zip(shown.items(), judged.values(), strict=True):
            w.writerow([k, repr(v), j.reason])
    return path


ROWS = (
    ("settling time from the step (s)", "settling_{}", 1.0, "{:.3f}"),
    ("settling after the pulse (s)", "settling_off_{}", 1.0, "{:.3f}"),
    ("steady-state error (deg)", "sse_{}", 180.0 / math.pi, "{:.4f}"),
    ("peak error after {t_u:g} s (deg)", "peak_err_unc_{}", 180.0 / math.pi, "{:.4f}"),
    ("ESO convergence (s)", "eso_conv_{}", 1.0, "{:.3f}"),
    ("ESO RMS error (% of range of D)", "eso_rms_{}", 100.0, "{:.2f}"),
)


def format_metrics(judged, timing) -> str:
    """The table ``cosim scenario`` and ``cosim metrics`` print: per channel, then the surfaces (degrees,
    seconds); a metric judged on less data than it needs shows "n/a", its reason listed under the table."""
    reasons: dict[str, str] = {}

    def cell(key: str, scale: float = 1.0, fmt: str = "{:.3f}", label: str = "") -> str:
        j = judged.get(key)
        if j is None:
            return "-"
        if j.reason:
            reasons.setdefault(j.reason, label or key)
            return "n/a"
        v = j.value
        return "never" if math.isinf(v) else fmt.format(v * scale)

    deg = 180.0 / math.pi
    lines = [f"{'':<34}{'roll':>10}{'pitch':>10}{'yaw':>10}"]
    for label, key, scale, fmt in ROWS:
        label = label.format(t_u=timing.t_uncertainty)
        cells = [cell(key.format(ch), scale, fmt, label.rsplit(" (", 1)[0]) for ch in ("phi", "theta", "psi")]
        if any(c != "-" for c in cells):
            lines.append(f"{label:<34}" + "".join(f"{c:>10}" for c in cells))
    lines.append(
        f"peak yaw {cell('peak_yaw', deg, '{:.4f}')} deg at {cell('t_peak_yaw', 1.0, '{:.2f}')} s; "
        f"peak deflection {cell('peak_deflection', deg, '{:.2f}', 'surfaces')} deg (limit {timing.delta_max * deg:g}); "
        f"peak rate {cell('peak_rate', deg, '{:.1f}', 'surfaces')} deg/s (limit {timing.rate_max * deg:g}); "
        f"at a deflection limit {cell('saturation_time', 1.0, '{:.3f}', 'surfaces')} s"
    )
    lines += [f"n/a: {what}: {why}" for why, what in reasons.items()]
    return "\n".join(lines)


def _register_metrics(sub, common) -> None:
    p = add_subcommand(
        sub,
        "metrics",
        common,
        cmd_metrics,
        "the paper's metrics of any results CSV",
        "Settling times, steady-state and peak errors, observer tracking and surface use (Section 4's metrics) of "
        "a results file with the columns they need (plant.theta, command.theta_ref, ..., plant.delta_*, "
        "eso.D_hat_*): a controller of your own gets the table of cosim scenario. Times (command step and "
        "uncertainty onset) come from --ssp, else the paper's (2 s, 8 s, 5 s).",
        METRICS_EXAMPLE,
    )
    p.add_argument("results", type=Path, help="CSV written by cosim run, cosim scenario or cosim simulate")
    p.add_argument("--ssp", help="the SSP the run came from (its command times, uncertainty onset, limits)")
    p.add_argument("--parameter-set", action="append", default=[], metavar="FILE_OR_NAME",
                   help="with --ssp: the parameter sets the run applied")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="COMP.VAR=VALUE",
                   type=assignment("--param", "COMPONENT.VARIABLE=VALUE"),
                   help="with --ssp: the values the run set (e.g. command.theta_t_on=1)")  # fmt: skip
    p.add_argument("--output", "-o", type=Path, metavar="CSV", help="also write metric,value,note to this file")


def cmd_metrics(args) -> int:
    """``cosim metrics``: judge the paper's metrics on a results file; print the table (and write the CSV)."""
    from orchestrator import read_results

    from .analysis import Timing, timing_from_parameters
    from .results_metrics import judge_metrics

    data = read_results(args.results)
    if args.ssp:
        from orchestrator import load_ssp

        _check_ssp(args.ssp)
        with load_ssp(args.ssp, parameter_sets=args.parameter_set, params=args.param) as system:
            timing = timing_from_parameters(system.parameters)
            eso = _uses_eso(value_getter(system))
        where = f"times of {args.ssp}"
    else:
        timing, eso, where = Timing(), True, "the paper's times (give --ssp to read them from the SSP)"
    judged = judge_metrics(data, timing, eso=eso)
    if args.output:
        _write_metrics(judged, Path(args.output))
    if not args.quiet:
        print(
            f"{args.results}: {data.size} rows to {float(data['time'][-1]) if data.size else 0:g} s; {where}: "
            f"step at {timing.t_on:g} s, back at {timing.t_off:g} s, uncertainty from {timing.t_uncertainty:g} s"
        )
        print(format_metrics(judged, timing))
    return 0


def _hint_run_scenarios(sub) -> None:
    """``cosim run --scenario ifntsm-eso-plus``: the paper's configuration names belong to ``cosim scenario``."""
    for name in ("run", "check", "info"):
        if name in sub.choices:
            sub.choices[name].set_defaults(error_hint=_scenario_advice)


def _scenario_advice(args, exc) -> str | None:
    for name in getattr(args, "scenario", None) or ():
        if f"parameter set '{name}' not found" not in str(exc):
            continue
        try:
            parse_scenario(name)
        except ScenarioError:
            return None
        return f"'{name}' is a configuration of the paper: run it with `cosim scenario --scenario {name}`"
    return None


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
