"""``cosim``: run, check, inspect and plot SSP co-simulations.

Exit codes: 0 success; 1 a validation or simulation error (``error: ...``); 2 a usage error; 130/143 interrupted
by SIGINT/SIGTERM (results so far are on disk). ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .archive import ArchiveLimits
from .errors import CosimError, InterruptedRun

LOG = logging.getLogger("orchestrator")

RUN_EXAMPLE = """example:
  cosim run models.ssp --stop-time 20 --step 0.005 --scenario uncertain_plus \\
      --param controller.law=0 --output results/run.csv --variables 'plant.*' --plot
"""
CHECK_EXAMPLE = "example:\n  cosim check models.ssp\n"
INFO_EXAMPLE = "example:\n  cosim info models.ssp\n"
PLOT_EXAMPLE = "example:\n  cosim plot results/run.csv --variables 'plant.theta*' --output theta.png\n"


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.name.startswith("orchestrator.fmu"):
            return msg  # "[component] message" already
        if record.levelno >= logging.ERROR:
            return f"error: {msg}"
        if record.levelno >= logging.WARNING:
            return f"warning: {msg}"
        return msg


def _setup_logging(quiet: bool, verbose: int) -> tuple:
    """Route the orchestrator's log to stderr as ``warning: ...``; returns the state to restore afterwards."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter())
    root = logging.getLogger("orchestrator")
    saved = (root.handlers[:], root.propagate, root.level)
    root.handlers[:] = [handler]
    root.propagate = False
    root.setLevel(
        logging.ERROR if quiet else logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    )
    return saved


def _restore_logging(saved: tuple) -> None:
    root = logging.getLogger("orchestrator")
    root.handlers[:], root.propagate = saved[0], saved[1]
    root.setLevel(saved[2])


# ----------------------------------------------------------------------------------------------- run


def _limits(args) -> ArchiveLimits:
    return ArchiveLimits(max_total_bytes=int(args.max_unpacked_mb * 2**20))


def _parameter_sets(args) -> list:
    return [*args.parameter_set, *(("scenario", s) for s in args.scenario)]


def _run_options(args, output: Path, progress):
    from .master import RunOptions

    return RunOptions(
        start_time=args.start_time,
        stop_time=args.stop_time,
        step=args.step,
        algorithm=args.algorithm,
        order=args.order.split(",") if args.order else None,
        output_interval=args.output_interval,
        variables=_variables(args),
        output=output,
        keep_array=False,
        progress=progress,
        handle_signals=True,
        step_timeout=args.step_timeout,
    )


def _variables(args) -> list[str] | None:
    return [v for group in args.variables for v in group] or None


def cmd_run(args) -> int:
    from .errors import SimulationError
    from .loader import load_ssp
    from .master import Simulation

    output = args.output or Path(Path(args.ssp).stem + ".csv")
    bar = _progress_bar(args)
    with load_ssp(
        args.ssp, ssd=args.ssd, parameter_sets=_parameter_sets(args), params=args.param, limits=_limits(args)
    ) as system:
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
        print(
            f"ok: {info.steps} steps of {info.step:g} s ({info.algorithm}), {info.simulated_time:g} s simulated "
            f"in {info.wall_time:.3g} s wall (real-time factor {info.real_time_factor:.3g}); "
            f"{info.rows} rows in {output}"
        )
    if args.plot:
        _plot_run(args, output)
    return 0


def _plot_run(args, output: Path) -> None:
    from .plot import plot_results
    from .results import read_results

    written = plot_results(
        read_results(output),
        output.with_suffix(".png"),
        _variables(args),
        per_component=True,
        title=Path(args.ssp).name,
    )
    if not args.quiet:
        print("plots: " + ", ".join(str(p) for p in written))


