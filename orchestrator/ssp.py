"""Read an SSP (zip or directory) into plain dataclasses: SSD structure, SSV parameter sets, SSM mappings.

Only reading and SSP-level checks happen here (schema, supported features, file references); what the FMUs
say is cross-checked in :mod:`orchestrator.check`, and the flattened model is built in :mod:`orchestrator.system`.
"""

from __future__ import annotations

import urllib.parse
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from . import archive, xmlsafe
from .errors import SspError, ValidationError
from .units import Unit

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
}
DEFAULT_SSD = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
SSM_TYPE = "application/x-ssp-parameter-mapping"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
# SSP 2.0 type elements that are FMI 2.0 types under another name (Float64 is a double, Int32 a C int)
TYPE_ALIASES = {"Float64": "Real", "Int32": "Integer"}
# SSP 2.0 elements this master does not run (FMI 3.0 types, clocks, arrays): refused by name
UNSUPPORTED_20 = {
    **dict.fromkeys(
        ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64"),
        "an FMI 3.0 type; FMI 2.0 FMUs have Real (Float64), Integer (Int32), Boolean, String, Enumeration",
    ),
    "Clock": "clocks (FMI 3.0) are not supported",
    "Dimension": "array connectors and parameters are not supported",
}
OSP_ANNOTATION = "com.opensimulationplatform"
OMS_ANNOTATION = "org.openmodelica"


# ------------------------------------------------------------------------------------------ data model


@dataclass(frozen=True)
class ParameterValue:
    """One value from a parameter set (``.ssv``, inline binding or the command line).

    ``value`` is a Python ``float``/``int``/``bool``/``str`` matching ``type``; ``unit`` applies to Reals.
    ``origin`` names where it came from, for messages (``"resources/plus.ssv"``, ``"--param"``).
    """

    name: str
    type: str
    value: object
    unit: str | None = None
    origin: str = ""


@dataclass(frozen=True)
class MappingEntry:
    """``ssm:MappingEntry``: rename ``source`` to ``target`` and transform the value."""

    source: str
    target: str
    linear: tuple[float, float] | None = None  # (factor, offset)
    value_map: dict | None = None  # Boolean/Integer/Enumeration mapping: source value -> target value
    suppress_unit_conversion: bool = False


@dataclass
class ParameterBinding:
    """``ssd:ParameterBinding`` with its values and mapping already read."""

    prefix: str
    values: list[ParameterValue]
    mapping: list[MappingEntry]
    units: dict[str, Unit]
    origin: str


@dataclass(frozen=True)
class Connector:
    name: str
    kind: str  # input, output, parameter, calculatedParameter, inout
    type: str | None  # Real, Integer, Boolean, String, Enumeration, Binary or None (take the FMU's)
    unit: str | None
    line: int | None = None


@dataclass
class Component:
    name: str
    source: str  # URI as written
    path: Path  # resolved FMU file
    implementation: str
    connectors: list[Connector]
    bindings: list[ParameterBinding]
    line: int | None = None


@dataclass(frozen=True)
class Connection:
    start_element: str | None
    start_connector: str
    end_element: str | None
    end_connector: str
    linear: tuple[float, float] | None  # (factor, offset) of ssc:LinearTransformation
    suppress_unit_conversion: bool
    line: int | None = None

    def describe(self) -> str:
        a = f"{self.start_element}.{self.start_connector}" if self.start_element else self.start_connector
        b = f"{self.end_element}.{self.end_connector}" if self.end_element else self.end_connector
        return f"{a} -> {b}"


@dataclass
class SystemDef:
    name: str
    connectors: list[Connector]
    elements: list  # Component | SystemDef, in document order
    connections: list[Connection]
    bindings: list[ParameterBinding]
    annotation_types: list[str] = field(default_factory=list)
    line: int | None = None


