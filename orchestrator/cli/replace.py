"""``cosim replace``: swap one component's FMU in an SSP (:mod:`orchestrator.replace`), then check the result."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..loader import load_ssp
from ..replace import ReplaceReport, replace_component
from .subcommands import add_subcommand
from .types import from_parser

EXAMPLE = """example:
  cosim replace models.ssp controller build/my/PidController.fmu --output pid.ssp
  cosim replace models.ssp controller MyController.fmu --map M_cmd=pitch_moment --output mine.ssp

Connectors are kept by name (or --map OLD=NEW), with their connections; the others and their connections are
dropped, and so are parameter values the new FMU has no variable for. Everything dropped is listed.
"""


def _map_entry(text: str) -> tuple[str, str]:
    old, sep, new = text.partition("=")
    if not sep or not old.strip() or not new.strip():
        raise ValueError(f"--map '{text}': expected OLD=NEW, e.g. M_cmd=pitch_moment")
    return old.strip(), new.strip()


def register_replace(sub, common) -> None:
    """Add ``cosim replace`` to the ``cosim`` subparsers."""
    p = add_subcommand(
        sub,
        "replace",
        common,
        cmd_replace,
        "swap one component's FMU in an SSP",
        "Write a copy of the SSP in which COMPONENT runs NEW_FMU: connectors and connections the new FMU has are "
        "kept, the others dropped, parameter values that no longer match dropped; all of it listed.",
        EXAMPLE,
    )
    p.add_argument("ssp", type=Path, help="SSP as a .ssp zip, a directory with SystemStructure.ssd, or an .ssd file")
    p.add_argument("component", help="the component to swap (e.g. controller)")
    p.add_argument("fmu", type=Path, metavar="NEW_FMU", help="the FMI 2.0 co-simulation FMU it runs from now on")
    p.add_argument("--output", "-o", type=Path, required=True, metavar="NEW_SSP", help=".ssp file or a new folder")
    p.add_argument("--map", action="append", default=[], type=from_parser(_map_entry), metavar="OLD=NEW",
                   help="a connector or parameter the new FMU names otherwise (repeatable)")  # fmt: skip
    p.add_argument("--ssd", metavar="NAME", help="SSD inside the SSP (default SystemStructure.ssd)")


def cmd_replace(args: argparse.Namespace) -> int:
    """Write the new SSP, list what changed, load it once (a broken result is an error, exit 1)."""
    report = replace_component(args.ssp, args.component, args.fmu, args.output, mapping=dict(args.map), ssd=args.ssd)
    with load_ssp(args.output) as system:
        summary = (
            f"{len(system.components)} components, {len(system.links)} connections, {len(system.warnings)} warnings"
        )
    if not args.quiet:
        print(describe(report))
        print(f"ok: {report.output}: {summary} (cosim info {report.output} shows them)")
    return 0


def describe(report: ReplaceReport) -> str:
    """The lines ``cosim replace`` prints: what was kept, renamed and dropped (names grouped, reasons kept)."""
    lines = [
        f"{report.component}: now {report.source}; {len(report.kept_connections)} connections kept, "
        f"{report.kept_parameters} parameter values kept"
    ]
    lines += [f"  renamed connector {old} -> {new}" for old, new in report.renamed_connectors]
    missing = [c.partition(":")[0] for c in report.dropped_connectors if ": the new FMU has no variable" in c]
    other = [c for c in report.dropped_connectors if ": the new FMU has no variable" not in c]
    if missing:
        lines.append(f"dropped {len(missing)} connectors the new FMU does not have: {', '.join(missing)}")
    lines += [f"dropped connector {c}" for c in other]
    if report.dropped_connections:
        lines.append(f"dropped {len(report.dropped_connections)} connections:")
        lines += [f"  {c}" for c in report.dropped_connections]
    by_file: dict[str, list[str]] = {}
    for p in report.dropped_parameters:
        name, _, origin = p.partition(" (")
        by_file.setdefault(origin.rstrip(")") or "?", []).append(name)
    for origin, names in by_file.items():
        lines.append(f"dropped {len(names)} parameter values of {origin} (no such variable): {', '.join(names)}")
    if report.unconnected_inputs:
        lines.append("inputs of the new FMU nothing drives (they keep their start values): "
                     + ", ".join(report.unconnected_inputs))  # fmt: skip
    return "\n".join(lines)
