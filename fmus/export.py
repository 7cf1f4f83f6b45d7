"""``cosim export DIR``: the five FMUs and ``models.ssp`` for other tools, with what they need at run time.

``DIR`` receives ``BwbAircraft.fmu``, ``IfntsmController.fmu``, ``NonlinearEso.fmu``, ``AttitudeCommand.fmu``,
``SensorSuite.fmu``, ``models.ssp`` (packed from ``ssp/`` and those FMUs), ``requirements.txt`` (the Python
packages the FMUs' code imports at run time, found by reading that code) and ``README.txt`` (the host recipe of
``docs/other-tools.md`` in short).

The FMUs come from ``--fmus FOLDER`` when given; otherwise from ``build/fmus``, rebuilt first (with
:func:`fmus.build.build_fmus`) when an FMU is missing or older than one of its sources. A library: the
``cosim export`` subcommand that calls :func:`export_fmus` is in :mod:`fmus.cli`.
"""

from __future__ import annotations

import importlib.metadata
import platform
import shutil
import zipfile
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from fmus.build import FMUS, HERE, REPO, SSP_SOURCE, BuildError, FmuSpec, build_fmus, bundled_sources, pack_ssp
from fmus.selfload import (  # module_name and imported_names: re-exported for the bundle test
    CONFIG_NAME,
    PLATFORM_DIRS,
    imported_names,  # noqa: F401
    imports_from_entries,
    module_name,  # noqa: F401
    third_party,
)
from orchestrator import CosimError

DEFAULT_BUILD = REPO / "build" / "fmus"
PROJECT = "ifntsm-cosim"  # the distribution whose declared dependency ranges requirements.txt reuses
DOC = "docs/other-tools.md"
BUILDER = ("build.py", "elfpatch.py", "selfload.py")  # the tooling in fmus/ that shapes every FMU's bytes


def config_name(fmi_version: int = 2) -> str:
    """Archive name of the selfload.cfg in which a self-loading FMU says which Python it needs."""
    return f"{PLATFORM_DIRS[fmi_version]}/pythonfmu/{CONFIG_NAME}"


CONFIG = config_name(2)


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
    runtimes: dict = field(default_factory=dict)  # name -> fmus.runtime.RuntimeReport (--self-contained)


# --------------------------------------------------------------------------------------------- freshness


def fmu_sources(
    spec: FmuSpec,
    bundled: Callable[[FmuSpec], dict[str, Path]] = bundled_sources,
    builder: Iterable[str] = BUILDER,
) -> list[Path]:
    """Every file whose content goes into (or shapes) the FMU of ``spec``: what it bundles and the builder.

    ``bundled`` and ``builder`` name the edition's (FMI 3.0: ``fmus.build3.bundled_sources3``, plus build3.py).
    """
    tooling = [*(HERE / n for n in builder), *sorted((HERE / "shim").iterdir())]
    return sorted(set(bundled(spec).values())) + [p for p in tooling if p.is_file()]


def stale_fmus(
    build_dir: Path,
    names: Iterable[str] = tuple(FMUS),
    sources: Callable[[FmuSpec], list[Path]] = fmu_sources,
) -> list[str]:
    """Names of the FMUs in ``build_dir`` that are missing or older than one of their ``sources``."""
    stale = []
    for name in names:
        fmu = Path(build_dir) / f"{FMUS[name].model_identifier}.fmu"
        if not fmu.is_file() or fmu.stat().st_mtime < max(p.stat().st_mtime for p in sources(FMUS[name])):
            stale.append(name)
    return stale


def given_fmus(folder: Path, builder: str = "fmus.build") -> dict[str, Path]:
    """The FMU files of ``folder`` by name; :class:`ExportError` naming the missing ones and ``builder``."""
    paths = {name: Path(folder) / f"{spec.model_identifier}.fmu" for name, spec in FMUS.items()}
    missing = [p.name for p in paths.values() if not p.is_file()]
    if missing:
        raise ExportError(
            f"{folder}: missing {', '.join(missing)}; build them with "
            f"'python -m {builder} --dest {folder}' or leave out --fmus"
        )
    return paths


def locate_fmus(
    fmu_dir: Path | None, rebuild: bool, say: Callable[[str], None], build_dir: Path = DEFAULT_BUILD
) -> tuple[dict[str, Path], bool]:
    """The four FMU files to export and whether they were (re)built now."""
    if fmu_dir is not None:
        return given_fmus(fmu_dir), False
    stale = list(FMUS) if rebuild else stale_fmus(build_dir)
    if stale:
        say(f"building {', '.join(stale)} into {build_dir}")
        try:
            build_fmus(build_dir, stale)
        except BuildError as exc:
            raise ExportError(str(exc)) from None
    return given_fmus(build_dir), bool(stale)


