"""How every ``cosim`` subcommand is added: the same common options, a description and an example epilog."""

from __future__ import annotations

import argparse
from collections.abc import Callable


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
