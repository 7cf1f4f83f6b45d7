"""``cosim fmu fix``: give a user's own pythonfmu 0.7 FMU what ``fmus/build.py`` gives the project's FMUs.

Stock pythonfmu 0.7 FMUs have flaws that ``fmpy validate`` and ``cosim check`` report and that hosts trip on
(``docs/fmi-notes.md``). :func:`fix_fmu` rewrites one FMU (in place or to a new file) with:

* the modelDescription completed where the right value follows from the file itself: ``discrete`` variability
  for Integer/Boolean/String variables left ``continuous``, a variability for parameters that have none,
  ``<InitialUnknowns>`` (the outputs and calculated parameters FMI 2.0 lists there), ``dependencies=""`` for the
  outputs of an FMU without inputs, ``<UnitDefinitions>`` for declared units that :data:`fmus.build.UNITS`
  knows, ``needsExecutionTool="false"`` (the FMU now finds its Python itself);
* a report of what cannot be derived (missing descriptions and units, undeclared output dependencies, anything
  ``fmpy validate`` still finds);
* pythonfmu's exit crash patched (:mod:`fmus.elfpatch`) and the self-loading shim installed
  (:mod:`fmus.selfload`); with ``self_contained``, the FMU's own Python runtime too (:mod:`fmus.runtime`).

Idempotent: fixing a fixed FMU changes nothing. The guid is kept (the model is the same). A library: the
command line is in :mod:`fmus.cli`.
"""

from __future__ import annotations

import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

from fmus.build import UNITS, write_reproducible_zip
from fmus.elfpatch import disable_pythonfmu_exit_hook
from fmus.selfload import (
    PLATFORM_DIR,
    SelfLoadError,
    imports_from_entries,
    make_self_loading_entries,
    shim_name,
    third_party,
)
from orchestrator import CosimError

MAX_UNPACKED = 4 << 30  # bytes: refuse archives that claim to unpack to more (an FMU of ours is < 1 MB)
TESTED_PYTHONFMU = "0.7"


class FixError(CosimError, ValueError):
    """The file is not an FMU that can be fixed; the message names it and what to do (CLI: one line, exit 1)."""


@dataclass
class FixReport:
    """What :func:`fix_fmu` changed (``fixed``) and what it found but could not derive (``not_fixed``)."""

    path: Path
    model_identifier: str
    fixed: list[str] = field(default_factory=list)
    not_fixed: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------- reading


def read_entries(fmu: Path) -> dict[str, bytes]:
    """Archive name -> bytes of every file in ``fmu``; refuses what is not a safe zip archive."""
    fmu = Path(fmu)
    if not fmu.is_file():
        raise FixError(f"{fmu}: no such file; give the path of a .fmu")
    if not zipfile.is_zipfile(fmu):
        raise FixError(f"{fmu}: not a zip archive, so not an FMU")
    with zipfile.ZipFile(fmu) as zf:
        infos = [i for i in zf.infolist() if not i.is_dir()]
        if sum(i.file_size for i in infos) > MAX_UNPACKED:
            raise FixError(f"{fmu}: claims to unpack to more than {MAX_UNPACKED >> 30} GiB; not fixing it")
        for info in infos:
            p = PurePosixPath(info.filename)
            if p.is_absolute() or ".." in p.parts or "\\" in info.filename:
                raise FixError(f"{fmu}: entry {info.filename!r} is not a relative path inside the archive")
        return {i.filename: zf.read(i) for i in infos}


