"""argparse value types shared by every ``cosim`` subcommand (the orchestrator's and its extensions').

Each is a ``type=`` callable: it returns the converted value or raises :class:`argparse.ArgumentTypeError`, which
argparse reports as ``cosim <command>: error: argument --x: <message>`` with exit code 2 (a usage error).

Example::

    p.add_argument("--stop-time", type=positive_number, metavar="S")
    p.add_argument("--jobs", type=positive_int, metavar="N")
    p.add_argument("--param", type=assignment("--param", "COMPONENT.VARIABLE=VALUE"), action="append")
    p.add_argument("--grid", type=from_parser(parse_grid), action="append")
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from typing import TypeVar

from ..params import split_assignment

T = TypeVar("T")


# what argparse takes for a negative number rather than an option: also 1e3 forms, inf and nan (its own
# pattern, ^-\d+$|^-\d*\.\d+$, makes ``--start-time -1e3`` a usage error)
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class CosimArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` that reads ``-1e3`` (and ``-inf``) as a value, not as an option.

    Its subparsers are of the same class (argparse creates them with the parent's class).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER


def number(text: str) -> float:
    """Any float (``inf`` and ``nan`` included: the library checks ranges and names the option's meaning)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None


def finite_number(text: str) -> float:
    """A finite float (no ``nan``, ``inf``; ``1e999`` overflows to inf and is refused too)."""
    value = number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def positive_number(text: str) -> float:
    """A finite float > 0 (a time, a step, a timeout [s], a size)."""
    value = number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (a count: jobs, samples)."""
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return value


def from_parser(parse: Callable[[str], T]) -> Callable[[str], T]:
    """An argparse type from a parser that raises :class:`ValueError` (its message becomes the usage error).

    The wrapper keeps ``parse.__name__`` (argparse names the type by it in some messages).
    """

    def convert(text: str) -> T:
        try:
            return parse(text)
        except ValueError as exc:  # UsageError included
            raise argparse.ArgumentTypeError(str(exc)) from None

    convert.__name__ = getattr(parse, "__name__", "value")
    convert.__doc__ = parse.__doc__
    return convert


def assignment(option: str, example: str = "NAME=VALUE", *, allow_empty: bool = True) -> Callable[[str], str]:
    """An argparse type checking ``NAME=VALUE`` with :func:`orchestrator.params.split_assignment`.

    Returns the text unchanged (the command splits it again, or hands it to :func:`orchestrator.load_ssp`).
    """

    def check(text: str) -> str:
        split_assignment(text, option, example=example, allow_empty=allow_empty)
        return text

    check.__name__ = "assignment"
    return from_parser(check)
