"""One FMI 2.0 co-simulation FMU of a whole SSP system (``cosim export --single-fmu``).

Hosts without SSP import (many Simulink and Modelica set-ups) would otherwise import every FMU and draw every
connection by hand. :func:`build_single_fmu` loads the system with the orchestrator (the SSP's parameter sets,
then the caller's parameter sets and single values: the precedence of ``cosim run``), and builds an *FMU
container* with fmu-manipulation-toolbox 2.0 (``FMUContainer``): a C binary that embeds the component FMUs
unchanged, links them and steps them with a fixed step. What this module adds to the toolbox:

* every resolved parameter becomes a start value the container sets on its embedded FMU before initialization
  (the toolbox's own SSP reader takes no parameter set);
* every output of every component is exposed as ``component.variable`` (``plant.phi``), Real outputs with their
  unit and ``<UnitDefinitions>`` copied from the embedded FMUs;
* the embedding order (the container initializes the FMUs one after the other in it, cutting feedback loops,
  and ``gauss-seidel`` steps in it) is chosen by :func:`embedding_order` so that the container's
  initialization gives what the orchestrator's fixed-point initialization gives, and the build **checks** that:
  it runs the built FMU with fmpy beside the orchestrator for ``verify_time`` seconds and refuses a difference
  larger than ``VERIFY_RTOL`` of any output's scale;
* a modelDescription that states the step, the algorithm, the order and the parameters applied (its
  ``description`` and ``documentation/index.html``), a DefaultExperiment from the SSP, a guid derived from the
  content and a byte-reproducible archive (fixed dates, sorted entries, no user name, no clock time).

Algorithms: ``jacobi`` (the container's default mode: every FMU reads the values of the previous communication
point, as ``cosim run --algorithm jacobi`` and libcosim) and ``gauss-seidel`` (the toolbox's sequential mode: the
FMUs step in the embedding order, each reading what the ones before it just computed, as ``cosim run --order
<that order>``). The container's internal step is the communication step of ``cosim run``; a host calling
``fmi2DoStep`` with a multiple of it gets that many internal steps.

A library: ``cosim export --single-fmu`` (:mod:`fmus.cli`) calls :func:`build_single_fmu`.
"""

from __future__ import annotations

import hashlib
import html
import logging
import re
import shutil
import tempfile
import uuid
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from fmus.build import BuildError, validate_built_fmu, write_reproducible_zip
from orchestrator import CosimError, RunOptions, Simulation, load_ssp

ALGORITHMS = ("jacobi", "gauss-seidel")
VERIFY_RTOL = 1e-9  # of each output's scale (its range, else its magnitude): what the tests hold the FMU to
VERIFY_TIME = 0.05  # s simulated by the build's own check (50 steps of 1 ms: the initialization shows at once)
TOOL = "cosim export --single-fmu (fmu-manipulation-toolbox FMUContainer {version})"
LOG = logging.getLogger("fmus.single")


class SingleFmuError(CosimError, RuntimeError):
    """The single FMU cannot be built; the message names the system or component and what to do."""


@dataclass(frozen=True)
class SingleFmu:
    """What :func:`build_single_fmu` wrote.

    Attributes
    ----------
    path : Path
        The FMU file.
    identifier : str
        Its modelIdentifier (= file stem).
    step : float
        The container's internal step [s].
    algorithm : str
        ``jacobi`` or ``gauss-seidel``.
    order : tuple of str
        Component names in embedding order (the initialization order, and the stepping order of Gauss-Seidel).
    outputs : tuple of str
        Exposed variables, ``component.variable``.
    parameters : int
        Number of start values set on the embedded FMUs.
    deviation : float
        Largest difference to the orchestrator found by the build's check, relative to the output's scale.
    """

    path: Path
    identifier: str
    step: float
    algorithm: str
    order: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: int
    deviation: float


# ----------------------------------------------------------------------------------------------- order


def _feeds_through(fmu, input_name: str) -> bool:
    """Does an output of ``fmu`` (an orchestrator FmuModel) depend directly on ``input_name``?"""
    for out in fmu.output_names():
        deps = fmu.dependencies.get(out)
        if deps is None or input_name in deps:  # no dependencies attribute: every input (FMI 2.0)
            return True
    return False