def _check_pythonfmu(fmu: Path, entries: dict[str, bytes], root: ET.Element, report: FixReport) -> str:
    """The model identifier; refuses FMUs that are not FMI 2.0 co-simulation pythonfmu FMUs with a linux64 binary."""
    if root.get("fmiVersion") != "2.0":
        raise FixError(f"{fmu}: fmiVersion {root.get('fmiVersion')!r}; cosim fmu fix handles FMI 2.0 FMUs")
    cosim = root.find("CoSimulation")
    identifier = cosim.get("modelIdentifier") if cosim is not None else None
    if not identifier:
        raise FixError(f"{fmu}: no CoSimulation modelIdentifier in modelDescription.xml; not a pythonfmu FMU")
    if "resources/slavemodule.txt" not in entries:
        raise FixError(f"{fmu}: no resources/slavemodule.txt; not made by pythonfmu, nothing to fix here")
    if shim_name(identifier) not in entries and f"{PLATFORM_DIR}/pythonfmu/{identifier}.so" not in entries:
        raise FixError(f"{fmu}: no {shim_name(identifier)}; fix works on the linux64 binary of a pythonfmu FMU")
    tool = root.get("generationTool") or ""
    if not tool.startswith(f"PythonFMU {TESTED_PYTHONFMU}"):
        report.not_fixed.append(f"made by {tool or 'an unnamed tool'}; fixes are tested with PythonFMU 0.7.0")
    return identifier


# ------------------------------------------------------------------------------------ modelDescription


def _variables(root: ET.Element) -> list[ET.Element]:
    node = root.find("ModelVariables")
    return [] if node is None else node.findall("ScalarVariable")


def fix_variability(root: ET.Element, report: FixReport) -> None:
    """Integer/Boolean/String cannot be ``continuous`` (FMI 2.0, 2.2.7); a parameter needs fixed or tunable."""
    changed, params = [], []
    for sv in _variables(root):
        kind = sv[0].tag if len(sv) else ""
        variability = sv.get("variability", "continuous")
        if sv.get("causality") == "parameter" and variability not in ("fixed", "tunable"):
            sv.set("variability", "fixed")
            params.append(sv.get("name"))
        elif kind in ("Integer", "Boolean", "String", "Enumeration") and variability == "continuous":
            sv.set("variability", "discrete")
            changed.append(sv.get("name"))
    if changed:
        report.fixed.append(
            f"variability 'discrete' for {len(changed)} Integer/Boolean variables: {', '.join(changed)}"
        )
    if params:
        report.fixed.append(f"variability 'fixed' for {len(params)} parameters that had none: {', '.join(params)}")


def _initial(sv: ET.Element) -> str:
    """FMI 2.0 Table of 2.2.7: the default ``initial`` of the causalities that can be InitialUnknowns."""
    if sv.get("initial"):
        return sv.get("initial")
    return "calculated" if sv.get("causality") in ("output", "calculatedParameter") else "exact"


def _fix_outputs(structure: ET.Element, variables: list[ET.Element], report: FixReport) -> None:
    """Every output in ModelStructure/Outputs; ``dependencies=""`` where the FMU has no inputs to depend on."""
    index = {id(sv): i for i, sv in enumerate(variables, start=1)}
    outputs = [sv for sv in variables if sv.get("causality") == "output"]
    if not outputs:
        return
    node = structure.find("Outputs")
    if node is None:
        node = ET.Element("Outputs")
        structure.insert(0, node)
    listed = {u.get("index") for u in node.findall("Unknown")}
    added = [sv.get("name") for sv in outputs if str(index[id(sv)]) not in listed]
    for sv in outputs:
        if str(index[id(sv)]) not in listed:
            ET.SubElement(node, "Unknown", index=str(index[id(sv)]))
    if added:
        report.fixed.append(f"ModelStructure/Outputs lists {', '.join(added)}")
    undeclared = [u for u in node.findall("Unknown") if u.get("dependencies") is None]
    if not undeclared:
        return
    if not any(sv.get("causality") == "input" for sv in variables):
        for u in undeclared:
            u.set("dependencies", "")
        report.fixed.append(f'dependencies="" for {len(undeclared)} outputs (the FMU has no inputs)')
        return
    names = [variables[int(u.get("index")) - 1].get("name") for u in undeclared]
    report.not_fixed.append(
        f"{len(undeclared)} outputs declare no dependencies ({', '.join(names)}): FMI reads that as 'depends on "
        "every input' (direct feedthrough), safe but a master then sees algebraic loops; only the model's author "
        'knows them: add dependencies="..." to ModelStructure/Outputs'
    )


