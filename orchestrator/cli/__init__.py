"""``cosim``: run, check, inspect and plot SSP co-simulations; simulate one FMU; write FMU reference pages.

The Face of the orchestrator: argparse, terminal output, exit codes. The library (every other module of
:mod:`orchestrator`) never imports this package. One module per command group (:mod:`.run`, :mod:`.simulate`,
:mod:`.doc`), the shared argparse value types in :mod:`.types`; other packages add subcommands through the
``cosim.commands`` entry points (``register(sub, common)``, using :func:`add_subcommand`).

Exit codes: 0 success; 1 a validation or simulation error (``error: ...``); 2 a usage error; 130/143 interrupted
by SIGINT/SIGTERM (results so far are on disk). ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import CosimError, InterruptedRun
from .console import restore_logging, setup_logging
from .doc import register_doc
from .run import RUN_EXAMPLE, register_run
from .simulate import register_simulate
from .subcommands import add_subcommand

__all__ = ["add_subcommand", "build_parser", "main"]

LOG = logging.getLogger("orchestrator")


def build_parser() -> argparse.ArgumentParser:
    """The ``cosim`` parser: the orchestrator's subcommands, then those of installed ``cosim.commands`` extensions."""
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
    register_run(sub, common)  # run, check, info, plot
    register_simulate(sub, common)  # one FMU on its own
    register_doc(sub, common)  # Markdown reference pages from modelDescriptions
    _register_extensions(sub, common)
    return parser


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
    saved_logging = setup_logging(args.quiet, args.verbose)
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
        restore_logging(saved_logging)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
