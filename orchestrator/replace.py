"""Swap the FMU of one component of an SSP (``cosim replace``), keeping what still fits.

The component gets the new FMU as its ``source``; each of its connectors is kept when the new FMU has a variable
of that name (or of the name ``mapping`` gives it), with a matching causality and type, else dropped together
with every connection that uses it; every parameter value bound to the component (its own bindings, the
systems' bindings that name it, and the other ``.ssv`` files of the package, which ``--parameter-set`` and
``--scenario`` apply) is kept when the new FMU has a settable variable of that name, else dropped. The result
says what was kept, renamed and dropped, so nothing changes silently. Everything else of the package is copied
byte for byte; the old FMU file is left out when no other component uses it.

Example::

    from orchestrator.replace import replace_component

    report = replace_component("models.ssp", "controller", "PidController.fmu", "pid.ssp",
                               mapping={"M_cmd": "M_cmd"})
    report.dropped_connections   # ['eso.D_hat_phi -> controller.D_hat_phi', ...]
"""

from __future__ import annotations

import shutil
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from . import xmlsafe
from .archive import Workspace
from .errors import SspError, did_you_mean
from .fmi import FmuModel, Variable
from .ssp import NS, open_package, resolve_uri

_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
_KIND_CAUSALITY = {
    "input": ("input",),
    "output": ("output",),
    "parameter": ("parameter", "input"),
    "calculatedParameter": ("calculatedParameter", "output"),
    "inout": ("input", "output"),
}


@dataclass
class ReplaceReport:
    """What :func:`replace_component` did. Connections are ``"a.x -> b.y"``; parameters ``"comp.var (file)"``."""

    output: Path
    component: str
    source: str  # the component's new source URI
    kept_connections: list[str] = field(default_factory=list)
    renamed_connectors: list[tuple[str, str]] = field(default_factory=list)
    dropped_connectors: list[str] = field(default_factory=list)  # "name: why"
    dropped_connections: list[str] = field(default_factory=list)
    dropped_parameters: list[str] = field(default_factory=list)
    kept_parameters: int = 0
    unconnected_inputs: list[str] = field(default_factory=list)  # inputs of the new FMU nothing drives


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _parse(path: Path, where: str) -> etree._ElementTree:
    """Parse with the checks of :func:`orchestrator.xmlsafe.parse_xml`, keeping comments (the file is rewritten)."""
    data = path.read_bytes()
    xmlsafe.parse_xml(data, where)  # refuses DOCTYPEs, reports broken XML
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, remove_comments=False)
    return etree.ElementTree(etree.fromstring(data, parser))


def _write_xml(tree: etree._ElementTree, path: Path) -> None:
    tree.write(str(path), xml_declaration=True, encoding="UTF-8")


# ------------------------------------------------------------------------------------- finding things


def _find_component(system: etree._Element, path: str, label: str) -> tuple[etree._Element, list[etree._Element]]:
    """The ``ssd:Component`` at the flat name ``path`` (``sub.comp`` inside nested systems) and its systems,
    outermost first."""
    systems, node = [system], None
    parts = path.split(".")
    for i, part in enumerate(parts):
        elements = systems[-1].find(_q("ssd", "Elements"))
        children = [] if elements is None else [e for e in elements if e.get("name") is not None]
        match = [e for e in children if e.get("name") == part]
        if not match:
            names = [e.get("name") for e in children if etree.QName(e).localname == "Component"]
            raise SspError(
                f"{label}: no component '{path}'{did_you_mean(part, names)} (components: {', '.join(names)})"
            )
        node = match[0]
        if i < len(parts) - 1:
            if etree.QName(node).localname != "System":
                raise SspError(f"{label}: '{'.'.join(parts[: i + 1])}' is not a system")
            systems.append(node)
    if etree.QName(node).localname != "Component":
        raise SspError(f"{label}: '{path}' is a system, not a component")
    return node, systems


def _connector_type(conn: etree._Element) -> str | None:
    for t in _TYPES:
        if conn.find(_q("ssc", t)) is not None:
            return t
    return None