def embedding_order(system) -> list[str]:
    """Component names in the order the container initializes (and Gauss-Seidel steps) them.

    The container initializes its FMUs once each, in this order, each with the outputs of those before it; a
    link from a later FMU is not propagated (a feedback loop is cut there). The orchestrator instead iterates
    the whole system to a fixed point. So that both agree, every FMU should come after as many of its
    producers as possible: repeatedly take the component with the fewest producers not yet placed; on a tie,
    one without direct feedthrough on those inputs first (its outputs at t0 are its state), then document
    order. The result is also a valid Gauss-Seidel order (a component reads a feedthrough input from a
    component placed before it) unless the system has an algebraic loop. :func:`build_single_fmu` verifies
    the outcome numerically.
    """
    names = [c.name for c in system.components]
    by_name = {c.name: c for c in system.components}
    producers: dict[str, dict[str, list[str]]] = {n: {} for n in names}  # consumer -> producer -> its inputs
    for lk in system.links:
        if lk.src != lk.dst:
            producers[lk.dst].setdefault(lk.src, []).append(lk.dst_var)
    placed: list[str] = []
    while len(placed) < len(names):

        def rank(n: str) -> tuple[int, int, int]:
            waiting = {p: ins for p, ins in producers[n].items() if p not in placed}
            through = any(_feeds_through(by_name[n].fmu, i) for ins in waiting.values() for i in ins)
            return len(waiting), int(through), names.index(n)

        placed.append(min((n for n in names if n not in placed), key=rank))
    return placed


# ----------------------------------------------------------------------------------------------- build


def build_single_fmu(
    ssp: Path,
    dest: Path,
    *,
    parameter_sets: Sequence = (),
    params: Mapping | Sequence[str] | None = None,
    step: float | None = None,
    algorithm: str = "jacobi",
    identifier: str | None = None,
    verify_time: float = VERIFY_TIME,
) -> SingleFmu:
    """Build ``dest/<identifier>.fmu``: the system of ``ssp`` as one FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    ssp : Path
        The system (a ``.ssp``, a folder or an ``.ssd``), e.g. ``models.ssp``.
    dest : Path
        Folder to write into (created if needed).
    parameter_sets, params
        Applied after the SSP's own bindings, as ``load_ssp`` takes them (``("scenario", NAME)`` for an
        ``.ssv`` inside the SSP; ``{"controller.law": 0}`` or ``["controller.law=0"]``).
    step : float, optional
        Internal step [s]; default the SSP's step annotation.
    algorithm : str
        ``jacobi`` or ``gauss-seidel`` (see the module docstring).
    identifier : str, optional
        modelIdentifier and file stem; default the SSD system's name in CamelCase (``closed_loop`` ->
        ``ClosedLoop``).
    verify_time : float
        Seconds simulated by the check against the orchestrator (0: no check).

    Raises
    ------
    SingleFmuError
        The system cannot be containerized, the toolbox failed, or the check found a difference.
    """
    if algorithm not in ALGORITHMS:
        raise SingleFmuError(f"unknown algorithm '{algorithm}' (choose {' or '.join(ALGORITHMS)})")
    dest = Path(dest)
    with load_ssp(ssp, parameter_sets=parameter_sets, params=params) as system:
        check_supported(system)
        step = _step_of(system, step)
        identifier = identifier or _camel(system.name)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", identifier):
            raise SingleFmuError(f"model identifier '{identifier}' is not a C identifier; give another name")
        order = embedding_order(system)
        dest.mkdir(parents=True, exist_ok=True)
        target = dest / f"{identifier}.fmu"
        with tempfile.TemporaryDirectory(prefix="single_fmu_") as tmp:
            built, names, outputs = _make_container(system, Path(tmp), identifier, order, step, algorithm)
            _finish(built, system, names, order, step, algorithm)
            shutil.move(str(built), target)
        try:
            validate_built_fmu(target)
        except BuildError as exc:
            raise SingleFmuError(str(exc)) from None
        deviation = _verify(system, target, order, step, algorithm, verify_time) if verify_time > 0 else 0.0
        n_params = len(system.parameters)
    return SingleFmu(target, identifier, step, algorithm, tuple(order), tuple(outputs), n_params, deviation)


def _camel(name: str) -> str:
    parts = [p for p in re.split(r"[^A-Za-z0-9]+", name) if p]
    text = "".join(p[:1].upper() + p[1:] for p in parts) or "System"
    return text if not text[0].isdigit() else "System" + text


