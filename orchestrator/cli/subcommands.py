"""How every ``cosim`` subcommand is added: the same common options, a description and an example epilog."""

from __future__ import annotations

import argparse
from collections.abc import Callable

# fmpy's ``--output-interval`` is, for a co-simulation FMU, the communication step (fmpy steps by it and records a
# row per step: docs/other-tools.md); ``cosim`` keeps the step and the rows apart, so it refuses the spelling
# rather than give it a second meaning.
FMPY_OUTPUT_INTERVAL = "not taken: in fmpy it is the communication step; give --step (and --record-interval)"


def add_subcommand(
    sub, name: str, common: argparse.ArgumentParser, func: Callable, help_: str, description: str, example: str
) -> argparse.ArgumentParser:
    """Add the subcommand ``name`` running ``func(args) -> int``; return its parser to add arguments to.

    Parameters
    ----------
    sub : argparse subparsers action
        The ``cosim`` parser's subparsers (what a ``cosim.commands`` entry point's ``register(sub, common)`` gets).
    common : ArgumentParser
        The options of every subcommand (``--debug``, ``--quiet``, ``--verbose``), added as a parent.
    help_, description, example : str
        One line for ``cosim --help``, the subcommand's ``--help`` text, and its epilog (an example command).
    """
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


def fmpy_output_interval(text: str) -> float:
    """The argparse type of ``--output-interval``: always a usage error that says what to give instead."""
    raise argparse.ArgumentTypeError(
        "fmpy's --output-interval is the communication step of a co-simulation FMU: give --step "
        f"{text} instead (a row is recorded every step; cosim run --record-interval thins the rows)"
    )