def _why_not(conn: etree._Element, var: Variable | None, new_name: str) -> str | None:
    """Why connector ``conn`` cannot stay on the new FMU (``None``: it can)."""
    if var is None:
        return f"the new FMU has no variable '{new_name}'"
    kind = conn.get("kind", "")
    if var.causality not in _KIND_CAUSALITY.get(kind, (kind,)):
        return f"'{new_name}' is a {var.causality} of the new FMU, the connector a {kind}"
    declared = _connector_type(conn)
    if declared is not None and declared != var.type and {declared, var.type} != {"Integer", "Enumeration"}:
        return f"'{new_name}' is a {var.type} on the new FMU, the connector a {declared}"
    return None


# ------------------------------------------------------------------------------- connectors, connections


def _swap_connectors(comp, variables, mapping, report: ReplaceReport) -> tuple[dict[str, str], set[str]]:
    """Keep, rename or drop the component's connectors; return ``(renamed old -> new, dropped names)``."""
    holder = comp.find(_q("ssd", "Connectors"))
    renamed, dropped = {}, set()
    for conn in [] if holder is None else list(holder.findall(_q("ssd", "Connector"))):
        old = conn.get("name")
        new = mapping.get(old, old)
        why = _why_not(conn, variables.get(new), new)
        if why:
            holder.remove(conn)
            dropped.add(old)
            report.dropped_connectors.append(f"{old}: {why}")
        elif new != old:
            conn.set("name", new)
            renamed[old] = new
            report.renamed_connectors.append((old, new))
    return renamed, dropped


def _endpoint(c, side: str, name: str) -> bool:
    return c.get(f"{side}Element") == name


def _describe(c) -> str:
    a = ".".join(x for x in (c.get("startElement"), c.get("startConnector")) if x)
    b = ".".join(x for x in (c.get("endElement"), c.get("endConnector")) if x)
    return f"{a} -> {b}"


def _swap_connections(parent, name: str, renamed, dropped, report: ReplaceReport) -> set[str]:
    """Drop the parent system's connections to dropped connectors, rename the others; return the connected
    inputs of the component (new names)."""
    holder = parent.find(_q("ssd", "Connections"))
    driven: set[str] = set()
    for c in [] if holder is None else list(holder.findall(_q("ssd", "Connection"))):
        touches = [s for s in ("start", "end") if _endpoint(c, s, name)]
        if not touches:
            continue
        text = _describe(c)
        if any(c.get(f"{s}Connector") in dropped for s in touches):
            holder.remove(c)
            report.dropped_connections.append(text)
            continue
        for s in touches:
            old = c.get(f"{s}Connector")
            c.set(f"{s}Connector", renamed.get(old, old))
        if "end" in touches:
            driven.add(c.get("endConnector"))
        report.kept_connections.append(_describe(c))
    return driven


# ------------------------------------------------------------------------------------------ parameters


@dataclass
class _SsvEdit:
    """One ``.ssv`` file of the package and the parameter names to drop from it."""

    path: Path
    tree: etree._ElementTree
    drop: set[str] = field(default_factory=set)


def _parameters(tree: etree._ElementTree) -> list[etree._Element]:
    holder = tree.getroot().find(_q("ssv", "Parameters"))
    return [] if holder is None else list(holder.findall(_q("ssv", "Parameter")))


def _settable(variables: Mapping[str, Variable], name: str) -> bool:
    var = variables.get(name)
    return var is not None and var.settable


def _filter_values(params, strip: str, variables, mapping, origin: str, comp: str, report) -> set[str]:
    """Names of ``params`` (``ssv:Parameter`` elements) that name the component but no settable variable of the
    new FMU. ``strip``: the text before the variable name (``"controller."`` for a system binding, or the
    binding's prefix); a parameter not starting with it is not the component's."""
    drop = set()
    for p in params:
        full = p.get("name", "")
        if not full.startswith(strip):
            continue
        var = full[len(strip) :]
        if _settable(variables, mapping.get(var, var)):
            if mapping.get(var, var) != var:
                p.set("name", strip + mapping[var])
            report.kept_parameters += 1
        else:
            drop.add(full)
            report.dropped_parameters.append(f"{comp}.{var} ({origin})")
    return drop


def _remove_parameters(tree: etree._ElementTree, drop: set[str]) -> int:
    """Remove the named parameters; return how many are left."""
    params = _parameters(tree)
    for p in params:
        if p.get("name") in drop:
            p.getparent().remove(p)
    return len(params) - sum(p.get("name") in drop for p in params)