@dataclass
class SsdDocument:
    """Everything read from one SSD (and the files it references)."""

    name: str
    version: str
    system: SystemDef
    units: dict[str, Unit]
    start_time: float | None
    stop_time: float | None
    step_size: float | None
    step_source: str | None  # which annotation gave the step
    label: str  # the SSD for messages, e.g. "models.ssp:SystemStructure.ssd"
    root: Path  # folder the SSD's relative URIs resolve against
    warnings: list[str] = field(default_factory=list)  # e.g. sources outside the SSP, allowed by the caller


# --------------------------------------------------------------------------------------- the package


def open_package(
    path: Path, workspace: archive.Workspace, ssd_name: str | None = None, limits=archive.DEFAULT_LIMITS
) -> tuple[Path, Path, str]:
    """Locate the SSD of an SSP given as a ``.ssp`` zip, a directory, or an ``.ssd`` file.

    A zip is extracted (safely) into ``workspace``. Returns ``(root, ssd_file, label)``.
    """
    path = Path(path)
    if not path.exists():
        raise SspError(f"{path}: no such file or directory")
    _refuse_non_ssp(path, ssd_name, limits)
    if path.is_dir():
        root = path
    elif path.suffix.lower() == ".ssd":
        if ssd_name:
            raise SspError(f"{path}: give either an .ssd file or --ssd, not both")
        root, ssd_name = path.parent, path.name
    else:
        root = workspace.new_dir("ssp")
        archive.extract_archive(path, root, str(path), limits, workspace.budget)
    name = ssd_name or DEFAULT_SSD
    ssd = root / name
    if not ssd.is_file():
        found = sorted(p.name for p in root.glob("*.ssd"))
        hint = f" (found: {', '.join(found)}; choose one with --ssd)" if found else ""
        raise SspError(f"{path}: no {name} in the SSP{hint}")
    return root, ssd, f"{path}:{name}" if not path.is_dir() else str(ssd)


OSP_STRUCTURE = "OspSystemStructure.xml"


def _refuse_non_ssp(path: Path, ssd_name: str | None, limits=archive.DEFAULT_LIMITS) -> None:
    """A bare FMU or an OSP system structure where an SSP is expected: say what it is and what to use."""
    osp = (
        f"{path}: OSP system structure files are not SSP; write a SystemStructure.ssd for it (SSP 1.0/2.0) "
        "or run it with libcosim"
    )
    if path.is_dir():
        if not (path / (ssd_name or DEFAULT_SSD)).is_file() and (path / OSP_STRUCTURE).is_file():
            raise SspError(osp)
        return
    suffix = path.suffix.lower()
    if path.name == OSP_STRUCTURE or (suffix == ".xml" and b"OspSystemStructure" in path.read_bytes()[:4096]):
        raise SspError(osp)
    if suffix == ".ssd" or not zipfile.is_zipfile(path):
        return  # an SSD, or not a zip: the usual reading says what is wrong
    if suffix == ".fmu" or archive.read_member(path, "modelDescription.xml", str(path), limits) is not None:
        raise SspError(f"{path} is an FMU, not an SSP: use `cosim simulate {path}`")


def resolve_uri(root: Path, uri: str, where: str, *, allow_outside: bool = False) -> Path:
    """The file a relative SSP URI names, refusing anything outside the SSP root.

    ``allow_outside`` (an unpacked SSP folder, on the caller's explicit request) accepts ``..`` paths that leave
    the folder, as OSP's published examples use; a scheme, a fragment or an absolute path stay refused.
    """
    parsed = urllib.parse.urlsplit(uri)
    if parsed.scheme or parsed.netloc:
        raise SspError(f"{where}: source '{uri}' is not a relative URI; only files inside the SSP are supported")
    if parsed.fragment or uri.startswith("#"):
        raise SspError(f"{where}: source '{uri}' uses a fragment; references into other SSDs are not supported")
    rel = urllib.parse.unquote(parsed.path)
    if "\x00" in rel:  # %00: no file name holds a NUL byte (and Path() would raise on it)
        raise SspError(f"{where}: source '{uri}' contains a NUL byte (%00); refused")
    hint = "" if allow_outside else " (for an unpacked SSP folder, --allow-outside-sources accepts it)"
    if rel.startswith("/"):
        raise SspError(f"{where}: source '{uri}' is an absolute path; refused")
    if ".." in Path(rel).parts and not allow_outside:
        raise SspError(f"{where}: source '{uri}' leaves the SSP folder; refused{hint}")
    target = (root / rel).resolve()
    base = root.resolve()
    if base not in target.parents and not allow_outside:
        raise SspError(f"{where}: source '{uri}' leaves the SSP folder; refused{hint}")
    return target