def _step_of(system, step: float | None) -> float:
    step = step if step is not None else system.experiment.step
    if step is None or not step > 0.0:
        raise SingleFmuError(
            f"{system.label}: no step size; give --step, or an OSP FixedStepAlgorithm baseStepSize or OMSimulator "
            "FixedStepMaster stepSize annotation in the SSD"
        )
    return float(step)


def check_supported(system) -> None:
    """Refuse what the container cannot reproduce, naming the connection."""
    problems = []
    for lk in system.links:
        if lk.parameter:
            problems.append(f"{lk.describe()}: a parameter connection (applied at initialization only)")
        elif not lk.identity:
            problems.append(f"{lk.describe()}: a unit conversion or linear transformation (y = {lk.a} x + {lk.b})")
    if problems:
        raise SingleFmuError(
            f"{system.label}: the FMU container copies values unchanged, so it cannot build this system: "
            + "; ".join(problems)
            + "; convert in an FMU or with matching units"
        )


class _Collect(logging.Handler):
    """Keeps the toolbox's log records of one build (it logs through ``logging``, errors included)."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _make_container(system, stage: Path, identifier: str, order, step: float, algorithm: str):
    """Run the toolbox in ``stage``; return (FMU path, component -> embedded name, exposed names)."""
    from fmu_manipulation_toolbox.container import FMUContainer, FMUContainerError

    files: dict[str, str] = {}
    names: dict[str, str] = {}
    for comp in order:
        source = Path(system.component(comp).definition.path)
        files[comp] = source.name
        if not (stage / source.name).exists():
            stage_fmu(source, stage / source.name)
        # the first component of a file keeps its name; another instance of the same file gets its own
        names[comp] = source.name if source.name not in names.values() else f"{comp}-{source.name}"
    toolbox_log = logging.getLogger("fmu_manipulation_toolbox")
    collect, level, propagate = _Collect(), toolbox_log.level, toolbox_log.propagate
    toolbox_log.addHandler(collect)
    toolbox_log.setLevel(logging.INFO)
    toolbox_log.propagate = False  # its expected messages ("input not connected") are not ours to print
    try:
        box = FMUContainer(identifier, stage, fmi_version=2)
        for comp in order:
            box.get_fmu(files[comp], names[comp])
        for lk in system.links:
            box.add_link(names[lk.src], lk.src_var, names[lk.dst], lk.dst_var)
        outputs = []
        for comp in order:
            for var in system.component(comp).fmu.variables.values():
                if var.causality == "output" and var.type in ("Real", "Integer", "Boolean"):
                    box.add_output(names[comp], var.name, f"{comp}.{var.name}")
                    outputs.append(f"{comp}.{var.name}")
        for (comp, var), assignment in system.parameters.items():
            box.add_start_value(names[comp], var, _start_text(assignment.value))
        box.make_fmu(f"{identifier}.fmu", step_size=step, sequential=algorithm == "gauss-seidel")
    except FMUContainerError as exc:
        errors = [r.getMessage() for r in collect.records if r.levelno >= logging.ERROR]
        detail = f" (toolbox log: {'; '.join(errors[-3:])})" if errors else ""
        raise SingleFmuError(f"{system.label}: fmu-manipulation-toolbox refused the container: {exc}{detail}") from None
    finally:
        toolbox_log.removeHandler(collect)
        toolbox_log.setLevel(level)
        toolbox_log.propagate = propagate
    for r in collect.records:
        LOG.debug("fmu-manipulation-toolbox: %s", r.getMessage())
    return stage / f"{identifier}.fmu", names, outputs


def stage_fmu(source: Path, target: Path) -> bool:
    """Copy an FMU to embed; a pythonfmu FMU not yet self-loading gets :mod:`fmus.selfload`'s shim on the way.

    The container loads its FMUs with ``dlopen`` from a host that may have no Python at all: only self-loading
    embedded FMUs find a libpython there. Returns whether the copy was changed.
    """
    from fmus.selfload import is_self_loading, make_self_loading_entries

    with zipfile.ZipFile(source) as zin:
        entries = {i.filename: zin.read(i.filename) for i in zin.infolist() if not i.is_dir()}
    node = ET.fromstring(entries["modelDescription.xml"]).find("CoSimulation")
    identifier = node.get("modelIdentifier") if node is not None else None
    if identifier is None or "resources/slavemodule.txt" not in entries or is_self_loading(entries, identifier):
        shutil.copyfile(source, target)
        return False
    write_reproducible_zip(target, make_self_loading_entries(entries, identifier))
    return True


def _start_text(value) -> object:
    """A start value as the toolbox takes it: bool as is, numbers in their shortest exact decimal form."""
    if isinstance(value, bool | str):
        return value
    return repr(value)  # repr(float) round-trips exactly; the container parses it with strtod


# ------------------------------------------------------------------------------------ post-processing


def _finish(fmu: Path, system, names: Mapping[str, str], order, step: float, algorithm: str) -> None:
    """Rewrite the toolbox's archive: modelDescription completed, documentation added, reproducible bytes."""
    from fmu_manipulation_toolbox.version import __version__ as toolbox_version

    with zipfile.ZipFile(fmu) as zin:
        entries = {i.filename: zin.read(i.filename) for i in zin.infolist() if not i.is_dir()}
    root = ET.fromstring(entries.pop("modelDescription.xml"))
    embedded = _embedded_descriptions(entries)
    text = _description(system, order, step, algorithm)
    root.set("description", text)
    root.set("generationTool", TOOL.format(version=toolbox_version))
    for attr in ("generationDateAndTime", "author", "license", "copyright"):
        root.attrib.pop(attr, None)
    licenses = sorted({md.get("license") for md in embedded if md.get("license")})
    if licenses:
        root.set("license", ", ".join(licenses))
    _set_units(root, system, embedded)
    _set_experiment(root, system, step)
    entries["documentation/index.html"] = _documentation(system, names, order, step, algorithm, text).encode()
    ET.indent(root)
    root.set("guid", "")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name])
    digest.update(ET.tostring(root))
    root.set("guid", "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}")
    entries["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    write_reproducible_zip(fmu, entries)


def _embedded_descriptions(entries: Mapping[str, bytes]) -> list[ET.Element]:
    """The modelDescriptions of the embedded FMUs (``resources/<n>/modelDescription.xml``)."""
    out = []
    for name in sorted(entries):
        parts = name.split("/")
        if len(parts) == 3 and parts[0] == "resources" and parts[2] == "modelDescription.xml":
            out.append(ET.fromstring(entries[name]))
    return out


def _description(system, order, step: float, algorithm: str) -> str:
    sets = ", ".join(sorted({a.origin for a in system.parameters.values()})) or "none"
    how = (
        "Jacobi (every FMU reads the outputs of the previous communication point)"
        if algorithm == "jacobi"
        else "Gauss-Seidel in the order " + ", ".join(order)
    )
    return (
        f"{system.name}: {len(order)} FMUs ({', '.join(order)}) in one FMU container, fixed internal step "
        f"{step:g} s, {how}; initialized in the order {', '.join(order)}; {len(system.parameters)} parameters "
        f"applied (from {sets}); outputs named component.variable"
    )


def _set_units(root: ET.Element, system, embedded: Sequence[ET.Element]) -> None:
    """Give each exposed Real output its component's unit and copy the definitions of the units used."""
    units: dict[str, ET.Element] = {}
    for md in embedded:
        for unit in md.iterfind("UnitDefinitions/Unit"):
            units.setdefault(unit.get("name"), unit)
    used = set()
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        comp, _, var = (sv.get("name") or "").partition(".")
        if sv.get("causality") != "output" or not var:
            continue
        try:
            unit = system.component(comp).fmu.variables[var].unit
        except (KeyError, CosimError):
            continue  # a local of the container (named after the FMU file), not an exposed output
        real = sv.find("Real")
        if unit and real is not None:
            real.set("unit", unit)
            used.add(unit)
    known = [units[u] for u in sorted(used) if u in units]
    missing = sorted(u for u in used if u not in units)
    for u in missing:  # used by a variable but not defined by its FMU: define it without base units
        known.append(ET.Element("Unit", name=u))
    if known:
        node = ET.Element("UnitDefinitions")
        node.extend(known)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, node)


