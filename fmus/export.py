"""``cosim export DIR``: the four FMUs and ``models.ssp`` for other tools, with what they need at run time.

``DIR`` receives ``BwbAircraft.fmu``, ``IfntsmController.fmu``, ``NonlinearEso.fmu``, ``AttitudeCommand.fmu``,
``models.ssp`` (packed from ``ssp/`` and those FMUs), ``requirements.txt`` (the Python packages the FMUs' code
imports at run time, found by reading that code) and ``README.txt`` (the host recipe of
``docs/other-tools.md`` in short).

The FMUs come from ``--fmus FOLDER`` when given; otherwise from ``build/fmus``, rebuilt first (with
:func:`fmus.build.build_fmus`) when an FMU is missing or older than one of its sources. A library: the
``cosim export`` subcommand that calls :func:`export_fmus` is in :mod:`fmus.cli`.
"""

from __future__ import annotations

import ast
import importlib.metadata
import platform
import shutil
import sys
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from fmus.build import FMUS, HERE, REPO, SSP_SOURCE, BuildError, FmuSpec, build_fmus, bundled_sources, pack_ssp
from orchestrator import CosimError

DEFAULT_BUILD = REPO / "build" / "fmus"
PROJECT = "ifntsm-cosim"  # the distribution whose declared dependency ranges requirements.txt reuses
DOC = "docs/other-tools.md"


class ExportError(CosimError):
    """The export cannot be done; the message names the file and what to do (the CLI: one line, exit 1)."""


@dataclass(frozen=True)
class Export:
    """What :func:`export_fmus` wrote."""

    dest: Path
    fmus: dict[str, Path]
    ssp: Path
    requirements: Path
    readme: Path
    rebuilt: bool


# --------------------------------------------------------------------------------------------- freshness


def fmu_sources(spec: FmuSpec) -> list[Path]:
    """Every file whose content goes into (or shapes) the FMU of ``spec``: what it bundles and the builder."""
    return sorted(set(bundled_sources(spec).values())) + [HERE / "build.py", HERE / "elfpatch.py"]


def stale_fmus(build_dir: Path, names: Iterable[str] = tuple(FMUS)) -> list[str]:
    """Names of the FMUs in ``build_dir`` that are missing or older than one of their sources."""
    stale = []
    for name in names:
        fmu = Path(build_dir) / f"{FMUS[name].model_identifier}.fmu"
        if not fmu.is_file() or fmu.stat().st_mtime < max(p.stat().st_mtime for p in fmu_sources(FMUS[name])):
            stale.append(name)
    return stale


def _given_fmus(folder: Path) -> dict[str, Path]:
    paths = {name: Path(folder) / f"{spec.model_identifier}.fmu" for name, spec in FMUS.items()}
    missing = [p.name for p in paths.values() if not p.is_file()]
    if missing:
        raise ExportError(
            f"{folder}: missing {', '.join(missing)}; build them with "
            f"'python -m fmus.build --dest {folder}' or leave out --fmus"
        )
    return paths


def locate_fmus(
    fmu_dir: Path | None, rebuild: bool, say: Callable[[str], None], build_dir: Path = DEFAULT_BUILD
) -> tuple[dict[str, Path], bool]:
    """The four FMU files to export and whether they were (re)built now."""
    if fmu_dir is not None:
        return _given_fmus(fmu_dir), False
    stale = list(FMUS) if rebuild else stale_fmus(build_dir)
    if stale:
        say(f"building {', '.join(stale)} into {build_dir}")
        try:
            build_fmus(build_dir, stale)
        except BuildError as exc:
            raise ExportError(str(exc)) from None
    return _given_fmus(build_dir), bool(stale)


# ------------------------------------------------------------------------------------ runtime imports