# ----------------------------------------------------------------------------------------- XML helpers


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _children(node, prefix: str, tag: str):
    return node.findall(_q(prefix, tag))


def _bool(text: str | None, default: bool = False) -> bool:
    if text is None:
        return default
    return text.strip() in ("true", "1")


def _typed_value(type_: str, text: str):
    if type_ == "Real":
        return float(text)
    if type_ == "Integer":
        return int(text)
    if type_ == "Boolean":
        return _bool(text)
    return text


def read_units(node) -> dict[str, Unit]:
    """``ssd:Units``/``ssv:Units`` children as name -> :class:`Unit`."""
    units = {}
    if node is None:
        return units
    for u in _children(node, "ssc", "Unit"):
        base = u.find(_q("ssc", "BaseUnit"))
        units[u.get("name")] = Unit.from_attributes(u.get("name"), base.attrib if base is not None else {})
    return units


def read_connectors(node) -> list[Connector]:
    out = []
    holder = node.find(_q("ssd", "Connectors"))
    if holder is None:
        return out
    for c in _children(holder, "ssd", "Connector"):
        type_, unit = None, None
        for t in (*TYPES, *TYPE_ALIASES):
            tnode = c.find(_q("ssc", t))
            if tnode is not None:
                type_, unit = TYPE_ALIASES.get(t, t), tnode.get("unit")
                break
        out.append(Connector(c.get("name"), c.get("kind"), type_, unit, c.sourceline))
    return out


def _read_transformation(node) -> tuple[tuple[float, float] | None, dict | None, str | None]:
    """(linear, value_map, kind) of the transformation child of ``node`` (kind names a mapping type)."""
    lin = node.find(_q("ssc", "LinearTransformation"))
    if lin is not None:
        return (float(lin.get("factor", 1.0)), float(lin.get("offset", 0.0))), None, "LinearTransformation"
    for kind, conv in (("Boolean", _bool), ("Integer", int), ("Enumeration", str)):
        m = node.find(_q("ssc", f"{kind}MappingTransformation"))
        if m is not None:
            entries = {conv(e.get("source")): conv(e.get("target")) for e in _children(m, "ssc", "MapEntry")}
            return None, entries, f"{kind}MappingTransformation"
    return None, None, None


# -------------------------------------------------------------------------------- parameter sets (SSV)


def read_parameter_set(root_el, where: str) -> tuple[list[ParameterValue], dict[str, Unit]]:
    """Values and units of an ``ssv:ParameterSet`` element (schema-checked by the caller)."""
    values = []
    params = root_el.find(_q("ssv", "Parameters"))
    for p in params.findall(_q("ssv", "Parameter")) if params is not None else ():
        for t0 in (*TYPES, *TYPE_ALIASES):
            v = p.find(_q("ssv", t0))
            t = TYPE_ALIASES.get(t0, t0)
            if v is not None:
                if t == "Binary":
                    values.append(ParameterValue(p.get("name"), t, v.get("value"), None, where))
                else:
                    values.append(
                        ParameterValue(p.get("name"), t, _typed_value(t, v.get("value")), v.get("unit"), where)
                    )
                break
    return values, read_units(root_el.find(_q("ssv", "Units")))


