"""Build the FMI 3.0 editions of the project's FMUs with pythonfmu3, from the same cores and ``Var`` lists.

The FMI 3.0 edition of an FMU carries, in a package of its own (``<package>_fmi3``: an FMI 2.0 and an FMI 3.0
edition of one FMU can share a host process, see ``fmus.build``), exactly what the 2.0 edition carries, with
two changes: ``fmus/fmi3_support.py`` takes the place of ``fmi_support.py`` (the same names, on pythonfmu3), and
the 2.0 slave script becomes the module ``slave`` of that package, its imports renamed to the package. The
script pythonfmu3 runs is ``fmus/<fmu>/slave3.py``, which only names that class. So one implementation of each
slave runs in both editions, and the modelDescription of each is completed from the same ``Var`` list.

:func:`postprocess_model_description` adds what pythonfmu3 0.3.4 leaves out, as ``fmus.build`` does for 2.0:
units and ``<UnitDefinitions>``, a description and a variability on every variable, and ``<ModelStructure>``
outputs with their real ``dependencies`` (value references in FMI 3.0) and ``<InitialUnknown>`` entries. It also
drops ``sources/`` (pythonfmu3 ships the C++ sources of its wrapper there without a ``buildDescription.xml``:
this is a binary FMU), patches the Linux binary's exit hook (``fmus.elfpatch``: pythonfmu3's binary has the same
one), puts the self-loading shim in front of it (``fmus.selfload``, FMI 3.0 edition: the FMU loads in a host
that is not a Python process, as the 2.0 editions do) and makes the archive byte-reproducible.

The editions share file names (``BwbAircraft.fmu``, ...): ``make build`` puts the 3.0 ones in
``build/fmus/fmi3/`` and packs ``models-fmi3.ssp`` from the same ``ssp/`` sources::

    python -m fmus.build3 --dest build/fmus/fmi3                         # all four, in parallel processes
    python -m fmus.build3 --dest build/fmus/fmi3 controller              # one of them
    python -m fmus.build3 --dest build/fmus/fmi3 --ssp models-fmi3.ssp   # all four, then pack the SSP
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import inspect
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus.build import (
    FMUS,
    HERE,
    REPO,
    UNITS,
    BuildError,
    FmuSpec,
    pack_ssp,
    validate_built_fmu,
    write_reproducible_zip,
)
from fmus.elfpatch import disable_pythonfmu_exit_hook
from fmus.selfload import SelfLoadError, make_self_loading_entries

SUFFIX = "_fmi3"
LINUX_BINARY_DIR = "binaries/x86_64-linux/"  # FMI 3.0 platform tuple
_TYPE_TAGS = ("Float64", "Int32", "Boolean", "String")


def package3(spec: FmuSpec) -> str:
    """Name of the FMI 3.0 edition's core package (``ifntsm_plant`` -> ``ifntsm_plant_fmi3``)."""
    return spec.package + SUFFIX


# --------------------------------------------------------------------------------------------- staging


def bundled_sources3(spec: FmuSpec) -> dict[str, Path]:
    """Archive name under ``resources/`` -> source file, for every Python file the 3.0 edition carries."""
    pkg = package3(spec)
    files = {f"{pkg}/{m}": HERE / spec.folder / m for m in spec.modules}
    for m in spec.shared:
        files[f"{pkg}/{m}"] = HERE / ("fmi3_support.py" if m == "fmi_support.py" else m)
    files[f"{pkg}/slave.py"] = HERE / spec.folder / "slave.py"
    files[f"{pkg}_slave.py"] = HERE / spec.folder / "slave3.py"
    missing = [str(p.relative_to(REPO)) for p in files.values() if not p.is_file()]
    if missing:
        raise BuildError(f"{spec.folder}: the FMI 3.0 edition lacks {missing}")
    return files


def staged_text(spec: FmuSpec, archive_name: str, source: Path) -> bytes:
    """The bytes staged for ``archive_name``: the 2.0 slave with its package renamed, every other file as is."""
    data = source.read_bytes()
    if archive_name != f"{package3(spec)}/slave.py":
        return data
    text = re.sub(rf"\b{re.escape(spec.package)}\b", package3(spec), data.decode("utf-8"))
    return text.encode("utf-8")


def stage_sources3(spec: FmuSpec, stage: Path) -> Path:
    """Write what :func:`bundled_sources3` lists into ``stage``; return the slave script's path."""
    (stage / package3(spec)).mkdir(parents=True)
    for name, source in bundled_sources3(spec).items():
        (stage / name).write_bytes(staged_text(spec, name, source))
    return stage / f"{package3(spec)}_slave.py"


