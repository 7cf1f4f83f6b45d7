"""``cosim export DIR --fmi 3``: the FMI 3.0 editions of the five FMUs and ``models-fmi3.ssp`` for other tools.

The FMI 3.0 sibling of :mod:`fmus.export` (same files, same rules): ``DIR`` receives the five FMI 3.0 FMUs
(``BwbAircraft.fmu``, ...; the file names of the 2.0 editions), ``models-fmi3.ssp`` packed from ``ssp/`` and
them, ``requirements.txt`` (what their Python code imports at run time, read from that code) and ``README.txt``
(the host recipe of ``docs/other-tools.md``, FMI 3.0 section). The FMUs come from ``--fmus FOLDER`` when given,
otherwise from ``build/fmus/fmi3``, rebuilt first (:func:`fmus.build3.build_fmus3`) when one is missing or older
than one of its sources. Not for the FMI 3.0 editions (refused by name): ``--self-contained`` and
``--single-fmu`` (both build on the FMI 2.0 layout).
"""

from __future__ import annotations

import platform
import shutil
import zipfile
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from xml.etree import ElementTree

from fmus.build import FMUS, HERE, REPO, SSP_SOURCE, BuildError, FmuSpec, pack_ssp
from fmus.export import DOC, Export, ExportError, requirement_line, runtime_imports
from fmus.selfload import CONFIG_NAME, PLATFORM_DIRS, third_party

DEFAULT_BUILD3 = REPO / "build" / "fmus" / "fmi3"
SSP_NAME = "models-fmi3.ssp"
CONFIG3 = f"{PLATFORM_DIRS[3]}/pythonfmu/{CONFIG_NAME}"  # selfload.cfg of a self-loading FMI 3.0 FMU


def fmu_sources3(spec: FmuSpec) -> list[Path]:
    """Every file whose content goes into (or shapes) the FMI 3.0 edition of ``spec``."""
    from fmus.build3 import bundled_sources3

    builder = [HERE / n for n in ("build.py", "build3.py", "elfpatch.py", "selfload.py")]
    builder += sorted((HERE / "shim").iterdir())
    return sorted(set(bundled_sources3(spec).values())) + [p for p in builder if p.is_file()]


def stale_fmus3(build_dir: Path, names: Iterable[str] = tuple(FMUS)) -> list[str]:
    """Names of the FMI 3.0 FMUs in ``build_dir`` that are missing or older than one of their sources."""
    stale = []
    for name in names:
        fmu = Path(build_dir) / f"{FMUS[name].model_identifier}.fmu"
        if not fmu.is_file() or fmu.stat().st_mtime < max(p.stat().st_mtime for p in fmu_sources3(FMUS[name])):
            stale.append(name)
    return stale


def _fmi_version(path: Path) -> str:
    """The ``fmiVersion`` of an FMU file ("?" when unreadable: the export then names it as not FMI 3.0)."""
    try:
        with zipfile.ZipFile(path) as zf:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        return "?"
    return root.get("fmiVersion", "?")


def locate_fmus3(
    fmu_dir: Path | None, rebuild: bool, say: Callable[[str], None], build_dir: Path = DEFAULT_BUILD3
) -> tuple[dict[str, Path], bool]:
    """The five FMI 3.0 FMU files to export and whether they were (re)built now."""
    folder = Path(fmu_dir) if fmu_dir is not None else build_dir
    stale = [] if fmu_dir is not None else (list(FMUS) if rebuild else stale_fmus3(build_dir))
    if stale:
        from fmus.build3 import build_fmus3

        say(f"building the FMI 3.0 editions of {', '.join(stale)} into {build_dir}")
        try:
            build_fmus3(build_dir, stale)
        except BuildError as exc:
            raise ExportError(str(exc)) from None
    paths = {name: folder / f"{spec.model_identifier}.fmu" for name, spec in FMUS.items()}
    missing = [p.name for p in paths.values() if not p.is_file()]
    if missing:
        raise ExportError(
            f"{folder}: missing {', '.join(missing)}; build them with "
            f"'python -m fmus.build3 --dest {folder}' or leave out --fmus"
        )
    other = [f"{p.name} (FMI {v})" for p in paths.values() if (v := _fmi_version(p)) != "3.0"]
    if other:
        raise ExportError(f"{folder}: not FMI 3.0: {', '.join(other)}; --fmi 3 exports the FMI 3.0 editions")
    return paths, bool(stale)


def needed_python3(fmu: Path) -> str | None:
    """The ``major.minor`` a self-loading FMI 3.0 FMU asks for (its selfload.cfg); None if not self-loading."""
    with zipfile.ZipFile(fmu) as zf:
        if CONFIG3 not in zf.namelist():
            return None
        lines = zf.read(CONFIG3).decode().splitlines()
    return next((line.partition("=")[2] for line in lines if line.startswith("python=")), None)


def python_lines3(fmus: Mapping[str, Path], built_here: bool) -> list[str]:
    """The comment lines saying which Python the FMUs need (as :func:`fmus.export.python_lines` for 2.0)."""
    py, source = platform.python_version(), "built" if built_here else "exported"
    versions = {needed_python3(path) for path in fmus.values()}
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