def _set_experiment(root: ET.Element, system, step: float) -> None:
    exp = root.find("DefaultExperiment")
    if exp is None:
        exp = ET.Element("DefaultExperiment")
        root.insert(list(root).index(root.find("ModelVariables")), exp)
    exp.attrib.clear()
    if system.experiment.start is not None:
        exp.set("startTime", repr(float(system.experiment.start)))
    if system.experiment.stop is not None:
        exp.set("stopTime", repr(float(system.experiment.stop)))
    exp.set("stepSize", repr(step))


def _documentation(system, names, order, step: float, algorithm: str, summary: str) -> str:
    rows = "\n".join(
        f"<tr><td>{html.escape(c)}.{html.escape(v)}</td><td>{html.escape(repr(a.value))}</td>"
        f"<td>{html.escape(a.origin)}</td></tr>"
        for (c, v), a in system.parameters.items()
    )
    fmus = "\n".join(f"<li>{html.escape(c)}: {html.escape(names[c])}</li>" for c in order)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(system.name)}</title></head><body>
<h1>{html.escape(system.name)}: the system as one FMU</h1>
<p>{html.escape(summary)}.</p>
<p>Internal step {step:g} s; algorithm {algorithm}; call fmi2DoStep with a multiple of the step. Every output of
every component is exposed as <code>component.variable</code>; unconnected inputs keep the values below or their
start values. Built by <code>cosim export --single-fmu</code> with fmu-manipulation-toolbox's FMUContainer.</p>
<h2>Embedded FMUs, in initialization{" and stepping" if algorithm == "gauss-seidel" else ""} order</h2>
<ol>
{fmus}
</ol>
<h2>Parameters applied before initialization</h2>
<table><tr><th>variable</th><th>value</th><th>from</th></tr>
{rows}
</table>
</body></html>
"""


# ------------------------------------------------------------------------------------------------ check


def reference_run(system, stop: float, step: float, algorithm: str, order: Sequence[str]) -> np.ndarray:
    """The orchestrator's run of ``system`` that the single FMU reproduces (``order`` matters for Gauss-Seidel)."""
    given = list(order) if algorithm == "gauss-seidel" else None
    opts = RunOptions(stop_time=stop, step=step, algorithm=algorithm, order=given)
    with Simulation(system, opts, reuse=False) as sim:
        return sim.run()