def load_slave_class3(script: Path):
    """Import a staged slave script in this process and return its pythonfmu3 slave class."""
    from pythonfmu3 import Fmi3Slave

    sys.path.insert(0, str(script.parent))
    spec = importlib.util.spec_from_file_location(script.stem, script)
    module = importlib.util.module_from_spec(spec)
    sys.modules[script.stem] = module
    spec.loader.exec_module(module)
    classes = [
        c
        for _, c in inspect.getmembers(module, inspect.isclass)
        if issubclass(c, Fmi3Slave) and c.__module__ == module.__name__
    ]
    if len(classes) != 1:
        raise BuildError(f"{script}: expected exactly one Fmi3Slave subclass, found {len(classes)}")
    return classes[0]


# ------------------------------------------------------------------------------------ post-processing


def unit_definitions(units: Sequence[str]) -> ET.Element:
    """``<UnitDefinitions>`` with the SI base units of ``units`` (names from ``fmus.build.UNITS``)."""
    node = ET.Element("UnitDefinitions")
    for name in sorted(set(units)):
        if name not in UNITS:
            raise BuildError(f"unit {name!r} is not in fmus.build.UNITS; add its base units there")
        unit = ET.SubElement(node, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    return node


def postprocess_model_description(xml: bytes, variables: Sequence, model_description: str | None = None) -> bytes:
    """Complete pythonfmu3's FMI 3.0 modelDescription from the slave's :class:`~fmus.slave_common.Var` list."""
    root = ET.fromstring(xml)
    by_name = {v.name: v for v in variables}
    if model_description:
        root.set("description", model_description)
    vr_of: dict[str, str] = {}
    for node in root.find("ModelVariables"):
        name = node.get("name")
        if node.get("causality") == "independent":  # fmi3_support's time
            node.set("description", "Simulation time (FMI 3.0's independent variable)")
            node.set("unit", "s")
            continue
        var = by_name.get(name)
        if var is None or node.tag not in _TYPE_TAGS:
            raise BuildError(f"variable {name!r} ({node.tag}) is registered but not declared in VARIABLES")
        vr_of[name] = node.get("valueReference")
        node.set("description", var.description)
        node.set("variability", var.resolved_variability())
        if var.causality == "parameter":
            node.attrib.pop("initial", None)
        if node.tag == "Float64" and var.unit:
            node.set("unit", var.unit)
        for key, text in var.limit_attributes().items():  # the range the model accepts (Float64, Int32)
            node.set(key, text)
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    used_units = [v.unit for v in variables if v.unit and v.kind is float] + ["s"]
    if used_units:
        root.insert(list(root).index(root.find("CoSimulation")) + 1, unit_definitions(used_units))
    _write_model_structure(root, variables, vr_of)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _write_model_structure(root: ET.Element, variables: Sequence, vr_of: dict[str, str]) -> None:
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs:
        attrib = {"valueReference": vr_of[v.name]}
        if v.depends_on is not None:
            attrib["dependencies"] = " ".join(vr_of[n] for n in v.depends_on)
            if v.depends_on:
                attrib["dependenciesKind"] = " ".join("dependent" for _ in v.depends_on)
        ET.SubElement(structure, "Output", attrib)
    for v in outputs:
        ET.SubElement(structure, "InitialUnknown", {"valueReference": vr_of[v.name]})


def rewrite_fmu3(fmu: Path, transform, self_loading: bool = True) -> None:
    """Replace the modelDescription by ``transform(old)``, drop ``sources/``, patch the Linux binary, hash.

    With ``self_loading`` the Linux binary gets the self-loading shim in front of it, as in ``fmus.build``
    (:func:`fmus.selfload.make_self_loading_entries` with the shim's FMI 3.0 edition, ``fmus/shim/fmi3.h``):
    a host that is not a Python process loads the FMU with a plain ``dlopen``.

    The instantiationToken becomes a hash of the FMU's content and the generation date is dropped, so that
    rebuilding the same sources gives a byte-identical FMU.
    """
    with zipfile.ZipFile(fmu) as zin:
        entries = {i.filename: zin.read(i.filename) for i in zin.infolist() if not i.is_dir()}
    entries = {n: b for n, b in entries.items() if not n.startswith("sources/")}
    for name in entries:
        if name.startswith(LINUX_BINARY_DIR) and name.endswith(".so"):
            entries[name] = disable_pythonfmu_exit_hook(entries[name])
    root = ET.fromstring(transform(entries.pop("modelDescription.xml")))
    if self_loading:
        cosim = root.find("CoSimulation")
        if cosim is None or not cosim.get("modelIdentifier"):
            raise BuildError(f"{fmu.name}: modelDescription has no CoSimulation modelIdentifier")
        try:
            make_self_loading_entries(entries, cosim.get("modelIdentifier"), fmi_version=3)
        except SelfLoadError as exc:
            raise BuildError(f"{fmu.name}: {exc}") from None
    root.attrib.pop("generationDateAndTime", None)
    root.set("instantiationToken", "")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name])
    digest.update(ET.tostring(root))
    root.set("instantiationToken", "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}")
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    write_reproducible_zip(fmu, entries)


