"""``cosim build`` and ``cosim export``: the FMU tooling's subcommands of the ``cosim`` CLI.

Registered through the entry-point group ``cosim.commands`` (``fmus = "fmus.cli:register"``): the orchestrator
calls :func:`register` with its subparsers and the common options (``--debug``, ``-q``, ``-v``). The work is
done by the libraries :mod:`fmus.build` and :mod:`fmus.export`, which know nothing of this CLI; their errors
(:class:`~fmus.build.BuildError`, :class:`~fmus.export.ExportError`) are :class:`orchestrator.CosimError`, which
the CLI prints as one ``error: ...`` line with exit code 1.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from orchestrator.cli import add_subcommand

BUILD_EXAMPLE = """examples:
  cosim build                                      # the four FMUs into build/fmus and models.ssp
  cosim build --dest build/one plant               # one FMU, no SSP
"""
EXPORT_EXAMPLE = """example:
  cosim export dist/fmus                    # build/fmus (rebuilt if older than the sources)
  cosim export dist/fmus --fmus build/fmus  # exactly these FMUs, no build
"""


def cmd_build(args: argparse.Namespace) -> int:
    """``cosim build``: build FMUs (and pack the SSP when all are built); exit 0."""
    from fmus.build import FMUS, build_fmus, pack_ssp

    built = build_fmus(args.dest, args.names or None, jobs=min(4, os.cpu_count() or 1))
    for path in built.values():
        if not args.quiet:
            print(f"built {path}")
    if not args.no_ssp and set(built) == set(FMUS):
        packed = pack_ssp(built, args.ssp)
        if not args.quiet:
            print(f"packed {packed}")
    elif not args.no_ssp and not args.quiet:
        print(f"not packing {args.ssp}: it needs all of {', '.join(FMUS)}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``cosim export``: write the FMUs, models.ssp, requirements.txt and README.txt; exit 0."""
    from fmus.export import export_fmus

    say = (lambda _msg: None) if args.quiet else print
    result = export_fmus(args.dest, args.fmus, rebuild=args.rebuild, say=say)
    say(
        f"ok: exported {len(result.fmus)} FMUs, models.ssp, requirements.txt and README.txt to {result.dest}"
        + (" (FMUs rebuilt)" if result.rebuilt else "")
    )
    return 0


def register(sub, common: argparse.ArgumentParser) -> None:
    """Add ``build`` and ``export`` to the ``cosim`` subparsers ``sub`` (entry point group ``cosim.commands``)."""
    _register_build(sub, common)
    _register_export(sub, common)


def _register_build(sub, common: argparse.ArgumentParser) -> None:
    p = add_subcommand(
        sub,
        "build",
        common,
        cmd_build,
        "build the FMUs and pack models.ssp",
        "Build the project's FMUs with pythonfmu (each in its own process) and pack the SSP from ssp/.",
        BUILD_EXAMPLE,
    )
    p.add_argument("names", nargs="*", help="FMUs to build (default all: plant, controller, eso, command)")
    p.add_argument("--dest", type=Path, default=Path("build/fmus"), metavar="DIR", help="default: build/fmus")
    p.add_argument(
        "--ssp",
        type=Path,
        default=Path("models.ssp"),
        metavar="FILE",
        help="SSP to pack when all FMUs are built (default models.ssp)",
    )
    p.add_argument("--no-ssp", action="store_true", help="build the FMUs only")


def _register_export(sub, common: argparse.ArgumentParser) -> None:
    p = add_subcommand(
        sub,
        "export",
        common,
        cmd_export,
        "write the FMUs and models.ssp for other tools",
        "Copy the four FMUs, pack models.ssp from them, and write requirements.txt (what the FMUs import at run "
        "time) and README.txt (how to host them) into DIR.",
        EXPORT_EXAMPLE,
    )
    p.add_argument("dest", type=Path, metavar="DIR", help="folder to write into (created if missing)")
    source = p.add_mutually_exclusive_group()
    source.add_argument(
        "--fmus",
        type=Path,
        metavar="FOLDER",
        help="take the FMUs from this folder as they are (default: build/fmus, rebuilt when stale)",
    )
    source.add_argument("--rebuild", action="store_true", help="rebuild build/fmus even when it looks fresh")
