"""The flattened system: components with their FMUs, resolved links between FMU variables, parameters, experiment.

Nested systems are flattened: a component ``c`` inside system ``sub`` is called ``sub.c`` (the root system's own
name is not part of flat names, as in SSP hierarchical parameter names). A connection chain through system
connectors, e.g. ``a.y -> sub.u`` and ``sub.u -> sub.c.u``, becomes one :class:`Link` from ``a.y`` to ``sub.c.u``
whose affine map composes every unit conversion and ``LinearTransformation`` along the way.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from . import archive, ssp
from .errors import CosimError, ValidationError
from .fmi import FmuModel
from .units import Unit, UnitError, compose, conversion

LOG = logging.getLogger("orchestrator")
SOURCE_KINDS = ("output", "calculatedParameter")
SINK_KINDS = ("input", "parameter")


@dataclass
class ComponentModel:
    """One FMU component of the flattened system."""

    name: str  # flat name, e.g. "sub.spring"
    fmu: FmuModel
    connectors: dict[str, ssp.Connector]
    definition: ssp.Component
    index: int  # position in document order


@dataclass(frozen=True)
class Link:
    """Data flow from one FMU variable to another: ``dst = a * src + b`` (``a, b = 1, 0`` for non-Real)."""

    src: str
    src_var: str
    dst: str
    dst_var: str
    type: str
    a: float = 1.0
    b: float = 0.0
    parameter: bool = False  # calculatedParameter -> parameter: applied during initialization only
    via: tuple[str, ...] = ()  # system connectors on the way

    @property
    def identity(self) -> bool:
        return self.a == 1.0 and self.b == 0.0

    def describe(self) -> str:
        path = " -> ".join((f"{self.src}.{self.src_var}", *self.via, f"{self.dst}.{self.dst_var}"))
        if not self.identity:
            path += f" (x{self.a:.10g} {'+' if self.b >= 0 else '-'} {abs(self.b):.10g})"
        return path


@dataclass
class Experiment:
    """Defaults from the SSD: start/stop from DefaultExperiment, step from the OSP or OMSimulator annotation."""

    start: float | None
    stop: float | None
    step: float | None
    step_source: str | None


# ------------------------------------------------------------------------------------------ flattening


@dataclass
class _Node:
    """A connector in the flattened graph: of a component (``comp`` set) or of a system."""

    key: str  # full name: "sub.c.u" or "sub.port"
    kind: str
    unit: str | None  # explicit or the FMU variable's
    comp: str | None = None
    var: str | None = None
    type: str | None = None


@dataclass
class _Edge:
    src: str
    dst: str
    linear: tuple[float, float] | None
    suppress: bool
    where: str


@dataclass
class Flattened:
    components: list[ComponentModel] = field(default_factory=list)
    nodes: dict[str, _Node] = field(default_factory=dict)
    edges: list[_Edge] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    # system path -> (depth, binding list), components too, for parameter precedence
    binding_owners: list[tuple[int, str, list[ssp.ParameterBinding]]] = field(default_factory=list)


def flatten(doc: ssp.SsdDocument, fmus: dict[str, FmuModel]) -> Flattened:
    """Walk the system tree: components in document order, connector nodes, directed edges."""
    flat = Flattened()
    _flatten_system(doc.system, "", 0, doc, fmus, flat)
    return flat


def _connector_unit(conn: ssp.Connector, fmu: FmuModel | None) -> str | None:
    if conn.unit:
        return conn.unit
    if fmu is not None and conn.name in fmu.variables:
        return fmu.variables[conn.name].unit
    return None


def _flatten_system(sysdef: ssp.SystemDef, prefix: str, depth: int, doc, fmus, flat: Flattened) -> None:
    owner = prefix[:-1] if prefix else sysdef.name
    flat.binding_owners.append((depth, prefix, sysdef.bindings))
    for c in sysdef.connectors:
        flat.nodes[prefix + c.name] = _Node(prefix + c.name, c.kind, c.unit, type=c.type)
    children: dict[str, object] = {}
    for el in sysdef.elements:
        if el.name in children:
            flat.problems.append(f"system '{owner}': two elements named '{el.name}'")
        children[el.name] = el
        if isinstance(el, ssp.SystemDef):
            _flatten_system(el, prefix + el.name + ".", depth + 1, doc, fmus, flat)
            continue
        name = prefix + el.name
        fmu = fmus.get(name)
        if fmu is not None:
            flat.components.append(
                ComponentModel(name, fmu, {c.name: c for c in el.connectors}, el, len(flat.components))
            )
        flat.binding_owners.append((depth + 1, name + ".", el.bindings))
        for c in el.connectors:
            var = fmu.variables.get(c.name) if fmu else None
            flat.nodes[f"{name}.{c.name}"] = _Node(
                f"{name}.{c.name}",
                c.kind,
                _connector_unit(c, fmu),
                name,
                c.name,
                c.type or (var.type if var else None),
            )
    for conn in sysdef.connections:
        _add_edge(conn, sysdef, prefix, owner, children, doc.label, flat)


def _endpoint(element, connector, sysdef, prefix, children, where, flat) -> tuple[str, bool] | None:
    """(node key, is_source) of one end of a connection, or None after recording a problem."""
    if element is None:
        key = prefix + connector
        node = flat.nodes.get(key)
        if node is None:
            flat.problems.append(f"{where}: system '{prefix[:-1] or sysdef.name}' has no connector '{connector}'")
            return None
        return key, node.kind in ("input", "parameter")  # seen from inside, a system input is a source
    if element not in children:
        flat.problems.append(f"{where}: no element '{element}' in system '{prefix[:-1] or sysdef.name}'")
        return None
    key = f"{prefix}{element}.{connector}"
    node = flat.nodes.get(key)
    if node is None:
        flat.problems.append(
            f"{where}: element '{prefix}{element}' has no connector '{connector}' "
            "(declare it in the element's <ssd:Connectors>)"
        )
        return None
    return key, node.kind in SOURCE_KINDS


def _add_edge(conn: ssp.Connection, sysdef, prefix, owner, children, label, flat: Flattened) -> None:
    where = f"{label} line {conn.line}: connection {conn.describe()}" + (f" in '{owner}'" if prefix else "")
    a = _endpoint(conn.start_element, conn.start_connector, sysdef, prefix, children, where, flat)
    b = _endpoint(conn.end_element, conn.end_connector, sysdef, prefix, children, where, flat)
    if a is None or b is None:
        return
    (ka, a_src), (kb, b_src) = a, b
    if a_src == b_src:
        what = "outputs (an output is wired to an output)" if a_src else "inputs (nothing drives it)"
        flat.problems.append(f"{where}: both ends are {what}")
        return
    src, dst = (ka, kb) if a_src else (kb, ka)
    flat.edges.append(_Edge(src, dst, conn.linear, conn.suppress_unit_conversion, where))


# ----------------------------------------------------------------------------------------- links


def _lookup_unit(name: str, doc_units: dict[str, Unit], fmus: Sequence[FmuModel]) -> Unit | None:
    if name in doc_units:
        return doc_units[name]
    for f in fmus:
        if name in f.units:
            return f.units[name]
    return None


def resolve_links(flat: Flattened, doc_units: dict[str, Unit]) -> tuple[list[Link], dict[str, list[tuple]]]:
    """Links between component variables, and for each undriven system connector the variables it feeds.

    Returns ``(links, system_inputs)`` where ``system_inputs[key] = [(comp, var, a, b), ...]`` so that a
    parameter bound to a system connector can be forwarded as a start value.
    """
    incoming: dict[str, list[_Edge]] = {}
    for e in flat.edges:
        incoming.setdefault(e.dst, []).append(e)
    for dst, edges in incoming.items():
        if len(edges) > 1:
            flat.problems.append(
                f"'{dst}' is driven by {len(edges)} connections ("
                + "; ".join(e.where.split(": connection ")[-1] for e in edges)
                + ")"
            )
    fmus = [c.fmu for c in flat.components]
    links, system_inputs = [], {}
    for node in flat.nodes.values():
        if node.comp is None or node.kind not in SINK_KINDS or node.key not in incoming:
            continue
        chain, start = _trace_back(node.key, incoming, flat)
        if chain is None:
            continue
        first = flat.nodes[start]
        affine = _chain_affine(first, chain, flat, doc_units, fmus)
        if affine is None:
            continue
        via = tuple(e.src for e in chain[1:])
        if first.comp is None:  # reaches a system connector that nothing drives from outside
            system_inputs.setdefault(start, []).append((node.comp, node.var, *affine))
            continue
        links.append(
            Link(
                first.comp,
                first.var,
                node.comp,
                node.var,
                node.type or first.type or "Real",
                affine[0],
                affine[1],
                parameter=node.kind == "parameter",
                via=via,
            )
        )
    return links, system_inputs


def _trace_back(key: str, incoming, flat: Flattened) -> tuple[list[_Edge] | None, str]:
    """Edges from the source of ``key``'s data to ``key``, in flow order."""
    chain, seen = [], {key}
    while key in incoming:
        edge = incoming[key][0]
        chain.append(edge)
        key = edge.src
        if key in seen:
            flat.problems.append(f"connection loop through system connectors at '{key}'")
            return None, key
        seen.add(key)
        if flat.nodes[key].comp is not None:
            break
    chain.reverse()
    return chain, key