# ------------------------------------------------------------------------------------ runtime imports


def runtime_imports(fmu: Path) -> set[str]:
    """Top-level names of the modules from outside the FMU that its Python code imports at run time.

    Follows the imports from the slave module (``resources/slavemodule.txt``) through the modules bundled in
    ``resources/``; an import inside a function counts (it may run). :func:`fmus.selfload.imports_from_entries`
    on the FMU file.
    """
    with zipfile.ZipFile(fmu) as zf:
        names = [n for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py")]
        entries = {n: zf.read(n) for n in [*names, "resources/slavemodule.txt"]}
    return imports_from_entries(entries)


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


def needed_python(fmu: Path, fmi_version: int = 2) -> str | None:
    """The ``major.minor`` a self-loading FMU asks for (``python=`` of its selfload.cfg); None if not self-loading."""
    config = config_name(fmi_version)
    with zipfile.ZipFile(fmu) as zf:
        if config not in zf.namelist():
            return None
        lines = zf.read(config).decode().splitlines()
    return next((line.partition("=")[2] for line in lines if line.startswith("python=")), None)


def python_lines(fmus: Mapping[str, Path], built_here: bool, fmi_version: int = 2) -> list[str]:
    """The comment lines saying which Python the FMUs need: what their shim accepts (any patch release of one
    major.minor, measured: docs/other-tools.md), not the exact version that happened to build them."""
    py = platform.python_version()
    source = "built" if built_here else "exported"
    versions = {needed_python(path, fmi_version) for path in fmus.values()}
    if None in versions or len(versions) != 1:
        return [
            f"# Some FMUs are not self-loading ({source} by CPython {py}): host them with the Python they were "
            "built with, loaded as docs/other-tools.md describes."
        ]
    (version,) = versions
    return [
        f"# Python: any CPython {version} (every {version}.x patch release) with its shared library "
        f"libpython{version}.so.1.0; the FMUs find it",
        f"# themselves (no environment variable needed), and refuse other versions. {source.capitalize()} by "
        f"CPython {py} ({platform.system()} {platform.machine()}).",
    ]


# FMI version -> (what the FMUs are called, their pythonfmu, the recipe) in requirements.txt
_REQUIREMENTS_WORDS = {
    2: ("FMUs", "pythonfmu", "docs/other-tools.md"),
    3: ("FMI 3.0 FMUs", "pythonfmu3", "docs/other-tools.md (FMI 3.0 section)"),
}


def requirements_text(fmus: Mapping[str, Path], built_here: bool, fmi_version: int = 2) -> str:
    """requirements.txt: the third-party packages the FMUs' code imports, which FMU needs which, and Python."""
    needed: dict[str, list[str]] = {}
    for path in fmus.values():
        for module in sorted(third_party(runtime_imports(path))):
            needed.setdefault(module, []).append(path.stem)
    what, runtime, recipe = _REQUIREMENTS_WORDS[fmi_version]
    lines = [
        f"# Python packages the {what} import at run time, for the Python that hosts them (pip install -r).",
        f"# {runtime} needs no install: each FMU bundles its runtime in resources/{runtime}.",
        *python_lines(fmus, built_here, fmi_version),
        f"# Host recipe: README.txt and {recipe}.",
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
  SensorSuite.fmu       attitude and rate sensors (lag, delay, bias, noise, quantization; identity by default)
  models.ssp            SSP 1.0 system: the closed loop, parameter sets (resources/*.ssv), 1 ms step,
                        default scenario IFNTSM-ESO with +30 % uncertainty from 5 s
  requirements.txt      Python packages the FMUs import at run time

The FMUs are made with pythonfmu: they run the model's Python code in a CPython interpreter embedded in the
host process. They are self-loading: binaries/linux64/<name>.so finds a CPython of the version named in
requirements.txt (any patch release) and starts it itself.

Python hosts (fmpy, libcosimpy, the project's `cosim`): `pip install -r requirements.txt` in the host's
environment, then for example
    cosim run models.ssp --output run.csv
    python -c "import fmpy; print(fmpy.simulate_fmu('NonlinearEso.fmu', stop_time=1.0, output_interval=1e-3))"
    libcosim: CosimExecution.from_ssp_file('models.ssp', step_size=1_000_000)  (times in ns)

Any other host (C/C++ importer, SIL rig, Simulink, ...), Linux x86-64:
  1. install that CPython with its shared library (Debian/Ubuntu: apt install libpython3.11), and the
     packages of requirements.txt for it unless the machine that built the FMUs is this one; nothing else:
     no LD_PRELOAD, PYTHONPATH or PYTHONHOME (the FMUs load with dlopen(RTLD_NOW | RTLD_LOCAL) under env -i);
     COSIM_LIBPYTHON=/path/to/libpython3.11.so.1.0 (and COSIM_PYTHONHOME=<its prefix>) choose another one;
  2. pass the resource location as file:///abs/path/to/extracted/resources (three slashes);
  3. give a logger callback and loggingOn = fmi2True, or FMU error messages are lost (also the one that
     says which Python was searched for, when none is found);
  4. after fmi2Fatal, call nothing more on that instance (not even fmi2FreeInstance).
The win64 binaries are pythonfmu's, unchanged: on Windows none of this applies and nothing is tested.

The full recipe, tested with a plain C host, and the comparison with libcosim: {doc} in the source
repository.
"""


def export_fmus(
    dest: Path,
    fmu_dir: Path | None = None,
    *,
    rebuild: bool = False,
    say: Callable[[str], None] = print,
    self_contained: bool = False,
) -> Export:
    """Write the FMUs, models.ssp, requirements.txt and README.txt into ``dest`` (created if needed).

    ``self_contained``: each FMU carries its own Python runtime (:func:`fmus.runtime.self_contained_fmu`).
    """
    dest = check_export_dest(dest)
    fmus, rebuilt = locate_fmus(fmu_dir, rebuild, say)
    copied = copy_fmus(fmus, dest, self_contained)
    runtimes = _carry_runtimes(copied, say) if self_contained else {}
    ssp = pack_ssp(copied, dest / "models.ssp")
    readme = README.format(doc=DOC) + (SELF_CONTAINED_README if self_contained else "")
    requirements, readme = write_texts(dest, requirements_text(copied, built_here=fmu_dir is None), readme)
    return Export(dest, copied, ssp, requirements, readme, rebuilt, runtimes)


def check_export_dest(dest: Path) -> Path:
    """``dest`` as a Path; :class:`ExportError` if it is a file or the SSP sources are not here (both editions)."""
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise ExportError(f"{dest}: exists and is not a directory; give a folder to export into")
    if not (SSP_SOURCE / "SystemStructure.ssd").is_file():
        raise ExportError(f"{SSP_SOURCE}: no SystemStructure.ssd; cosim export runs from the source checkout")
    return dest


def copy_fmus(fmus: Mapping[str, Path], dest: Path, self_contained: bool = False) -> dict[str, Path]:
    """Copy the FMU files into ``dest`` (created); name -> copy. Exporting into the build folder copies nothing."""
    dest.mkdir(parents=True, exist_ok=True)
    copied = {}
    for name, path in fmus.items():
        copied[name] = dest / path.name
        if not (copied[name].exists() and copied[name].samefile(path)):  # exporting into the build folder
            shutil.copyfile(path, copied[name])
        elif self_contained:
            raise ExportError(f"{dest}: holds the FMUs to export; give another folder for --self-contained")
    return copied


def write_texts(dest: Path, requirements: str, readme: str) -> tuple[Path, Path]:
    """Write ``dest/requirements.txt`` and ``dest/README.txt``; return their paths."""
    requirements_path, readme_path = dest / "requirements.txt", dest / "README.txt"
    requirements_path.write_text(requirements)
    readme_path.write_text(readme)
    return requirements_path, readme_path


SELF_CONTAINED_README = """
These FMUs are self-contained: each carries its own CPython runtime (binaries/linux64/python: libpython, the part
of the standard library the model imports, numpy where the model imports it), so a Linux x86-64 host needs no
Python at all, only glibc and libstdc++ (docs/self-contained-fmus.md). In a Python host they use the host's own
interpreter and packages, as the default FMUs do.
"""


def _carry_runtimes(fmus: Mapping[str, Path], say: Callable[[str], None]) -> dict:
    """Give every exported FMU its own runtime, in place; name -> :class:`fmus.runtime.RuntimeReport`."""
    from fmus.runtime import RuntimeBundleError, self_contained_fmu

    reports = {}
    for name, path in fmus.items():
        try:
            reports[name] = self_contained_fmu(path, path)
        except RuntimeBundleError as exc:
            raise ExportError(f"{path.name}: cannot make it self-contained: {exc}") from None
        say(f"{path.name}: self-contained, {path.stat().st_size / 1e6:.1f} MB")
    return reports
