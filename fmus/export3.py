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

import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path
from xml.etree import ElementTree

from fmus.build import FMUS, REPO, BuildError, FmuSpec, pack_ssp
from fmus.export import (
    BUILDER,
    DOC,
    Export,
    ExportError,
    check_export_dest,
    config_name,
    copy_fmus,
    fmu_sources,
    given_fmus,
    requirements_text,
    stale_fmus,
    write_texts,
)

DEFAULT_BUILD3 = REPO / "build" / "fmus" / "fmi3"
SSP_NAME = "models-fmi3.ssp"
CONFIG3 = config_name(3)  # selfload.cfg of a self-loading FMI 3.0 FMU


def fmu_sources3(spec: FmuSpec) -> list[Path]:
    """Every file whose content goes into (or shapes) the FMI 3.0 edition of ``spec``."""
    from fmus.build3 import bundled_sources3

    return fmu_sources(spec, bundled_sources3, (*BUILDER, "build3.py"))


def stale_fmus3(build_dir: Path, names: Iterable[str] = tuple(FMUS)) -> list[str]:
    """Names of the FMI 3.0 FMUs in ``build_dir`` that are missing or older than one of their sources."""
    return stale_fmus(build_dir, names, fmu_sources3)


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
    paths = given_fmus(folder, "fmus.build3")
    other = [f"{p.name} (FMI {v})" for p in paths.values() if (v := _fmi_version(p)) != "3.0"]
    if other:
        raise ExportError(f"{folder}: not FMI 3.0: {', '.join(other)}; --fmi 3 exports the FMI 3.0 editions")
    return paths, bool(stale)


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
    dest = check_export_dest(dest)
    fmus, rebuilt = locate_fmus3(fmu_dir, rebuild, say)
    copied = copy_fmus(fmus, dest)
    ssp = pack_ssp(copied, dest / SSP_NAME)
    text = requirements_text(copied, built_here=fmu_dir is None, fmi_version=3)
    requirements, readme = write_texts(dest, text, README3.format(doc=DOC))
    return Export(dest, copied, ssp, requirements, readme, rebuilt)