class _Progress:
    """A tqdm bar on stderr, created at the first report (when the number of steps is known)."""

    def __init__(self) -> None:
        self.bar = None

    def update_to(self, k: int, n: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=n, unit="step", file=sys.stderr, leave=False, dynamic_ncols=True)
        self.bar.update(k - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress_bar(args) -> _Progress | None:
    """Only on a terminal, and not with --quiet."""
    return None if args.quiet or not sys.stderr.isatty() else _Progress()


# ------------------------------------------------------------------------------------- check and info


def cmd_check(args) -> int:
    from .loader import load_ssp
    from .master import make_grid

    with load_ssp(
        args.ssp,
        ssd=args.ssd,
        parameter_sets=_parameter_sets(args),
        params=args.param,
        limits=_limits(args),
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


def cmd_info(args) -> int:
    from .loader import load_ssp
    from .order import gauss_seidel_order

    with load_ssp(
        args.ssp, ssd=args.ssd, parameter_sets=_parameter_sets(args), params=args.param, limits=_limits(args)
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
        for w in system.warnings:
            print(f"warning: {w}")
    return 0


def cmd_plot(args) -> int:
    from .plot import plot_results
    from .results import read_results

    out = args.output or Path(args.results).with_suffix(".png")
    written = plot_results(read_results(args.results), out, _variables(args), title=Path(args.results).name)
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
        type=float,
        default=2048.0,
        metavar="MB",
        help="refuse archives that unpack to more than this (zip-bomb guard; default 2048)",
    )


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None


def _subcommand(sub, name: str, common, func, help_: str, description: str, example: str):
    p = sub.add_parser(
        name,
        parents=[common],
        help=help_,
        description=description,
        epilog=example,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.set_defaults(func=func)
    return p


def _add_run_arguments(run: argparse.ArgumentParser) -> None:
    _ssp_arguments(run)
    run.add_argument("--start-time", type=_number, metavar="S", help="default: DefaultExperiment or 0")
    run.add_argument("--stop-time", type=_number, metavar="S", help="default: DefaultExperiment stopTime")
    run.add_argument("--step", type=_number, metavar="S", help="default: the SSD's step annotation")
    run.add_argument("--output-interval", type=_number, metavar="S", help="a multiple of the step")
    run.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    run.add_argument("--order", metavar="A,B,C", help="Gauss-Seidel stepping order (every component once)")
    run.add_argument("--output", "-o", type=Path, metavar="CSV", help="results file (default: <ssp name>.csv)")
    run.add_argument(
        "--variables",
        nargs="+",
        action="append",
        default=[],
        metavar="PATTERN",
        help="glob patterns of component.variable to record (default: every output)",
    )
    run.add_argument("--plot", action="store_true", help="also write PNG plots next to the CSV")
    run.add_argument(
        "--step-timeout",
        type=_number,
        metavar="S",
        help="stop when one FMU's step takes more than S s of wall time (a hung FMU); default: no limit",
    )


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show tracebacks")
    common.add_argument("-q", "--quiet", action="store_true", help="no progress bar, summary or warnings")
    common.add_argument("-v", "--verbose", action="count", default=0, help="more messages (-vv: FMU debug logs)")
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="SSP co-simulation of FMI 2.0 FMUs.",
        epilog=RUN_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_run_arguments(
        _subcommand(
            sub,
            "run",
            common,
            cmd_run,
            "simulate an SSP",
            "Simulate an SSP with a fixed-step master; results are written as the run goes.",
            RUN_EXAMPLE,
        )
    )
    _ssp_arguments(
        _subcommand(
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
        _subcommand(
            sub,
            "info",
            common,
            cmd_info,
            "describe an SSP",
            "Components, connectors, connections, parameters.",
            INFO_EXAMPLE,
        )
    )
    plot = _subcommand(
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
    from .simulate import register_simulate  # cosim simulate: one FMU on its own

    register_simulate(sub, common)
    from .doc import register_doc  # cosim doc: Markdown reference pages from modelDescriptions

    register_doc(sub, common)
    _register_extensions(sub, common)
    return parser


def add_subcommand(sub, name: str, common, func, help_: str, description: str, example: str):
    """Add a subcommand with the common options (for extensions registered under ``cosim.commands``)."""
    return _subcommand(sub, name, common, func, help_, description, example)


def _register_extensions(sub, common) -> None:
    """Subcommands of other installed packages: entry points ``cosim.commands`` = ``register(sub, common)``.

    A broken extension must not take the core commands down: it is skipped with a warning.
    """
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group="cosim.commands"), key=lambda e: e.name):
        try:
            ep.load()(sub, common)
        except (ImportError, AttributeError) as exc:
            LOG.warning("cosim extension '%s' (%s) not loaded: %s", ep.name, ep.value, exc)


def _raise_interrupt(signum, frame):
    raise InterruptedRun(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``cosim`` and ``python -m orchestrator``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help/--version exit 0
        return int(exc.code or 0)
    saved_logging = _setup_logging(args.quiet, args.verbose)
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt) if _in_main_thread() else None
    try:
        return args.func(args)
    except InterruptedRun as exc:
        if args.debug:
            raise
        where = getattr(exc, "results_path", None)
        print(f"interrupted: {exc}" + (f"; results so far in {where}" if where else ""), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        if args.debug:
            raise
        print("interrupted", file=sys.stderr)
        return 130
    except CosimError as exc:  # ValidationError included: its message lists every problem, one per line
        if args.debug:
            raise
        where = getattr(exc, "results_path", None)
        print(f"error: {exc}" + (f" (results up to the failure in {where})" if where else ""), file=sys.stderr)
        return 1
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        _restore_logging(saved_logging)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