def _chain_affine(first: _Node, chain: list[_Edge], flat, doc_units, fmus) -> tuple[float, float] | None:
    """Compose unit conversions (source unit to target unit) and LinearTransformations along ``chain``.

    SSP 1.0: units are converted first, then ``target = factor * converted + offset`` (ssc:LinearTransformation).
    A system connector without a unit inherits the unit flowing into it.
    """
    affine, unit = (1.0, 0.0), first.unit
    for e in chain:
        dst = flat.nodes[e.dst]
        target_unit = dst.unit or unit
        if not e.suppress and unit and target_unit and unit != target_unit:
            u1, u2 = _lookup_unit(unit, doc_units, fmus), _lookup_unit(target_unit, doc_units, fmus)
            missing = [n for n, u in ((unit, u1), (target_unit, u2)) if u is None]
            if missing:
                flat.problems.append(
                    f"{e.where}: unit '{missing[0]}' is not defined; add it to <ssd:Units> to "
                    f"convert '{unit}' to '{target_unit}'"
                )
                return None
            try:
                affine = compose(affine, conversion(u1, u2))
            except UnitError as exc:
                flat.problems.append(f"{e.where}: cannot convert: {exc}")
                return None
        if e.linear is not None:
            affine = compose(affine, e.linear)
        unit = target_unit
    return affine