def _fix_initial_unknowns(structure: ET.Element, variables: list[ET.Element], report: FixReport) -> None:
    """FMI 2.0 (3.4.8 and 4.2.4): the outputs and calculated parameters with initial approx/calculated."""
    want = [
        str(i)
        for i, sv in enumerate(variables, start=1)
        if sv.get("causality") in ("output", "calculatedParameter") and _initial(sv) in ("approx", "calculated")
    ]
    init = structure.find("InitialUnknowns")
    have = [] if init is None else [u.get("index") for u in init.findall("Unknown")]
    if have == want:
        return
    kept = {} if init is None else {u.get("index"): u for u in init.findall("Unknown")}
    if init is not None:
        structure.remove(init)
    if want:
        init = ET.Element("InitialUnknowns")
        init.extend(kept.get(i, ET.Element("Unknown", index=i)) for i in want)
        outputs = structure.find("Outputs")
        structure.insert(list(structure).index(outputs) + 1 if outputs is not None else 0, init)
    report.fixed.append(f"InitialUnknowns: the {len(want)} outputs/calculated parameters FMI 2.0 lists there")


def fix_model_structure(root: ET.Element, report: FixReport) -> None:
    """ModelStructure: Outputs complete, dependencies where derivable, InitialUnknowns as FMI 2.0 defines them."""
    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    variables = _variables(root)
    _fix_outputs(structure, variables, report)
    _fix_initial_unknowns(structure, variables, report)


def fix_units(root: ET.Element, report: FixReport) -> None:
    """``<UnitDefinitions>`` for the declared units this project knows; report the others and their absence."""
    reals = [sv for sv in _variables(root) if len(sv) and sv[0].tag == "Real"]
    used = sorted({sv[0].get("unit") for sv in reals if sv[0].get("unit")})
    if not used:
        if reals:
            report.not_fixed.append(
                f"none of the {len(reals)} Real variables declares a unit (pythonfmu writes none); units cannot "
                'be derived: add unit="..." to their <Real> elements if a master should check connections'
            )
        return
    defs = root.find("UnitDefinitions")
    defined = set() if defs is None else {u.get("name") for u in defs.findall("Unit")}
    missing = [u for u in used if u not in defined]
    known = [u for u in missing if u in UNITS]
    if known:
        if defs is None:
            defs = ET.Element("UnitDefinitions")
            after = [c.tag for c in root].index("CoSimulation") + 1
            for tag in ("ModelExchange", "CoSimulation"):
                if root.find(tag) is not None:
                    after = max(after, list(root).index(root.find(tag)) + 1)
            root.insert(after, defs)
        for name in known:
            unit = ET.SubElement(defs, "Unit", name=name)
            ET.SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
        report.fixed.append(f"UnitDefinitions for {', '.join(known)}")
    unknown = [u for u in missing if u not in UNITS]
    if unknown:
        report.not_fixed.append(f"units {', '.join(unknown)} are used but not defined; add them to UnitDefinitions")


def fix_descriptions(root: ET.Element, report: FixReport) -> None:
    """Only reported: a description says what a variable means, which nothing in the file tells."""
    bare = [sv.get("name") for sv in _variables(root) if not sv.get("description")]
    if bare:
        report.not_fixed.append(f"{len(bare)} variables have no description ({', '.join(bare)})")


def fix_execution_tool(root: ET.Element, report: FixReport) -> None:
    """pythonfmu's default ``needsExecutionTool="true"``: the self-loading FMU finds its Python itself."""
    cosim = root.find("CoSimulation")
    if cosim.get("needsExecutionTool") == "true":
        cosim.set("needsExecutionTool", "false")
        report.fixed.append('needsExecutionTool="false" (the self-loading FMU finds its Python itself)')


