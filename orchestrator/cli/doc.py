"""``cosim doc``: write (or ``--check``) the Markdown reference pages of :mod:`orchestrator.reference`."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import CosimError
from ..reference import render_reference, stale_pages, write_reference
from .subcommands import add_subcommand

EXAMPLE = """examples:
  cosim doc models.ssp --output-dir docs/reference          # one page per component FMU + index.md
  cosim doc build/fmus/BwbAircraft.fmu --output-dir ref     # any FMI 2.0 FMU
  cosim doc models.ssp --output-dir docs/reference --check  # exit 1 if a committed page is out of date
"""


def cmd_doc(args: argparse.Namespace) -> int:
    """``cosim doc``: write the pages (only those that changed), or with ``--check`` compare them; exit code."""
    pages = render_reference(args.paths)
    out = Path(args.output_dir)
    if args.check:
        stale = stale_pages(pages, out)
        if stale:
            again = " ".join(["cosim doc", *map(str, args.paths), "--output-dir", str(out)])
            raise CosimError(f"{out}: out of date: {', '.join(stale)}; regenerate with `{again}`")
        if not args.quiet:
            print(f"ok: {out}: {len(pages)} pages up to date")
        return 0
    written = write_reference(pages, out)
    if not args.quiet:
        print(f"{out}: {len(pages)} pages, {len(written)} written" + (": " if written else ""), end="")
        print(", ".join(p.name for p in written))
    return 0


def register_doc(sub, common) -> None:
    """Add ``cosim doc`` to the ``cosim`` subparsers."""
    p = add_subcommand(
        sub,
        "doc",
        common,
        cmd_doc,
        "write a Markdown reference of FMU variables",
        "Write one Markdown page per FMU (every variable: name, type, unit, start, variability, description; "
        "capabilities; direct feedthrough) from its modelDescription.xml, plus index.md. An SSP gives one page "
        "per component FMU and its wiring.",
        EXAMPLE,
    )
    p.add_argument("paths", nargs="+", type=Path, metavar="FMU_OR_SSP", help=".fmu files, .ssp files or SSP folders")
    p.add_argument(
        "--output-dir", "-o", type=Path, default=Path("docs/reference"), metavar="DIR", help="default: docs/reference"
    )
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page is missing or differs")