# ------------------------------------------------------------------------------------------ the system


class System:
    """A loaded, validated SSP: what :class:`~orchestrator.master.Simulation` runs.

    Owns the temporary directory holding the unpacked SSP and FMUs: call :meth:`close` (or use ``with``) when
    done. Loading is separate from running so that one System can be simulated many times.

    Attributes
    ----------
    components : list of ComponentModel
        In SSD document order.
    links : list of Link
        Resolved signal and parameter connections.
    parameters : dict
        ``(component, variable) -> Assignment`` from the SSD bindings and the load-time parameter sets/values.
    experiment : Experiment
        Start, stop and step from the SSD (each may be None).
    warnings : list of str
        Unconnected inputs, ignored parameter names, ... (each once; logged when the system was loaded)
    notes : list of str
        The part of :attr:`warnings` logged at INFO level only (inputs the SSD does not declare).
    """

    def __init__(
        self,
        *,
        name,
        label,
        path,
        document,
        components,
        links,
        system_inputs,
        layers,
        parameters,
        warnings,
        workspace: archive.Workspace,
        units,
        notes: Sequence[str] = (),
    ):
        self.name = name
        self.label = label
        self.path = Path(path)
        self.document = document
        self.components: list[ComponentModel] = components
        self.links: list[Link] = links
        self.system_inputs = system_inputs
        self.layers = layers  # precedence layers of the SSD and load-time values
        self.parameters = parameters
        self.warnings: list[str] = warnings
        self.notes: list[str] = list(notes)  # the warnings that were logged at INFO level only (cosim info shows them)
        self.workspace = workspace
        self.units = units
        doc = document
        self.experiment = Experiment(doc.start_time, doc.stop_time, doc.step_size, doc.step_source)

    @property
    def root(self) -> Path:
        """Folder holding the (unpacked) SSP."""
        return self.document.root

    def component(self, name: str) -> ComponentModel:
        for c in self.components:
            if c.name == name:
                return c
        raise CosimError(
            f"{self.label}: no component '{name}' (components: {', '.join(c.name for c in self.components)})"
        )

    def variable_names(self, causalities: Sequence[str] = ("output",)) -> list[str]:
        """``component.variable`` of every variable with one of ``causalities``, components in SSD order."""
        return [
            f"{c.name}.{v.name}"
            for c in self.components
            for v in c.fmu.variables.values()
            if v.causality in causalities
        ]

    def resolve_parameters(self, extra_layers: Sequence = ()) -> dict:
        """Assignments of the SSD and load-time layers plus ``extra_layers``; ValidationError on problems."""
        from . import params

        if not extra_layers:
            return self.parameters
        variables = {c.name: c.fmu.variables for c in self.components}
        out, problems, warnings = params.resolve(
            variables, self.system_inputs, [*self.layers, *extra_layers], self.units
        )
        if problems:
            raise ValidationError(problems, self.label)
        return out

    def close(self) -> None:
        """Remove the temporary directory (unpacked SSP and FMUs)."""
        self.workspace.close()

    def __enter__(self) -> System:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<System {self.name!r} from {self.label}: {len(self.components)} components, {len(self.links)} links>"