def module_name(entry: str) -> str:
    """``resources/pkg/mod.py`` -> ``pkg.mod``; ``resources/pkg/__init__.py`` -> ``pkg``."""
    parts = entry[len("resources/") : -len(".py")].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_names(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Absolute names of every module an AST imports (anywhere, also inside functions)."""
    package = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)  # "from pkg import submodule"
    return names


def runtime_imports(fmu: Path) -> set[str]:
    """Top-level names of the modules from outside the FMU that its Python code imports at run time.

    Follows the imports from the slave module (``resources/slavemodule.txt``) through the modules bundled in
    ``resources/``; an import inside a function counts (it may run).
    """
    with zipfile.ZipFile(fmu) as zf:
        entries = [n for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py")]
        sources = {module_name(n): (zf.read(n), n.endswith("__init__.py")) for n in entries}
        entry = zf.read("resources/slavemodule.txt").decode().strip()
    bundled_tops = {m.split(".")[0] for m in sources}
    external: set[str] = set()
    seen: set[str] = set()
    todo = [entry]
    while todo:
        module = todo.pop()
        if module in seen or module not in sources:
            continue
        seen.add(module)
        text, is_package = sources[module]
        for name in imported_names(ast.parse(text), module, is_package):
            parts = name.split(".")
            if parts[0] not in bundled_tops:
                external.add(parts[0])
            todo.extend(".".join(parts[: i + 1]) for i in range(len(parts)))
    return external


def third_party(modules: Iterable[str]) -> set[str]:
    """The modules that are neither in the standard library nor built into the interpreter."""
    return {m for m in modules if m not in sys.stdlib_module_names and m not in sys.builtin_module_names}


# ----------------------------------------------------------------------------------------- the files


def _declared_ranges() -> dict[str, str]:
    """Distribution name (lower case) -> the version specifier this project declares for it."""
    from packaging.requirements import Requirement

    try:
        requires = importlib.metadata.requires(PROJECT) or []
    except importlib.metadata.PackageNotFoundError:
        return {}
    out = {}
    for text in requires:
        req = Requirement(text)
        if req.marker is None:  # extras (dev, libcosim, ...) are not runtime needs of the FMUs
            out[req.name.lower()] = str(req.specifier)
    return out


def requirement_line(module: str) -> str:
    """``dist<spec>`` for an imported module: the project's declared range if it holds the installed version,
    else ``>=installed major.minor, <next major``; a comment gives the version tested."""
    from packaging.specifiers import SpecifierSet
    from packaging.version import Version

    dists = importlib.metadata.packages_distributions().get(module)
    if not dists:
        return f"{module}  # imported by the FMUs but not installed here: version unknown"
    dist = dists[0]
    installed = Version(importlib.metadata.version(dist))
    declared = _declared_ranges().get(dist.lower())
    if declared and installed in SpecifierSet(declared):
        spec = ",".join(sorted(declared.split(","), reverse=True))  # ">=1.24,<3" reads better than "<3,>=1.24"
    else:
        spec = f">={installed.major}.{installed.minor},<{installed.major + 1}"
    return f"{dist}{spec}  # tested with {dist} {installed}"


def requirements_text(fmus: Mapping[str, Path], built_here: bool) -> str:
    """requirements.txt: the third-party packages the FMUs' code imports, which FMU needs which, and Python."""
    needed: dict[str, list[str]] = {}
    for path in fmus.values():
        for module in sorted(third_party(runtime_imports(path))):
            needed.setdefault(module, []).append(path.stem)
    py = platform.python_version()
    lines = [
        "# Python packages the FMUs import at run time, for the Python that hosts them (pip install -r).",
        "# pythonfmu needs no install: each FMU bundles its runtime in resources/pythonfmu.",
        (
            f"# FMUs built with CPython {py} ({platform.system()} {platform.machine()}); a host must embed this "
            "Python version, with the packages below installed for it."
            if built_here
            else f"# FMUs built elsewhere (exported by CPython {py}): host them with the Python they were built with."
        ),
        "# Host recipe: README.txt and docs/other-tools.md.",
    ]
    for module, users in sorted(needed.items()):
        lines.append(f"# needed by {', '.join(users)}")
        lines.append(requirement_line(module))
    if not needed:
        lines.append("# (the FMUs import nothing outside the standard library)")
    return "\n".join(lines) + "\n"


README = """\
FMI 2.0 co-simulation FMUs of the IFNTSM-ESO aircraft attitude control loop, and the SSP that wires them.

  BwbAircraft.fmu       6-DoF blended-wing-body aircraft (plant), control allocation, actuators
  IfntsmController.fmu  NTSM/FNTSM/IFNTSM sliding-mode attitude controller
  NonlinearEso.fmu      Han's nonlinear extended state observer (disturbance estimate D_hat)
  AttitudeCommand.fmu   the paper's roll/pitch reference pulses
  models.ssp            SSP 1.0 system: the closed loop, parameter sets (resources/*.ssv), 1 ms step,
                        default scenario IFNTSM-ESO with +30 % uncertainty from 5 s
  requirements.txt      Python packages the FMUs import at run time

The FMUs are made with pythonfmu: their binary runs the model's Python code in a CPython interpreter embedded
in the host process.

Python hosts (fmpy, libcosimpy, the project's `cosim`): `pip install -r requirements.txt` in the host's
environment, then for example
    cosim run models.ssp --output run.csv
    python -c "import fmpy; print(fmpy.simulate_fmu('NonlinearEso.fmu', stop_time=1.0, output_interval=1e-3))"
    libcosim: CosimExecution.from_ssp_file('models.ssp', step_size=1_000_000)  (times in ns)

Any other host (C/C++ importer, SIL rig, Simulink, ...), Linux x86-64:
  1. load the shared libpython of the Python version named in requirements.txt globally before the FMU binary
     (LD_PRELOAD=/path/to/libpython3.X.so, or dlopen(..., RTLD_NOW | RTLD_GLOBAL));
  2. put a site-packages holding requirements.txt on PYTHONPATH; do NOT set PYTHONHOME to a virtual
     environment (the host then exits in Py_Initialize);
  3. pass the resource location as file:///abs/path/to/extracted/resources (three slashes);
  4. give a logger callback and loggingOn = fmi2True, or FMU error messages are lost;
  5. after fmi2Fatal, call nothing more on that instance (not even fmi2FreeInstance).

The full recipe, tested with a plain C host, and the comparison with libcosim: {doc} in the source
repository.
"""


def export_fmus(
    dest: Path, fmu_dir: Path | None = None, *, rebuild: bool = False, say: Callable[[str], None] = print
) -> Export:
    """Write the FMUs, models.ssp, requirements.txt and README.txt into ``dest`` (created if needed)."""
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise ExportError(f"{dest}: exists and is not a directory; give a folder to export into")
    if not (SSP_SOURCE / "SystemStructure.ssd").is_file():
        raise ExportError(f"{SSP_SOURCE}: no SystemStructure.ssd; cosim export runs from the source checkout")
    fmus, rebuilt = locate_fmus(fmu_dir, rebuild, say)
    dest.mkdir(parents=True, exist_ok=True)
    copied = {}
    for name, path in fmus.items():
        copied[name] = dest / path.name
        if not (copied[name].exists() and copied[name].samefile(path)):  # exporting into the build folder
            shutil.copyfile(path, copied[name])
    ssp = pack_ssp(copied, dest / "models.ssp")
    requirements = dest / "requirements.txt"
    requirements.write_text(requirements_text(copied, built_here=fmu_dir is None))
    readme = dest / "README.txt"
    readme.write_text(README.format(doc=DOC))
    return Export(dest, copied, ssp, requirements, readme, rebuilt)