# ------------------------------------------------------------------------------------------ building


def build_script3(script: Path, dest: Path, project_files: Sequence[Path] = ()) -> Path:
    """Build one staged slave script into ``dest`` with pythonfmu3 in *this* process, post-process, validate."""
    from pythonfmu3 import FmuBuilder

    cls = load_slave_class3(script)
    variables = getattr(cls, "VARIABLES", None)
    if variables is None:
        raise BuildError(f"{script}: slave class {cls.__name__} has no VARIABLES list")
    fmu = Path(
        FmuBuilder.build_FMU(
            script,
            dest=dest,
            project_files=[str(p) for p in project_files],
            needsExecutionTool=False,
            canBeInstantiatedOnlyOncePerProcess=False,
            canGetAndSetFMUState=True,
            canSerializeFMUState=True,
            canHandleVariableCommunicationStepSize=True,
        )
    )
    doc = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ") or None
    rewrite_fmu3(fmu, lambda xml: postprocess_model_description(xml, variables, doc))
    validate_built_fmu(fmu)
    return fmu


def build_one_here3(name: str, dest: Path) -> Path:
    """Stage and build the FMI 3.0 edition of ``name`` in this process (other code: :func:`build_fmus3`)."""
    spec = FMUS[name]
    with tempfile.TemporaryDirectory(prefix=f"stage3_{name}_") as tmp:
        stage = Path(tmp)
        script = stage_sources3(spec, stage)
        fmu = build_script3(script, stage / "out", [stage / package3(spec)])
        target = dest / f"{spec.model_identifier}.fmu"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.move(str(fmu), target)
    return target


def build_fmus3(dest: Path, names: Sequence[str] | None = None, jobs: int = 4) -> dict[str, Path]:
    """Build FMI 3.0 editions, each in its own Python process, into ``dest``; return name -> path."""
    names = list(names or FMUS)
    unknown = [n for n in names if n not in FMUS]
    if unknown:
        raise BuildError(f"unknown FMU(s) {unknown}; choose from {sorted(FMUS)}")
    dest = Path(dest).resolve()
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    errors = []
    pending, procs = list(names), {}
    while pending or procs:
        while pending and len(procs) < max(1, jobs):
            n = pending.pop(0)
            cmd = [sys.executable, "-m", "fmus.build3", "--in-process", "--dest", str(dest), n]
            procs[n] = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        n, p = next(iter(procs.items()))
        out, _ = p.communicate()
        del procs[n]
        if p.returncode != 0:
            lines = out.decode(errors="replace").strip().splitlines()
            errors.append(f"{n}: " + (lines[-1] if lines else f"exit code {p.returncode}"))
    if errors:
        raise BuildError("FMI 3.0 FMU build failed:\n  " + "\n  ".join(errors))
    return {n: dest / f"{FMUS[n].model_identifier}.fmu" for n in names}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmus.build3", description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {', '.join(FMUS)})")
    parser.add_argument("--dest", type=Path, default=REPO / "build" / "fmus" / "fmi3", help="output folder")
    parser.add_argument("--ssp", type=Path, help="also pack an SSP (e.g. models-fmi3.ssp) from ssp/ and the FMUs")
    parser.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    try:
        if args.in_process:
            for n in args.names:
                build_one_here3(n, args.dest.resolve())
            return 0
        built = build_fmus3(args.dest, args.names or None)
        for path in built.values():
            print(f"built {path}")
        if args.ssp:
            if set(built) != set(FMUS):
                raise BuildError("--ssp needs all FMUs: do not name a subset")
            print(f"packed {pack_ssp(built, args.ssp)}")
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
