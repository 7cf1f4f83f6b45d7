"""``cosim build``, ``cosim export`` and ``cosim fmu fix``: the FMU tooling's subcommands of the ``cosim`` CLI.

Registered through the entry-point group ``cosim.commands`` (``fmus = "fmus.cli:register"``): the orchestrator
calls :func:`register` with its subparsers and the common options (``--debug``, ``-q``, ``-v``). The work is
done by the libraries :mod:`fmus.build`, :mod:`fmus.export` and :mod:`fmus.fix`, which know nothing of this CLI;
their errors (:class:`~fmus.build.BuildError`, :class:`~fmus.export.ExportError`, :class:`~fmus.fix.FixError`)
are :class:`orchestrator.CosimError`, which the CLI prints as one ``error: ...`` line with exit code 1.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import zipfile
from pathlib import Path

from orchestrator.cli import add_subcommand

BUILD_EXAMPLE = """examples:
  cosim build                                      # the five FMUs into build/fmus and models.ssp
  cosim build --dest build/one plant               # one FMU, no SSP
  cosim build --fmi 3                              # the FMI 3.0 editions into build/fmus/fmi3, models-fmi3.ssp
"""
EXPORT_EXAMPLE = """example:
  cosim export dist/fmus                    # build/fmus (rebuilt if older than the sources)
  cosim export dist/fmus --fmus build/fmus  # exactly these FMUs, no build
  cosim export dist/sc --self-contained     # FMUs with their own Python runtime (docs/self-contained-fmus.md)
  cosim export dist/one --single-fmu --scenario ntsm-nominal   # the closed loop as one FMU (docs/single-fmu.md)
  cosim export dist/fmi3 --fmi 3            # the FMI 3.0 editions (build/fmus/fmi3) and models-fmi3.ssp
"""


def cmd_build(args: argparse.Namespace) -> int:
    """``cosim build``: build FMUs (and pack the SSP when all are built); exit 0."""
    from fmus.build import FMUS, build_fmus, pack_ssp

    if getattr(args, "fmi", "2") == "3":  # the FMI 3.0 editions (fmus.build3): build/fmus/fmi3, models-fmi3.ssp
        from fmus.build3 import build_fmus3 as build_fmus

        args.dest = Path("build/fmus/fmi3") if args.dest == Path("build/fmus") else args.dest
        args.ssp = Path("models-fmi3.ssp") if args.ssp == Path("models.ssp") else args.ssp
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
    if getattr(args, "fmi", "2") == "3":
        return cmd_export_fmi3(args, say)
    if args.single_fmu:
        return cmd_export_single(args, say)
    result = export_fmus(args.dest, args.fmus, rebuild=args.rebuild, say=say, self_contained=args.self_contained)
    say(
        f"ok: exported {len(result.fmus)} FMUs, models.ssp, requirements.txt and README.txt to {result.dest}"
        + (" (FMUs rebuilt)" if result.rebuilt else "")
        + (" (self-contained)" if args.self_contained else "")
    )
    return 0


def cmd_export_fmi3(args: argparse.Namespace, say) -> int:
    """``cosim export --fmi 3``: the FMI 3.0 editions, models-fmi3.ssp, requirements.txt, README.txt; exit 0."""
    from fmus.export import ExportError
    from fmus.export3 import SSP_NAME, export_fmus3

    for flag, used in (("--self-contained", args.self_contained), ("--single-fmu", args.single_fmu)):
        if used:
            raise ExportError(f"{flag} is for the FMI 2.0 editions only; leave out --fmi 3 (docs/fmi3.md)")
    result = export_fmus3(args.dest, args.fmus, rebuild=args.rebuild, say=say)
    say(
        f"ok: exported {len(result.fmus)} FMI 3.0 FMUs, {SSP_NAME}, requirements.txt and README.txt to "
        f"{result.dest}" + (" (FMUs rebuilt)" if result.rebuilt else "")
    )
    return 0


def cmd_export_single(args: argparse.Namespace, say) -> int:
    """``cosim export --single-fmu``: the system (models.ssp, or ``--ssp``) as one FMU in DIR; exit 0."""
    from fmus.export import locate_fmus
    from fmus.single import build_single_fmu

    with tempfile.TemporaryDirectory(prefix="single_ssp_") as tmp:
        ssp = args.ssp
        if ssp is None:
            from fmus.build import pack_ssp

            ssp = pack_ssp(locate_fmus(args.fmus, args.rebuild, say)[0], Path(tmp) / "models.ssp")
        sets, params = _scenario_layers(Path(ssp), args.scenario)
        say(f"building one FMU of {ssp.name}: {args.algorithm}, verified against the orchestrator")
        result = build_single_fmu(
            ssp, args.dest, parameter_sets=sets, params=params + args.param, step=args.step, algorithm=args.algorithm
        )
    say(
        f"ok: {result.path}: {len(result.order)} FMUs ({', '.join(result.order)}), step {result.step:g} s, "
        f"{result.algorithm}, {len(result.outputs)} outputs, {result.parameters} parameters applied; "
        f"matches cosim run to {result.deviation:.1g} of range"
    )
    return 0


def _scenario_layers(ssp: Path, names: list[str]) -> tuple[list, list[str]]:
    """``--scenario NAME``: the parameter set NAME.ssv inside the SSP (as ``cosim run``), else one of the
    paper's configurations (``cosim scenario --list``: its parameter sets and values)."""
    from fmus.single import SingleFmuError
    from studies.scenarios import ScenarioError, run_for

    inside = _ssv_names(ssp)
    sets: list = []
    params: list[str] = []
    for name in names:
        if name in inside:
            sets.append(("scenario", name))
            continue
        try:
            run = run_for(name)
        except ScenarioError as exc:
            where = f"not an .ssv of {ssp.name} ({', '.join(sorted(inside))})"
            raise SingleFmuError(f"--scenario {name}: {where}; {exc}") from None
        sets += [("scenario", s) for s in run.parameter_sets]
        params += [f"{k}={str(v).lower() if isinstance(v, bool) else repr(v)}" for k, v in run.params]
    return sets, params


