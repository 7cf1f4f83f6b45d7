"""``cosim run``, ``check``, ``info`` and ``plot``: an SSP simulated, validated, described; a results CSV plotted."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..archive import ArchiveLimits
from ..errors import IncompleteResultsError, InterruptedRun, SimulationError
from ..fmi import VALIDATION_MODES
from ..loader import load_ssp
from ..master import RunOptions, Simulation
from ..modelexchange import SOLVERS, SolverOptions
from ..order import gauss_seidel_order
from ..results import read_results
from ..stepping import make_grid
from .console import progress_bar
from .plot import plot_results, units_of
from .subcommands import FMPY_OUTPUT_INTERVAL, add_subcommand, fmpy_output_interval
from .types import number, positive_number

RUN_EXAMPLE = """example:
  cosim run models.ssp --stop-time 20 --step 0.005 --scenario uncertain_plus \\
      --param controller.law=0 --output results/run.csv --variables 'plant.*' --plot
"""
CHECK_EXAMPLE = "example:\n  cosim check models.ssp\n"
INFO_EXAMPLE = "example:\n  cosim info models.ssp\n"
PLOT_EXAMPLE = """example:
  cosim plot results/run.csv --variables 'plant.theta*' --ssp models.ssp --deg --output theta.png
"""


def _limits(args) -> ArchiveLimits:
    return ArchiveLimits(max_total_bytes=int(args.max_unpacked_mb * 2**20))


def add_load_arguments(p: argparse.ArgumentParser, *, ssp: bool = True) -> None:
    """``--validation`` (and, for SSPs, ``--allow-outside-sources``): how strictly files are read."""
    p.add_argument("--validation", choices=VALIDATION_MODES, default="strict",
                   help="strict (default): an FMU whose modelDescription fmpy rejects is an error; warn: list the "
                   "problems as warnings and run it as fmpy's validate=False does")  # fmt: skip
    if ssp:
        p.add_argument("--allow-outside-sources", action="store_true",
                       help="unpacked SSP folders only: accept FMU sources outside the folder (../x.fmu), each with "
                       "a warning")  # fmt: skip


def add_solver_arguments(p: argparse.ArgumentParser) -> None:
    """``--solver``, ``--relative-tolerance``, ``--max-solver-step``: how Model Exchange FMUs are integrated."""
    p.add_argument("--solver", choices=SOLVERS, default="cvode",
                   help="Model Exchange FMUs: the solver between communication points (default cvode)")  # fmt: skip
    p.add_argument("--relative-tolerance", type=number, default=1e-6, metavar="TOL",
                   help="Model Exchange FMUs: CVode's relative tolerance (default 1e-6)")  # fmt: skip
    p.add_argument("--max-solver-step", type=number, metavar="S",
                   help="Model Exchange FMUs: largest CVode step / Euler's fixed step (default: span/50, resp. "
                   "the communication step)")  # fmt: skip


def solver_options(args) -> SolverOptions:
    return SolverOptions(args.solver, args.relative_tolerance, args.max_solver_step).checked()


def _load_options(args) -> dict:
    return {"validation": args.validation, "allow_outside_sources": args.allow_outside_sources}


def _parameter_sets(args) -> list:
    return [*args.parameter_set, *(("scenario", s) for s in args.scenario)]


def _run_options(args, output: Path, progress):
    return RunOptions(
        start_time=args.start_time,
        stop_time=args.stop_time,
        step=args.step,
        algorithm=args.algorithm,
        order=args.order.split(",") if args.order else None,
        output_interval=args.record_interval,
        variables=_variables(args),
        output=output,
        keep_array=False,
        progress=progress,
        handle_signals=True,
        step_timeout=args.step_timeout,
        solver=solver_options(args),
        isolate=getattr(args, "isolate", False),
    )


def _variables(args) -> list[str] | None:
    return [v for group in args.variables for v in group] or None


def cmd_run(args: argparse.Namespace) -> int:
    """``cosim run``: load, simulate once (CSV streamed), one summary line; ``--plot`` adds PNGs."""
    output = args.output or Path(Path(args.ssp).stem + ".csv")
    bar = progress_bar(args.quiet)
    with load_ssp(
        args.ssp,
        ssd=args.ssd,
        parameter_sets=_parameter_sets(args),
        params=args.param,
        limits=_limits(args),
        **_load_options(args),
    ) as system:
        units = units_of(system)  # the plots' axis labels
        sim = Simulation(system, _run_options(args, output, bar.update_to if bar else None), reuse=False)
        try:
            sim.run()
        except (InterruptedRun, SimulationError) as exc:
            exc.results_path = output  # the CLI says where the rows up to the failure are
            raise
        finally:
            if bar:
                bar.close()
            sim.close()
    info = sim.info
    if not args.quiet:
        if info.ended_text():
            print(info.ended_text())
        print(
            f"ok: {info.steps} steps of {info.step:g} s ({info.algorithm}), {info.simulated_time:g} s simulated "
            f"in {info.wall_time:.3g} s wall (real-time factor {info.real_time_factor:.3g}); "
            f"{info.rows} rows in {output}"
        )
    if args.plot:
        _plot_run(args, output, units)
    return 0


def _plot_run(args, output: Path, units: dict[str, str]) -> None:
    written = plot_results(
        read_results(output),
        output.with_suffix(".png"),
        _variables(args),
        per_component=True,
        title=Path(args.ssp).name,
        units=units,
        degrees=args.deg,
    )
    if not args.quiet:
        print("plots: " + ", ".join(str(p) for p in written))


# ------------------------------------------------------------------------------------- check and info


def cmd_check(args: argparse.Namespace) -> int:
    """``cosim check``: load with FMU validation and check the DefaultExperiment's grid; one summary line."""
    with load_ssp(
        args.ssp,
        ssd=args.ssd,
        parameter_sets=_parameter_sets(args),
        params=args.param,
        limits=_limits(args),
        **_load_options(args),
        validate_fmus=True,
    ) as system:
        exp = system.experiment
        if exp.stop is not None and exp.step is not None:
            make_grid(exp.start or 0.0, exp.stop, exp.step, None)
        if not args.quiet:
            print(
                f"ok: {system.label}: {len(system.components)} components, {len(system.links)} connections, "
                f"{len(system.parameters)} parameters set, {len(system.warnings)} warnings"
            )
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """``cosim info``: components, connectors, connections, parameters and the Gauss-Seidel order."""
    with load_ssp(
        args.ssp,
        ssd=args.ssd,
        parameter_sets=_parameter_sets(args),
        params=args.param,
        limits=_limits(args),
        **_load_options(args),
    ) as system:
        exp = system.experiment
        print(f"system {system.name!r} ({system.label})")
        print(
            f"experiment: start {exp.start if exp.start is not None else 0:g} s, stop "
            f"{'-' if exp.stop is None else f'{exp.stop:g} s'}, step "
            f"{'-' if exp.step is None else f'{exp.step:g} s ({exp.step_source})'}"
        )
        print("components:")
        for c in system.components:
            fmu = c.fmu
            print(f"  {c.name}: {c.definition.source} (model {fmu.model_name}, FMI 2.0 co-simulation)")
            for conn in c.connectors.values():
                var = fmu.variables.get(conn.name)
                unit = conn.unit or (var.unit if var else None)
                print(
                    f"    {conn.kind:<8} {conn.name} : {conn.type or (var.type if var else '?')}"
                    + (f" [{unit}]" if unit else "")
                )
        print("connections:")
        for lk in system.links:
            print(f"  {lk.describe()}" + ("  (parameter, at initialization)" if lk.parameter else ""))
        print("parameters:")
        for (comp, var), a in system.parameters.items():
            print(f"  {comp}.{var} = {a.value!r}  ({a.origin})")
        order, _ = gauss_seidel_order(system.components, system.links)
        print("gauss-seidel order: " + ", ".join(order))
        for note in system.notes:  # the warnings were logged (stderr) when the SSP was loaded: each once
            print(f"note: {note}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``cosim plot``: PNG time plots of a results CSV."""
    out = args.output or Path(args.results).with_suffix(".png")
    units = {}
    if args.ssp:
        with load_ssp(args.ssp) as system:
            units = units_of(system)
    title = Path(args.results).name
    try:
        data = read_results(args.results)
    except IncompleteResultsError as exc:  # a failed or crashed run: its rows are worth a look, said so
        data = read_results(args.results, partial=True)
        print(f"warning: {exc.reason}; plotting the {len(data)} rows written", file=sys.stderr)
    written = plot_results(data, out, _variables(args), title=title, units=units, degrees=args.deg)
    if not args.quiet:
        print("plots: " + ", ".join(str(p) for p in written))
    return 0


# ------------------------------------------------------------------------------------------- parser


def _ssp_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("ssp", help="SSP as a .ssp zip, a directory with SystemStructure.ssd, or an .ssd file")
    p.add_argument("--ssd", metavar="NAME", help="SSD inside the SSP (default SystemStructure.ssd)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="set one parameter or start value (repeatable; applied last)",
    )
    p.add_argument(
        "--parameter-set",
        action="append",
        default=[],
        metavar="FILE_OR_NAME",
        help="apply an .ssv file, or an .ssv inside the SSP by name (e.g. 'uncertain_plus' finds "
        "resources/uncertain_plus.ssv); repeatable, later wins",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME",
        help="apply the parameter set NAME.ssv found inside the SSP (as --parameter-set)",
    )
    p.add_argument(
        "--max-unpacked-mb",
        type=positive_number,
        default=2048.0,
        metavar="MB",
        help="refuse archives that unpack to more than this (zip-bomb guard; default 2048)",
    )
    add_load_arguments(p)


def _add_run_arguments(run: argparse.ArgumentParser) -> None:
    _ssp_arguments(run)
    run.add_argument("--start-time", type=number, metavar="S", help="default: DefaultExperiment or 0")
    run.add_argument("--stop-time", type=number, metavar="S", help="default: DefaultExperiment stopTime")
    run.add_argument("--step", "--step-size", type=number, metavar="S",
                     help="communication step (default: the SSD's step annotation); --step-size: fmpy's")  # fmt: skip
    run.add_argument("--record-interval", type=number, metavar="S",
                     help="time between result rows, a multiple of the step (default: every step)")  # fmt: skip
    run.add_argument("--output-interval", type=fmpy_output_interval, metavar="S", help=FMPY_OUTPUT_INTERVAL)
    run.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    run.add_argument("--order", metavar="A,B,C", help="Gauss-Seidel stepping order (every component once)")
    run.add_argument("--output", "-o", "--output-file", type=Path, metavar="CSV",
                     help="results file (default: <ssp name>.csv); --output-file is fmpy's spelling")  # fmt: skip
    run.add_argument(
        "--variables",
        "--output-variables",
        nargs="+",
        action="append",
        default=[],
        metavar="PATTERN",
        help="glob patterns of component.variable to record (default: every output); --output-variables is fmpy's",
    )
    run.add_argument("--plot", action="store_true", help="also write PNG plots next to the CSV")
    run.add_argument("--deg", action="store_true", help="with --plot: rad, rad/s, rad/s2 columns in degrees")
    add_solver_arguments(run)
    run.add_argument(
        "--step-timeout",
        type=number,
        metavar="S",
        help="stop when one FMU's step takes more than S s of wall time (a hung FMU); default: no limit",
    )
    run.add_argument(
        "--isolate",
        action="store_true",
        help="run each FMU instance in a process of its own: a crashing FMU ends only that process (isolation, "
        "not a sandbox; one round trip per FMU and step)",
    )


def register_run(sub, common) -> None:
    """Add ``run``, ``check``, ``info`` and ``plot`` to the ``cosim`` subparsers ``sub``."""
    run = add_subcommand(
        sub,
        "run",
        common,
        cmd_run,
        "simulate an SSP",
        "Simulate an SSP with a fixed-step master; results are written as the run goes.",
        RUN_EXAMPLE,
    )
    run.set_defaults(supervised=True)  # from the shell, the run goes in a child process (orchestrator.supervisor)
    _add_run_arguments(run)
    _ssp_arguments(
        add_subcommand(
            sub,
            "check",
            common,
            cmd_check,
            "validate an SSP and its FMUs",
            "Schema, wiring, parameter and FMU validation.",
            CHECK_EXAMPLE,
        )
    )
    _ssp_arguments(
        add_subcommand(
            sub,
            "info",
            common,
            cmd_info,
            "describe an SSP",
            "Components, connectors, connections, parameters.",
            INFO_EXAMPLE,
        )
    )
    plot = add_subcommand(
        sub,
        "plot",
        common,
        cmd_plot,
        "plot a results CSV",
        "Time plots of a results CSV (one subplot per component).",
        PLOT_EXAMPLE,
    )
    plot.add_argument("results", type=Path, help="CSV written by 'cosim run'")
    plot.add_argument("--variables", nargs="+", action="append", default=[], metavar="PATTERN")
    plot.add_argument("--output", "-o", type=Path, metavar="PNG", help="default: <results>.png")
    plot.add_argument("--ssp", help="the SSP the results came from: the units of the axis labels")
    plot.add_argument("--deg", action="store_true", help="rad, rad/s, rad/s2 columns in degrees (units from --ssp)")