def _load_document(path: Path, where: str, schema: str, root_tag: str):
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SspError(f"{where}: file not found") from None
    except OSError as exc:
        raise SspError(f"{where}: cannot read ({exc.strerror})") from None
    root_el = xmlsafe.parse_xml(data, where)
    version = xmlsafe.ssp_version(root_el)
    problems = xmlsafe.schema_problems(root_el, schema, where, version)
    if problems:
        raise ValidationError(problems, f"{where} is not valid against the SSP {version} schema")
    if etree.QName(root_el).localname != root_tag:
        raise SspError(f"{where}: expected a {root_tag} document")
    problems = unsupported_elements(root_el, where, version)
    if problems:
        raise ValidationError(problems, where)
    return root_el


def unsupported_elements(root_el, where: str, version: str) -> list[str]:
    """SSP 2.0 elements of the SSP namespaces that this master does not run, each named with its line."""
    if version != "2.0":
        return []
    spaces = set(NS.values())
    out = []
    for el in root_el.iter():
        if not isinstance(el.tag, str):
            continue
        q = etree.QName(el)
        if q.namespace in spaces and q.localname in UNSUPPORTED_20:
            prefix = next(p for p, ns in NS.items() if ns == q.namespace)
            why = UNSUPPORTED_20[q.localname]
            out.append(f"{where} line {el.sourceline}: {prefix}:{q.localname} is not supported ({why})")
    return out


def read_ssv_file(path: Path, where: str | None = None) -> tuple[list[ParameterValue], dict[str, Unit]]:
    """Read and schema-check an ``.ssv`` file."""
    where = where or str(path)
    root_el = _load_document(Path(path), where, "SystemStructureParameterValues.xsd", "ParameterSet")
    return read_parameter_set(root_el, where)


def read_ssm_file(path: Path, where: str) -> list[MappingEntry]:
    """Read and schema-check an ``.ssm`` file."""
    root_el = _load_document(path, where, "SystemStructureParameterMapping.xsd", "ParameterMapping")
    return read_mapping(root_el)


def read_mapping(root_el) -> list[MappingEntry]:
    out = []
    for e in root_el.findall(_q("ssm", "MappingEntry")):
        linear, value_map, _ = _read_transformation(e)
        out.append(
            MappingEntry(e.get("source"), e.get("target"), linear, value_map, _bool(e.get("suppressUnitConversion")))
        )
    return out


def _inline_child(node, prefix: str, tag: str, schema: str, where: str):
    inline = node.find(_q(prefix, tag))
    if inline is None:
        return None
    version = xmlsafe.ssp_version(inline)
    problems = xmlsafe.schema_problems(etree.ElementTree(inline), schema, where, version)
    if problems:
        raise ValidationError(problems, f"{where}: inline {tag} is not valid against the SSP {version} schema")
    return inline


def read_binding(b, root: Path, owner: str, label: str) -> ParameterBinding:
    """One ``ssd:ParameterBinding`` (inline values or a referenced ``.ssv``, optional mapping)."""
    where = f"{label} line {b.sourceline} (binding on '{owner}')"
    if b.get("type", SSV_TYPE) != SSV_TYPE:
        raise SspError(f"{where}: parameter binding type '{b.get('type')}' is not supported (only {SSV_TYPE})")
    if b.get("sourceBase", "SSD") != "SSD":
        raise SspError(f"{where}: sourceBase='component' is not supported; put the .ssv in the SSP")
    source = b.get("source")
    if source:
        ssv = resolve_uri(root, source, where)
        values, units = read_ssv_file(ssv, source)
        origin = source
    else:
        holder = b.find(_q("ssd", "ParameterValues"))
        pset = (
            None
            if holder is None
            else _inline_child(holder, "ssv", "ParameterSet", "SystemStructureParameterValues.xsd", where)
        )
        values, units = read_parameter_set(pset, f"inline binding on '{owner}'") if pset is not None else ([], {})
        origin = f"inline binding on '{owner}'"
        values = [ParameterValue(v.name, v.type, v.value, v.unit, origin) for v in values]
    mapping = []
    m = b.find(_q("ssd", "ParameterMapping"))
    if m is not None:
        if m.get("sourceBase", "SSD") != "SSD":
            raise SspError(f"{where}: parameter mapping with sourceBase='component' is not supported")
        if m.get("source"):
            mapping = read_ssm_file(resolve_uri(root, m.get("source"), where), m.get("source"))
        else:
            inline = _inline_child(m, "ssm", "ParameterMapping", "SystemStructureParameterMapping.xsd", where)
            mapping = read_mapping(inline) if inline is not None else []
    return ParameterBinding(b.get("prefix", ""), values, mapping, units, origin)