def _component_bindings(comp, root: Path, variables, mapping, name: str, label: str, report) -> dict[Path, _SsvEdit]:
    """Filter the component's own bindings; inline ones in place, files returned for writing."""
    edits: dict[Path, _SsvEdit] = {}
    holder = comp.find(_q("ssd", "ParameterBindings"))
    for b in [] if holder is None else list(holder.findall(_q("ssd", "ParameterBinding"))):
        if b.find(_q("ssd", "ParameterMapping")) is not None:
            report.dropped_parameters.append(f"{name}: a binding with a ParameterMapping, kept unchanged (check it)")
            continue
        prefix = b.get("prefix", "")
        source = b.get("source")
        if source:
            path = resolve_uri(root, source, f"{label} (binding on '{name}')")
            edit = edits.setdefault(path, _SsvEdit(path, _parse(path, source)))
            edit.drop |= _filter_values(_parameters(edit.tree), prefix, variables, mapping, source, name, report)
            left = len(_parameters(edit.tree)) - len(edit.drop)
        else:
            values = b.find(_q("ssd", "ParameterValues"))
            pset = None if values is None else values.find(_q("ssv", "ParameterSet"))
            if pset is None:
                continue
            tree = etree.ElementTree(pset)
            drop = _filter_values(_parameters(tree), prefix, variables, mapping, "inline", name, report)
            left = _remove_parameters(tree, drop)
        if left == 0:
            holder.remove(b)
    if holder is not None and len(holder) == 0:
        comp.remove(holder)
    return edits


def _system_parameter_files(root: Path, skip: set[Path]) -> list[Path]:
    """The package's ``.ssv`` files not bound to the component itself (system bindings, ``--scenario`` sets)."""
    return sorted(p for p in root.rglob("*.ssv") if p.resolve() not in skip)


# ------------------------------------------------------------------------------------------ the package


def _check_output(ssp: Path, output: Path) -> None:
    if output.resolve() == Path(ssp).resolve():
        raise SspError(f"{output}: the output would overwrite the input; give another --output")
    if output.suffix.lower() != ".ssp" and output.exists() and any(output.iterdir()):
        raise SspError(f"{output}: folder exists and is not empty; give a new folder or a .ssp file")


def _place_fmu(root: Path, fmu: Path, comp) -> str:
    """Copy the new FMU into ``resources/``; return its URI. A different file of that name is an error."""
    uri = f"resources/{fmu.name}"
    target = root / uri
    if target.exists() and target.read_bytes() != fmu.read_bytes():
        raise SspError(f"{uri}: the SSP already holds a different file of that name; rename {fmu.name}")
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, target)
    return uri


def _drop_unused_fmu(root: Path, ssd_root: etree._Element, old: Path) -> None:
    used = {
        resolve_uri(root, c.get("source"), "SSD").resolve()
        for c in ssd_root.iter(_q("ssd", "Component"))
        if c.get("source") and not c.get("source").startswith(("http:", "https:"))
    }
    if old.resolve() not in used and old.is_file():
        old.unlink()


def _pack(root: Path, output: Path) -> None:
    output.parent.mkdir(parents=True, exist_ok=True)
    if output.suffix.lower() == ".ssp":
        tmp = output.with_name(output.name + ".part")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(q for q in root.rglob("*") if q.is_file()):
                zf.write(p, p.relative_to(root).as_posix())
        tmp.replace(output)
    else:
        shutil.copytree(root, output, dirs_exist_ok=True)