def requirements_text3(fmus: Mapping[str, Path], built_here: bool) -> str:
    """requirements.txt of the FMI 3.0 editions: third-party imports, which FMU needs which, and Python."""
    needed: dict[str, list[str]] = {}
    for path in fmus.values():
        for module in sorted(third_party(runtime_imports(path))):
            needed.setdefault(module, []).append(path.stem)
    lines = [
        "# Python packages the FMI 3.0 FMUs import at run time, for the Python that hosts them (pip install -r).",
        "# pythonfmu3 needs no install: each FMU bundles its runtime in resources/pythonfmu3.",
        *python_lines3(fmus, built_here),
        "# Host recipe: README.txt and docs/other-tools.md (FMI 3.0 section).",
    ]
    for module, users in sorted(needed.items()):
        lines += [f"# needed by {', '.join(users)}", requirement_line(module)]
    if not needed:
        lines.append("# (the FMUs import nothing outside the standard library)")
    return "\n".join(lines) + "\n"


README3 = """\
FMI 3.0 co-simulation FMUs of the IFNTSM-ESO aircraft attitude control loop, and the SSP that wires them
(the FMI 3.0 editions: the same models as the FMI 2.0 ones, built with pythonfmu3).

  BwbAircraft.fmu       6-DoF blended-wing-body aircraft (plant), control allocation, actuators
  IfntsmController.fmu  NTSM/FNTSM/IFNTSM sliding-mode attitude controller
  NonlinearEso.fmu      Han's nonlinear extended state observer (disturbance estimate D_hat)
  AttitudeCommand.fmu   the paper's roll/pitch reference pulses
  SensorSuite.fmu       attitude and rate sensors (identity by default)
  models-fmi3.ssp       SSP 1.0 system: the closed loop with these FMUs, parameter sets, 1 ms step
  requirements.txt      Python packages the FMUs import at run time

Types: Float64, Int32, Boolean; no event mode, no clocks, no early return. They run from t = 0 s only
(pythonfmu3 0.3.4 does not pass fmi3EnterInitializationMode's startTime to the model; the command, plant and
sensor FMUs refuse another start time at their first step, with a message).

They are self-loading like the FMI 2.0 editions: binaries/x86_64-linux/<name>.so finds a CPython of the version
named in requirements.txt (any patch release) and starts it itself.

Python hosts (fmpy, the project's `cosim`): `pip install -r requirements.txt` in the host's environment, then
    cosim run models-fmi3.ssp --output run.csv
    python -c "import fmpy; print(fmpy.simulate_fmu('NonlinearEso.fmu', stop_time=1.0, output_interval=1e-3))"

Any other host (C/C++ importer), Linux x86-64:
  1. install that CPython with its shared library (Debian/Ubuntu: apt install libpython3.11), and the
     packages of requirements.txt for it unless the machine that built the FMUs is this one; nothing else
     (the FMUs load with dlopen(RTLD_NOW | RTLD_LOCAL) under env -i); COSIM_LIBPYTHON and COSIM_PYTHONHOME
     choose another CPython, as for FMI 2.0;
  2. pass resourcePath as the absolute path of the extracted resources folder with a trailing '/';
  3. give a logMessage callback and loggingOn = true, or FMU error messages are lost;
  4. fmi3InstantiateCoSimulation with eventModeUsed = false and earlyReturnAllowed = false; initialise
     doStep's eventHandlingNeeded, terminateSimulation and earlyReturn to false (the FMU does not write them);
  5. after fmi3Fatal, call nothing more on that instance.
The x86_64-windows binaries are pythonfmu3's, unchanged: on Windows none of this applies and nothing is tested.

The full recipe, tested with plain C hosts: {doc} in the source repository.
"""


def export_fmus3(
    dest: Path, fmu_dir: Path | None = None, *, rebuild: bool = False, say: Callable[[str], None] = print
) -> Export:
    """Write the FMI 3.0 FMUs, models-fmi3.ssp, requirements.txt and README.txt into ``dest``."""
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise ExportError(f"{dest}: exists and is not a directory; give a folder to export into")
    if not (SSP_SOURCE / "SystemStructure.ssd").is_file():
        raise ExportError(f"{SSP_SOURCE}: no SystemStructure.ssd; cosim export runs from the source checkout")
    fmus, rebuilt = locate_fmus3(fmu_dir, rebuild, say)
    dest.mkdir(parents=True, exist_ok=True)
    copied = {}
    for name, path in fmus.items():
        copied[name] = dest / path.name
        if not (copied[name].exists() and copied[name].samefile(path)):
            shutil.copyfile(path, copied[name])
    ssp = pack_ssp(copied, dest / SSP_NAME)
    requirements = dest / "requirements.txt"
    requirements.write_text(requirements_text3(copied, built_here=fmu_dir is None))
    readme = dest / "README.txt"
    readme.write_text(README3.format(doc=DOC))
    return Export(dest, copied, ssp, requirements, readme, rebuilt)
