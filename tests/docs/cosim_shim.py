"""``cosim`` as the documentation tests run it: the real command line, with long runs shortened.

``test_doc_commands.py`` puts a ``cosim`` script that runs this file first on ``PATH``, so the documented
commands run as written, through :func:`orchestrator.cli.main`, and only their length changes:

``COSIM_DOCTEST_STOP_TIME=S``
    ``run``, ``scenario``, ``simulate``, ``sweep`` and ``montecarlo`` stop at ``min(their stop time, S)``
    (``--stop-time S`` is added when the command gives none); ``reproduce`` runs its configurations for S seconds.
``COSIM_DOCTEST_SAMPLES=N``
    ``--samples`` / ``-n`` is at most N.
"""

from __future__ import annotations

import dataclasses
import os
import sys

TIMED = {"run", "scenario", "simulate", "sweep", "montecarlo"}


def _command(argv: list[str]) -> str | None:
    return next((a for a in argv if not a.startswith("-")), None)


def _cap(argv: list[str], names: tuple[str, ...], limit: float, kind: type, add: bool) -> list[str]:
    """``argv`` with the value of option ``names`` capped at ``limit`` (added if absent and ``add``)."""
    out, found, i = [], False, 0
    while i < len(argv):
        arg = argv[i]
        name, eq, value = arg.partition("=")
        if name in names and (eq or i + 1 < len(argv)):
            if not eq:
                i += 1
                value = argv[i]
            out += [name, str(min(kind(value), kind(limit)))]
            found = True
        else:
            out.append(arg)
        i += 1
    if add and not found:
        out += [names[0], str(limit)]
    return out


def shorten(argv: list[str]) -> list[str]:
    """The command line with the stop time and the number of samples capped as the environment says."""
    command = _command(argv)
    stop = os.environ.get("COSIM_DOCTEST_STOP_TIME")
    samples = os.environ.get("COSIM_DOCTEST_SAMPLES")
    if stop and command in TIMED and "--help" not in argv and "--list" not in argv:
        argv = _cap(argv, ("--stop-time",), float(stop), float, add=True)
    if samples and command in ("montecarlo", "reproduce"):
        argv = _cap(argv, ("--samples", "-n"), int(samples), int, add=False)
    return argv


def _short_reproduce(stop: float) -> None:
    """``cosim reproduce`` has no stop-time option: shorten its runs where the command builds its options."""
    from studies import reproduce as module

    full = module.reproduce

    def reproduce(options, log=print):
        return full(dataclasses.replace(options, stop_time=min(stop, options.stop_time)), log)

    module.reproduce = reproduce


def main() -> int:
    from orchestrator.cli import main as cosim

    argv = shorten(sys.argv[1:])
    stop = os.environ.get("COSIM_DOCTEST_STOP_TIME")
    if stop and _command(argv) == "reproduce":
        _short_reproduce(float(stop))
    return cosim(argv)


if __name__ == "__main__":
    sys.exit(main())