def simulate_single(fmu: Path, stop: float, step: float, start: float = 0.0) -> np.ndarray:
    """The single FMU run by fmpy with one communication point per internal step."""
    import fmpy

    n = round((stop - start) / step)
    return fmpy.simulate_fmu(
        str(fmu),
        start_time=start,
        stop_time=start + n * step,
        step_size=step,
        output_interval=step,
        validate=False,
        logger=lambda *_args: None,  # the container's banner lines; failures surface as exceptions
    )


def largest_deviation(reference: np.ndarray, result: np.ndarray) -> tuple[float, str]:
    """Largest ``|ref - res| / scale`` over the columns of ``reference``, and its column; scale = the column's
    range, else its largest magnitude, else 1 (a constant zero column)."""
    if len(reference) != len(result):
        return float("inf"), f"row count {len(result)} instead of {len(reference)}"
    worst, where = 0.0, ""
    for name in reference.dtype.names[1:]:
        if name not in result.dtype.names:
            return float("inf"), f"{name} missing"
        ref, res = np.asarray(reference[name], float), np.asarray(result[name], float)
        scale = float(np.ptp(ref)) or float(np.max(np.abs(ref))) or 1.0
        dev = float(np.max(np.abs(ref - res))) / scale
        if not dev <= worst:  # also catches NaN
            worst, where = dev if dev == dev else float("inf"), name
    return worst, where


def _verify(system, fmu: Path, order, step: float, algorithm: str, seconds: float) -> float:
    start = float(system.experiment.start or 0.0)
    stop = start + max(1, round(seconds / step)) * step
    reference = reference_run(system, stop, step, algorithm, order)
    worst, where = largest_deviation(reference, simulate_single(fmu, stop, step, start))
    if not worst <= VERIFY_RTOL:
        raise SingleFmuError(
            f"{fmu.name}: its first {stop - start:g} s differ from cosim run --algorithm {algorithm} by {worst:.3g} "
            f"of the scale of {where} (allowed {VERIFY_RTOL:g}): the container's one-pass initialization in the order "
            f"{', '.join(order)} does not reach the orchestrator's fixed point; report the system"
        )
    return worst