def _ssv_names(ssp: Path) -> set[str]:
    """Stems of the parameter sets an SSP carries (a zipped .ssp or a folder)."""
    if ssp.is_dir():
        return {p.stem for p in ssp.rglob("*.ssv")}
    if ssp.suffix == ".ssp" and zipfile.is_zipfile(ssp):
        with zipfile.ZipFile(ssp) as z:
            return {Path(n).stem for n in z.namelist() if n.endswith(".ssv")}
    return set()


def cmd_fmu_fix(args: argparse.Namespace) -> int:
    """``cosim fmu fix``: fix a pythonfmu FMU, print what was fixed and what could not be; exit 0."""
    from fmus.fix import fix_fmu

    report = fix_fmu(args.fmu, args.output, self_contained=args.self_contained)
    if not args.quiet:
        for line in report.fixed:
            print(f"fixed: {line}")
        for line in report.not_fixed:
            print(f"not fixed: {line}")
        print(f"ok: wrote {report.path} ({len(report.fixed)} fixes, {len(report.not_fixed)} things left to the author)")
    return 0


def register(sub, common: argparse.ArgumentParser) -> None:
    """Add ``build``, ``export`` and ``fmu`` to the ``cosim`` subparsers ``sub`` (entry point group
    ``cosim.commands``)."""
    _register_build(sub, common)
    _register_export(sub, common)
    _register_fmu(sub, common)


FIX_EXAMPLE = """examples:
  cosim fmu fix MyController.fmu                     # in place
  cosim fmu fix MyController.fmu -o fixed/MyController.fmu
  cosim fmu fix MyController.fmu --self-contained    # also carry a Python runtime (no Python needed on the host)
"""


def _register_fmu(sub, common: argparse.ArgumentParser) -> None:
    group = sub.add_parser(
        "fmu",
        help="tools for single FMUs (cosim fmu fix)",
        description="Tools that work on one FMU file.",
        epilog="example:\n  cosim fmu fix MyController.fmu",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions = group.add_subparsers(dest="fmu_command", metavar="ACTION", required=True)
    p = add_subcommand(
        actions,
        "fix",
        common,
        cmd_fmu_fix,
        "give a pythonfmu 0.7 FMU what cosim build gives its own FMUs",
        "Fix a pythonfmu 0.7 FMU: complete its modelDescription where that can be derived (discrete variability, "
        "InitialUnknowns, ...), report what cannot, disable pythonfmu's exit crash and make it self-loading (it "
        "finds and starts CPython 3.11 itself, in any host: docs/other-tools.md).",
        FIX_EXAMPLE,
    )
    p.add_argument("fmu", type=Path, metavar="IN.fmu", help="the pythonfmu FMU to fix")
    p.add_argument("-o", "--output", type=Path, metavar="OUT.fmu", help="write here (default: replace IN.fmu)")
    p.add_argument(
        "--self-contained",
        action="store_true",
        help="also carry a Python runtime in the FMU (docs/self-contained-fmus.md)",
    )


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
    p.add_argument(
        "--fmi",
        choices=("2", "3"),
        default="2",
        help="FMI version of the editions to build (default 2; 3: pythonfmu3, into build/fmus/fmi3 and "
        "models-fmi3.ssp unless --dest/--ssp say otherwise; docs/fmi3.md)",
    )


def _register_export(sub, common: argparse.ArgumentParser) -> None:
    p = add_subcommand(
        sub,
        "export",
        common,
        cmd_export,
        "write the FMUs and models.ssp for other tools",
        "Copy the five FMUs, pack models.ssp from them, and write requirements.txt (what the FMUs import at run "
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
    p.add_argument(
        "--fmi",
        choices=("2", "3"),
        default="2",
        help="FMI version of the editions to export (default 2; 3: the FMI 3.0 editions from build/fmus/fmi3 "
        "and models-fmi3.ssp; docs/fmi3.md)",
    )
    p.add_argument(
        "--self-contained",
        action="store_true",
        help="each FMU carries its own Python runtime: runs on Linux x86-64 with no Python installed "
        "(docs/self-contained-fmus.md)",
    )
    _register_single(p)


def _register_single(p: argparse.ArgumentParser) -> None:
    from orchestrator.cli.types import number

    one = p.add_argument_group("one FMU of the whole system (docs/single-fmu.md)")
    one.add_argument(
        "--single-fmu",
        action="store_true",
        help="write only DIR/<System>.fmu: the SSP's FMUs in one FMU container, parameters applied, every output "
        "exposed as component.variable",
    )
    one.add_argument("--ssp", type=Path, metavar="FILE", help="the system (default: models.ssp of the FMUs above)")
    one.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME",
        help="apply NAME.ssv of the SSP (as cosim run), or a configuration of cosim scenario --list (repeatable)",
    )
    one.add_argument(
        "--param", action="append", default=[], metavar="COMP.VAR=VALUE", help="set one parameter (applied last)"
    )
    one.add_argument("--step", type=number, metavar="S", help="internal step (default: the SSD's step annotation)")
    one.add_argument(
        "--algorithm",
        choices=("jacobi", "gauss-seidel"),
        default="jacobi",
        help="jacobi (default, as cosim run --algorithm jacobi) or gauss-seidel in the embedding order",
    )
