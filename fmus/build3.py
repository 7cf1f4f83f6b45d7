"""Build the FMI 3.0 editions of the project's FMUs with pythonfmu3, from the same cores and ``Var`` lists.

The FMI 3.0 edition of an FMU carries, in a package of its own (``<package>_fmi3``: an FMI 2.0 and an FMI 3.0
edition of one FMU can share a host process, see ``fmus.build``), exactly what the 2.0 edition carries, with
two changes: ``fmus/fmi3_support.py`` takes the place of ``fmi_support.py`` (the same names, on pythonfmu3), and
the 2.0 slave script becomes the module ``slave`` of that package, its imports renamed to the package. The
script pythonfmu3 runs is ``fmus/<fmu>/slave3.py``, which only names that class. So one implementation of each
slave runs in both editions, and the modelDescription of each is completed from the same ``Var`` list.

:func:`postprocess_model_description` adds what pythonfmu3 0.3.4 leaves out, as ``fmus.build`` does for 2.0:
units and ``<UnitDefinitions>``, a description and a variability on every variable, and ``<ModelStructure>``
outputs with their real ``dependencies`` (value references in FMI 3.0) and ``<InitialUnknown>`` entries. The
rest is ``fmus.build``'s code path run with this module's :data:`FMI3` edition: it also drops ``sources/``
(pythonfmu3 ships the C++ sources of its wrapper there without a ``buildDescription.xml``: this is a binary FMU),
patches the Linux binary's exit hook (``fmus.elfpatch``: pythonfmu3's binary has the same one), puts the
self-loading shim in front of it (``fmus.selfload``, FMI 3.0 edition: the FMU loads in a host that is not a
Python process, as the 2.0 editions do) and makes the archive byte-reproducible.

The editions share file names (``BwbAircraft.fmu``, ...): ``make build`` puts the 3.0 ones in
``build/fmus/fmi3/`` and packs ``models-fmi3.ssp`` from the same ``ssp/`` sources::

    python -m fmus.build3 --dest build/fmus/fmi3                         # all four, in parallel processes
    python -m fmus.build3 --dest build/fmus/fmi3 controller              # one of them
    python -m fmus.build3 --dest build/fmus/fmi3 --ssp models-fmi3.ssp   # all four, then pack the SSP
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus import build
from fmus.build import (
    HERE,
    REPO,
    BuildError,
    Edition,
    FmuSpec,
    complete_variable,
    insert_unit_definitions,
)

SUFFIX = "_fmi3"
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


# ------------------------------------------------------------------------------------ post-processing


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
        complete_variable(node, node, var, real=node.tag == "Float64")
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    insert_unit_definitions(root, [v.unit for v in variables if v.unit and v.kind is float] + ["s"])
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


# ------------------------------------------------------------------------------------------ building


FMI3 = Edition(
    fmi_version=3,
    pythonfmu="pythonfmu3",
    slave_base="Fmi3Slave",
    capabilities=(
        ("needsExecutionTool", False),
        ("canBeInstantiatedOnlyOncePerProcess", False),
        ("canGetAndSetFMUState", True),
        ("canSerializeFMUState", True),
        ("canHandleVariableCommunicationStepSize", True),
    ),
    postprocess=postprocess_model_description,
    package=package3,
    stage=stage_sources3,
    binary_dir="binaries/x86_64-linux/",  # FMI 3.0 platform tuple
    token="instantiationToken",
    dropped=("sources/",),
    module="fmus.build3",
    label="FMI 3.0 ",
    default_dest="build/fmus/fmi3",
    ssp_help="also pack an SSP (e.g. models-fmi3.ssp) from ssp/ and the FMUs",
)


def build_fmus3(dest: Path, names: Sequence[str] | None = None, jobs: int = 4) -> dict[str, Path]:
    """Build FMI 3.0 editions, each in its own Python process, into ``dest``; return name -> path."""
    return build.build_fmus(dest, names, jobs, edition=FMI3)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fmus.build3``: ``fmus.build``'s command line with the :data:`FMI3` edition."""
    return build.main(argv, FMI3, __doc__)


if __name__ == "__main__":
    sys.exit(main())