def fix_model_description(xml: bytes, report: FixReport) -> bytes:
    """The completed modelDescription (every fix above; ``report`` collects what was and was not done)."""
    root = ET.fromstring(xml)
    fix_execution_tool(root, report)
    fix_variability(root, report)
    fix_units(root, report)
    fix_model_structure(root, report)
    fix_descriptions(root, report)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ------------------------------------------------------------------------------------------------ fix


def _self_contained(entries: dict[str, bytes], needs: set[str], report: FixReport) -> dict[str, bytes]:
    try:
        from fmus.runtime import make_self_contained
    except ImportError:
        raise FixError(
            "--self-contained: this installation has no fmus.runtime.make_self_contained; fix without it "
            "(the FMU then uses an installed CPython)"
        ) from None
    with tempfile.TemporaryDirectory(prefix="fmu_fix_") as tmp:
        tree = Path(tmp)
        for name, data in entries.items():
            (tree / name).parent.mkdir(parents=True, exist_ok=True)
            (tree / name).write_bytes(data)
        make_self_contained(tree, needs_numpy="numpy" in needs)
        out = {p.relative_to(tree).as_posix(): p.read_bytes() for p in sorted(tree.rglob("*")) if p.is_file()}
    report.fixed.append("self-contained: the FMU carries its own Python runtime (binaries/linux64/python)")
    return out


def fix_fmu(fmu: Path, out: Path | None = None, *, self_contained: bool = False) -> FixReport:
    """Fix the pythonfmu FMU ``fmu`` into ``out`` (default: ``fmu`` itself, replaced atomically).

    Raises :class:`FixError` for a file that is not a fixable FMU; returns the :class:`FixReport`.
    """
    fmu = Path(fmu)
    entries = read_entries(fmu)
    if "modelDescription.xml" not in entries:
        raise FixError(f"{fmu}: no modelDescription.xml at the archive's root; not an FMU")
    try:
        root = ET.fromstring(entries["modelDescription.xml"])
    except ET.ParseError as exc:
        raise FixError(f"{fmu}: modelDescription.xml is not well-formed XML ({exc})") from None
    report = FixReport(Path(out) if out is not None else fmu, "")
    report.model_identifier = _check_pythonfmu(fmu, entries, root, report)
    identifier = report.model_identifier
    old_xml = entries["modelDescription.xml"]
    entries["modelDescription.xml"] = fix_model_description(old_xml, report)
    original = f"{PLATFORM_DIR}/pythonfmu/{identifier}.so"
    binary = entries.get(original, entries.get(shim_name(identifier)))
    if disable_pythonfmu_exit_hook(binary) != binary:
        report.fixed.append("pythonfmu's exit hook that used freed memory at host exit: disabled (fmus/elfpatch.py)")
    needs = third_party(imports_from_entries(entries))
    was_self_loading = original in entries
    try:
        make_self_loading_entries(entries, identifier, needs)
    except SelfLoadError as exc:
        raise FixError(f"{fmu}: {exc}") from None
    imports = f"; the model imports {', '.join(sorted(needs))}" if needs else ""
    if was_self_loading:
        report.fixed.append(f"self-loading shim refreshed{imports}")
    else:
        report.fixed.append(
            f"self-loading: {shim_name(identifier)} is now a shim that finds and starts Python itself; "
            f"pythonfmu's binary moved to {original}{imports}"
        )
    if self_contained:
        entries = _self_contained(entries, needs, report)
    report.not_fixed.extend(_remaining_problems(entries))
    target = report.path
    target.parent.mkdir(parents=True, exist_ok=True)
    write_reproducible_zip(target, entries)
    return report


def _remaining_problems(entries: dict[str, bytes]) -> list[str]:
    """What fmpy's validator still finds in the fixed modelDescription (one line each)."""
    from fmpy.validation import validate_fmu

    with tempfile.TemporaryDirectory(prefix="fmu_fix_check_") as tmp:
        (Path(tmp) / "modelDescription.xml").write_bytes(entries["modelDescription.xml"])
        problems = validate_fmu(tmp)  # a folder: the modelDescription is all it reads
    return [f"fmpy validate: {' '.join(p.split())}" for p in problems]