def replace_component(
    ssp: str | Path,
    component: str,
    fmu: str | Path,
    output: str | Path,
    *,
    mapping: Mapping[str, str] | None = None,
    ssd: str | None = None,
) -> ReplaceReport:
    """Write ``output`` (a ``.ssp`` zip, or a folder): ``ssp`` with ``component``'s FMU replaced by ``fmu``.

    Parameters
    ----------
    component : str
        Flat component name (``controller``; ``sub.comp`` inside nested systems).
    mapping : mapping of str to str, optional
        Old connector or parameter name -> the new FMU's variable name, for those the new FMU names otherwise.

    Raises
    ------
    SspError
        Unknown component (with suggestions), an unreadable SSP or FMU, a ``mapping`` naming no connector or no
        variable of the new FMU, an output that would overwrite the input.
    """
    mapping = dict(mapping or {})
    fmu, output = Path(fmu), Path(output)
    if not fmu.is_file():
        raise SspError(f"{fmu}: no such FMU file")
    _check_output(Path(ssp), output)
    variables = FmuModel(fmu, str(fmu)).variables
    bad = [v for v in mapping.values() if v not in variables]
    if bad:
        raise SspError(f"--map: the new FMU {fmu.name} has no variable '{bad[0]}'{did_you_mean(bad[0], variables)}")
    ws = Workspace()
    try:
        src_root, ssd_file, label = open_package(Path(ssp), ws, ssd)
        root = ws.new_dir("replaced")
        shutil.copytree(src_root, root, dirs_exist_ok=True)
        report = _rewrite(root, root / ssd_file.relative_to(src_root), label, component, fmu, variables, mapping)
        _pack(root, output)
    finally:
        ws.close()
    report.output = output
    return report


def _rewrite(root: Path, ssd_file: Path, label, component, fmu, variables, mapping) -> ReplaceReport:
    tree = _parse(ssd_file, label)
    system = tree.getroot().find(_q("ssd", "System"))
    if system is None:
        raise SspError(f"{label}: no ssd:System")
    comp, systems = _find_component(system, component, label)
    name = comp.get("name")
    unknown = [old for old in mapping if old not in _connector_names(comp) and not _is_parameter(comp, root, old)]
    if unknown:
        names = _connector_names(comp)
        raise SspError(
            f"--map: component '{component}' has no connector '{unknown[0]}'{did_you_mean(unknown[0], names)}"
        )
    old_fmu = resolve_uri(root, comp.get("source", ""), label)
    report = ReplaceReport(Path(), component, _place_fmu(root, fmu, comp))
    comp.set("source", report.source)
    renamed, dropped = _swap_connectors(comp, variables, mapping, report)
    driven = _swap_connections(systems[-1], name, renamed, dropped, report)
    report.unconnected_inputs = sorted(n for n, v in variables.items() if v.causality == "input" and n not in driven)
    edits = _component_bindings(comp, root, variables, mapping, component, label, report)
    for path in _system_parameter_files(root, {p.resolve() for p in edits}):
        edit = _SsvEdit(path, _parse(path, str(path.relative_to(root))))
        edit.drop = _filter_values(_parameters(edit.tree), f"{component}.", variables, mapping,
                                   str(path.relative_to(root)), component, report)  # fmt: skip
        if edit.drop:
            edits[path] = edit
    for edit in edits.values():
        if _remove_parameters(edit.tree, edit.drop) == 0 and not _referenced(tree.getroot(), root, edit.path):
            edit.path.unlink()
        else:
            _write_xml(edit.tree, edit.path)
    _write_xml(tree, ssd_file)
    _drop_unused_fmu(root, tree.getroot(), old_fmu)
    return report


def _connector_names(comp) -> list[str]:
    holder = comp.find(_q("ssd", "Connectors"))
    return [] if holder is None else [c.get("name") for c in holder.findall(_q("ssd", "Connector"))]


def _is_parameter(comp, root: Path, name: str) -> bool:
    """Whether ``name`` is a parameter of one of the component's bound ``.ssv`` files (``--map`` renames those)."""
    holder = comp.find(_q("ssd", "ParameterBindings"))
    for b in [] if holder is None else holder.findall(_q("ssd", "ParameterBinding")):
        if b.get("source"):
            path = resolve_uri(root, b.get("source"), "binding")
            if any(p.get("name") == b.get("prefix", "") + name for p in _parameters(_parse(path, b.get("source")))):
                return True
    return False


def _referenced(ssd_root: etree._Element, root: Path, path: Path) -> bool:
    """Whether a binding still uses the ``.ssv`` at ``path`` (an emptied file nobody binds is removed)."""
    for b in ssd_root.iter(_q("ssd", "ParameterBinding")):
        if b.get("source") and resolve_uri(root, b.get("source"), "binding").resolve() == path.resolve():
            return True
    return False
