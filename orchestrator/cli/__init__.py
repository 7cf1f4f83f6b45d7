"""``cosim``: run, check, inspect and plot SSP co-simulations; simulate one FMU; write FMU reference pages.

The Face of the orchestrator: argparse, terminal output, exit codes. The library (every other module of
:mod:`orchestrator`) never imports this package. One module per command group (:mod:`.run`, :mod:`.simulate`,
:mod:`.doc`), the shared argparse value types in :mod:`.types`; other packages add subcommands through the
``cosim.commands`` entry points (``register(sub, common)``, using :func:`add_subcommand`).

Exit codes: 0 success; 1 a validation or simulation error (``error: ...``); 2 a usage error; 130/143 interrupted
by SIGINT/SIGTERM (results so far are on disk); 141 stdout closed by its reader (``cosim info x | head``: no
traceback). ``--debug`` shows tracebacks; ``--debug``, ``-q`` and ``-v`` go before or after the subcommand.

An extension may add advice to a subcommand's error line: ``parser.set_defaults(error_hint=f)`` with
``f(args, exc) -> str | None`` (the paper's plug-in names ``cosim scenario`` for a configuration name given to
``cosim run --scenario``).
"""

from __future__ import annotations

import argparse
import io
import logging
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from .. import __version__, supervisor
from ..errors import CosimError, InterruptedRun
from .console import restore_logging, setup_logging, tidy_fmu_text
from .doc import register_doc
from .replace import register_replace
from .run import RUN_EXAMPLE, register_run
from .simulate import register_simulate
from .subcommands import add_subcommand
from .types import CosimArgumentParser

__all__ = ["add_subcommand", "build_parser", "main", "parse_args", "report_failure"]

LOG = logging.getLogger("orchestrator")


GLOBAL_OPTIONS = ("debug", "quiet", "verbose")


def _common_options(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """``--debug``, ``-q``, ``-v``: on every subcommand (``prefix`` "") and before it (``prefix`` "global_")."""
    parser.add_argument("--debug", action="store_true", dest=f"{prefix}debug", help="show tracebacks")
    parser.add_argument(
        "-q", "--quiet", action="store_true", dest=f"{prefix}quiet", help="no progress bar, summary or warnings"
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        dest=f"{prefix}verbose",
        help="more messages (-vv: FMU debug logs)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``cosim`` parser: the orchestrator's subcommands, then those of installed ``cosim.commands`` extensions.

    ``--debug``, ``-q`` and ``-v`` work before the subcommand (``cosim -v check``) and after it: the top level
    keeps them under ``global_*`` names (a subparser's defaults would overwrite the same names), and
    :func:`parse_args` merges both.
    """
    common = argparse.ArgumentParser(add_help=False)
    _common_options(common)
    parser = CosimArgumentParser(  # reads --start-time -1e3 as a number
        prog="cosim",
        description="SSP co-simulation of FMI 2.0 FMUs.",
        epilog=RUN_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _common_options(parser, "global_")
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register_run(sub, common)  # run, check, info, plot
    register_simulate(sub, common)  # one FMU on its own
    register_doc(sub, common)  # Markdown reference pages from modelDescriptions
    register_replace(sub, common)  # swap one component's FMU
    _register_extensions(sub, common)
    return parser


def parse_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """``parser.parse_args(argv)`` with the options given before the subcommand merged into those after it."""
    args = parser.parse_args(argv)
    args.debug = args.debug or args.global_debug
    args.quiet = args.quiet or args.global_quiet
    args.verbose = args.verbose + args.global_verbose
    return args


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
        args = parse_args(parser, argv)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help/--version exit 0
        return int(exc.code or 0)
    if supervisor.wanted(args, argv):  # run/simulate from the shell: the run in a child the CLI watches
        return supervisor.supervise(lambda: run_command(args))
    return run_command(args)


def run_command(args: argparse.Namespace) -> int:
    """Run the parsed command: logging, SIGTERM as an interrupt, errors as one line (see :func:`report_failure`)."""
    console = setup_logging(args.quiet, args.verbose)
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt) if _in_main_thread() else None
    try:
        return args.func(args)
    except (KeyboardInterrupt, CosimError, BrokenPipeError) as exc:
        if args.debug and not isinstance(exc, BrokenPipeError):
            raise
        return report_failure(args, exc, console)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        restore_logging(console)


def report_failure(args: argparse.Namespace, exc: BaseException, console=None) -> int:
    """The one line ``cosim`` prints for a failed command, and its exit code (see the module docstring).

    ``console`` (what :func:`~.console.setup_logging` returned) releases the FMU error messages it held back,
    but those the error line repeats. A results file is named only when it holds at least one row.
    """
    message = tidy_fmu_text(str(exc))
    if console is not None:
        console.release(message)
    if isinstance(exc, BrokenPipeError):  # `cosim info x | head`: the reader left; say nothing more
        _silence_stdout()
        return 141
    where = getattr(exc, "results_path", None)
    where = where if where is not None and _has_rows(Path(where)) else None
    if isinstance(exc, InterruptedRun):
        print(f"interrupted: {exc}" + (f"; results so far in {where}" if where else ""), file=sys.stderr)
        return exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        print("interrupted", file=sys.stderr)
        return 130
    hint = getattr(args, "error_hint", None)  # an extension's advice (set_defaults(error_hint=...))
    extra = hint(args, exc) if hint is not None else None
    # ValidationError included: its message lists every problem, one per line
    line = f"error: {message}" + (f" (results up to the failure in {where})" if where else "")
    print(line + (f"; {extra}" if extra else ""), file=sys.stderr)
    return 1


def _has_rows(path: Path) -> bool:
    """Whether a results CSV holds a row below its header (a run that failed at t0 wrote none)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return bool(f.readline()) and bool(f.readline().strip())
    except OSError:
        return False


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, io.UnsupportedOperation):
        pass


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