def read_bindings(node, root: Path, owner: str, label: str) -> list[ParameterBinding]:
    holder = node.find(_q("ssd", "ParameterBindings"))
    if holder is None:
        return []
    return [read_binding(b, root, owner, label) for b in _children(holder, "ssd", "ParameterBinding")]


# ---------------------------------------------------------------------------------------- the SSD


class _Collector:
    """Gathers problems so that one pass reports all of them."""

    def __init__(self, allow_outside: bool = False) -> None:
        self.problems: list[str] = []
        self.warnings: list[str] = []
        self.allow_outside = allow_outside

    def run(self, fn, *args, default=None):
        try:
            return fn(*args)
        except ValidationError as exc:
            self.problems.extend(f"{exc.context}: {p}" if exc.context else p for p in exc.problems)
        except SspError as exc:
            self.problems.append(str(exc))
        return default


def _read_component(c, root: Path, label: str, prefix: str, col: _Collector) -> Component | None:
    name = c.get("name")
    flat = prefix + name
    where = f"{label} line {c.sourceline}: component '{flat}'"
    type_ = c.get("type", FMU_TYPE)
    if type_ != FMU_TYPE:
        col.problems.append(
            f"{where}: type '{type_}' is not supported (only FMUs, {FMU_TYPE}; inline nested "
            "SSDs as ssd:System elements)"
        )
        return None
    implementation = c.get("implementation", "any")  # ModelExchange: integrated by the master's solver
    source = c.get("source") or ""
    path = col.run(lambda: resolve_uri(root, source, where, allow_outside=col.allow_outside))
    if path is not None and col.allow_outside and root.resolve() not in path.parents:
        col.warnings.append(f"{where}: FMU '{source}' is outside the SSP folder (allowed by --allow-outside-sources)")
    bindings = col.run(read_bindings, c, root, flat, label, default=[])
    return Component(name, c.get("source"), path, implementation, read_connectors(c), bindings, c.sourceline)


def _read_system(node, root: Path, label: str, prefix: str, col: _Collector) -> SystemDef:
    """Read a system; ``prefix`` is the flat-name prefix of its elements ("" at the root, "sub." inside sub)."""
    name = node.get("name")
    owner = prefix[:-1] if prefix else name
    elements = []
    holder = node.find(_q("ssd", "Elements"))
    for el in list(holder) if holder is not None else ():
        if not isinstance(el.tag, str):
            continue
        tag = etree.QName(el).localname
        child_prefix = prefix + el.get("name", "") + "."
        if tag == "Component":
            comp = _read_component(el, root, label, prefix, col)
            if comp is not None:
                elements.append(comp)
        elif tag == "System":
            elements.append(_read_system(el, root, label, child_prefix, col))
        else:
            col.problems.append(
                f"{label} line {el.sourceline}: {tag} '{el.get('name')}' is not supported "
                "(signal dictionaries are not implemented)"
            )
    connections = []
    holder = node.find(_q("ssd", "Connections"))
    for c in _children(holder, "ssd", "Connection") if holder is not None else ():
        linear, value_map, kind = _read_transformation(c)
        if value_map is not None:
            col.problems.append(f"{label} line {c.sourceline}: {kind} on connections is not supported")
        connections.append(
            Connection(
                c.get("startElement") or None,  # "" (as OMSimulator writes for a system connector): not present
                c.get("startConnector"),
                c.get("endElement") or None,
                c.get("endConnector"),
                linear,
                _bool(c.get("suppressUnitConversion")),
                c.sourceline,
            )
        )
    if node.find(_q("ssd", "SignalDictionaries")) is not None:
        col.problems.append(f"{label}: system '{owner}': signal dictionaries are not supported")
    bindings = col.run(read_bindings, node, root, owner, label, default=[])
    ann = node.find(_q("ssd", "Annotations"))
    types = [a.get("type") for a in _children(ann, "ssc", "Annotation")] if ann is not None else []
    return SystemDef(name, read_connectors(node), elements, connections, bindings, types, node.sourceline)


def _annotated_step(nodes) -> tuple[float | None, str | None, list[str]]:
    """Step size from OSP's ``FixedStepAlgorithm baseStepSize`` or OMSimulator's ``FixedStepMaster stepSize``."""
    found: dict[str, float] = {}
    problems = []
    for holder in nodes:
        if holder is None:
            continue
        for a in _children(holder, "ssc", "Annotation"):
            kind = a.get("type")
            wanted = {
                OSP_ANNOTATION: ("FixedStepAlgorithm", "baseStepSize"),
                OMS_ANNOTATION: ("FixedStepMaster", "stepSize"),
            }.get(kind)
            if wanted is None:
                continue  # unknown annotations are kept in the file and ignored
            for el in a.iter():
                if isinstance(el.tag, str) and etree.QName(el).localname == wanted[0] and el.get(wanted[1]):
                    try:
                        found.setdefault(kind, float(el.get(wanted[1])))
                    except ValueError:
                        problems.append(f"annotation {kind}: {wanted[1]}='{el.get(wanted[1])}' is not a number")
    for kind in (OSP_ANNOTATION, OMS_ANNOTATION):
        if kind in found:
            return found[kind], f"{kind} annotation", problems
    return None, None, problems


def read_ssd(root: Path, ssd_file: Path, label: str, *, allow_outside: bool = False) -> SsdDocument:
    """Read, schema-validate (SSP 1.0, or 2.0 for ``version="2.0"``) and interpret an SSD; raise
    :class:`ValidationError` listing every problem. ``allow_outside``: FMU sources may leave the SSP folder
    (:func:`resolve_uri`; each one is a warning in :attr:`SsdDocument.warnings`)."""
    try:
        data = ssd_file.read_bytes()
    except OSError as exc:
        raise SspError(f"{label}: cannot read ({exc.strerror})") from None
    doc = xmlsafe.parse_xml(data, label)
    if etree.QName(doc).localname != "SystemStructureDescription" or etree.QName(doc).namespace != NS["ssd"]:
        raise SspError(
            f"{label}: not an SSP 1.0 SystemStructureDescription (root element is "
            f"'{etree.QName(doc).localname}' in namespace '{etree.QName(doc).namespace}')"
        )
    version = xmlsafe.ssp_version(doc)
    problems = xmlsafe.schema_problems(doc, "SystemStructureDescription.xsd", label, version)
    if problems:
        raise ValidationError(problems, f"{label} is not valid against the SSP {version} schema")
    col = _Collector(allow_outside)
    col.problems.extend(unsupported_elements(doc, label, version))
    system = _read_system(doc.find(_q("ssd", "System")), root, label, "", col)
    exp = doc.find(_q("ssd", "DefaultExperiment"))
    start = float(exp.get("startTime")) if exp is not None and exp.get("startTime") else None
    stop = float(exp.get("stopTime")) if exp is not None and exp.get("stopTime") else None
    step, source, step_problems = _annotated_step(
        [
            exp.find(_q("ssd", "Annotations")) if exp is not None else None,
            doc.find(_q("ssd", "System")).find(_q("ssd", "Annotations")),
            doc.find(_q("ssd", "Annotations")),
        ]
    )
    col.problems.extend(f"{label}: {p}" for p in step_problems)
    if col.problems:
        raise ValidationError(col.problems, label)
    return SsdDocument(
        doc.get("name"),
        doc.get("version"),
        system,
        read_units(doc.find(_q("ssd", "Units"))),
        start,
        stop,
        step,
        source,
        label,
        root,
        col.warnings,
    )
