"""``load_ssp``: from a path to a validated :class:`~orchestrator.system.System`, all problems reported at once."""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from . import archive, check, params, ssp
from .errors import SspError, ValidationError, did_you_mean
from .fmi import FmuModel
from .fmi3 import open_fmu
from .system import System, flatten, resolve_links

LOG = logging.getLogger("orchestrator")


def _walk_components(sysdef: ssp.SystemDef, prefix: str = ""):
    for el in sysdef.elements:
        if isinstance(el, ssp.SystemDef):
            yield from _walk_components(el, prefix + el.name + ".")
        else:
            yield prefix + el.name, el


def _load_fmus(doc: ssp.SsdDocument, limits, problems: list[str], validation: str = "strict") -> dict[str, FmuModel]:
    """FmuModel per flat component name (one per distinct file and ``implementation``)."""
    by_path: dict[tuple[Path, str], FmuModel | None] = {}
    out = {}
    for name, comp in _walk_components(doc.system):
        if comp.path is None:
            continue
        key = (comp.path, comp.implementation)
        if key not in by_path:
            by_path[key] = None
            if not comp.path.is_file():
                problems.append(f"component '{name}': FMU '{comp.source}' not found in the SSP")
                continue
            try:
                by_path[key] = open_fmu(  # FmuModel or Fmi3Model, by the FMU's fmiVersion
                    comp.path, comp.source, limits, validation=validation, interface=comp.implementation
                )
            except SspError as exc:
                problems.append(f"component '{name}': {exc}")
        if by_path[key] is not None:
            out[name] = by_path[key]
    return out


def find_parameter_set(root: Path, name: str, *, inside_only: bool = False) -> Path:
    """An ``.ssv`` named by path, or by name inside the SSP (``NAME``, ``NAME.ssv``, ``resources/NAME.ssv``)."""
    p = Path(name)
    if not inside_only and p.is_file():
        return p
    stem = name if name.endswith(".ssv") else name + ".ssv"
    for cand in (root / stem, root / "resources" / stem):
        try:
            cand = ssp.resolve_uri(root, str(cand.relative_to(root)), name)
        except SspError:
            continue
        if cand.is_file():
            return cand
    available = sorted(str(q.relative_to(root)) for q in root.rglob("*.ssv"))
    where = "in the SSP" if inside_only else "on disk or in the SSP"
    hint = did_you_mean(Path(name).stem, [Path(a).stem for a in available])
    raise SspError(
        f"parameter set '{name}' not found {where}" + (hint or f" (the SSP has: {', '.join(available) or 'none'})")
    )


def parameter_layers(root: Path, parameter_sets: Iterable, param_values: Mapping | Sequence | None):
    """Caller-given layers: each parameter set (path, SSP name, or ('scenario', NAME)), then single values."""
    layers = []
    for item in parameter_sets:
        inside = isinstance(item, tuple) and item[0] == "scenario"
        ref = item[1] if inside else str(item)
        path = find_parameter_set(root, ref, inside_only=inside)
        label = str(path.relative_to(root)) if root in path.parents else str(path)
        values, units = ssp.read_ssv_file(path, label)
        layers.append(params.Layer(values, units, strict=True))
    if param_values:
        if isinstance(param_values, Mapping):
            values = params.python_values(param_values)
        else:
            values = [v if isinstance(v, ssp.ParameterValue) else params.parse_assignment(v) for v in param_values]
        layers.append(params.Layer(values, {}, strict=True))
    return layers


def load_ssp(
    path: str | Path,
    *,
    ssd: str | None = None,
    parameter_sets: Sequence = (),
    params: Mapping | Sequence[str] | None = None,
    limits: archive.ArchiveLimits = archive.DEFAULT_LIMITS,
    validate_fmus: bool = False,
    validation: str = "strict",
    allow_outside_sources: bool = False,
) -> System:
    """Load and validate an SSP.

    Parameters
    ----------
    path : str or Path
        A ``.ssp`` zip, a directory holding the SSD, or an ``.ssd`` file.
    ssd : str, optional
        SSD file name inside the SSP (default ``SystemStructure.ssd``).
    parameter_sets : sequence
        ``.ssv`` files applied after the SSD's bindings: paths, names of ``.ssv`` files inside the SSP
        (``"uncertain_plus"`` finds ``resources/uncertain_plus.ssv``) or ``("scenario", NAME)`` (inside only).
    params : mapping or sequence of str, optional
        Single values applied last: ``{"comp.var": value}`` or ``["comp.var=value", ...]``.
    limits : ArchiveLimits
        Zip-bomb limits for the SSP and every FMU.
    validate_fmus : bool
        Also run fmpy's full FMU validation (``cosim check``).
    validation : str
        ``"strict"`` (default): an FMU whose modelDescription fmpy rejects is an error; ``"warn"``: its problems
        are warnings and it is read as fmpy's ``validate=False`` does.
    allow_outside_sources : bool
        For an unpacked SSP folder (or an ``.ssd`` file): FMU sources may leave the folder (``../x.fmu``), each
        with a warning. Zipped SSPs always refuse them.

    Raises
    ------
    SspError
        The file cannot be read (not a zip, broken XML, unsafe archive, ...).
    ValidationError
        The system is inconsistent; lists every problem.
    """
    workspace = archive.Workspace()
    try:
        how = _How(validate_fmus, validation, allow_outside_sources)
        return _load(Path(path), workspace, ssd, parameter_sets, params, limits, how)
    except BaseException:
        workspace.close()
        raise


@dataclass(frozen=True)
class _How:
    """How strictly to load (the keyword options of :func:`load_ssp`)."""

    validate_fmus: bool = False
    validation: str = "strict"
    allow_outside: bool = False


def _unique(items: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(items))


def _load(path, workspace, ssd_name, parameter_sets, param_values, limits, how: _How) -> System:
    root, ssd_file, label = ssp.open_package(path, workspace, ssd_name, limits)
    zipped = not (path.is_dir() or path.suffix.lower() == ".ssd")
    if how.allow_outside and zipped:
        raise SspError(f"{path}: --allow-outside-sources applies to unpacked SSP folders only, not to zip archives")
    doc = ssp.read_ssd(root, ssd_file, label, allow_outside=how.allow_outside)
    problems: list[str] = []
    fmus = _load_fmus(doc, limits, problems, how.validation)
    if not problems and not fmus:
        problems.append("the system has no FMU component: nothing to simulate")
    all_fmus_loaded = not problems
    flat = flatten(doc, fmus)
    links, system_inputs = resolve_links(flat, doc.units)
    problems += flat.problems
    problems += check.check_connectors(flat.components)
    problems += check.check_links(flat.components, links)
    warnings, notes = check.unconnected_inputs(flat.components, links)
    if how.validate_fmus:
        v_problems, v_warnings = check.validate_fmu_files(flat.components, how.validation)
        problems += v_problems
        warnings += v_warnings
    base_units = {name: u for f in fmus.values() for name, u in f.units.items()}
    base_units.update(doc.units)
    layers = params.binding_layers(flat.binding_owners)
    try:
        extra = parameter_layers(root, parameter_sets, param_values)
    except ValidationError as exc:
        problems += [f"{exc.context}: {p}" for p in exc.problems]
        extra = []
    except SspError as exc:
        problems.append(str(exc))
        extra = []
    layers += extra
    assignments = {}
    if all_fmus_loaded:
        variables = {c.name: c.fmu.variables for c in flat.components}
        assignments, p_problems, p_warnings = params.resolve(variables, system_inputs, layers, base_units)
        problems += p_problems
        warnings += p_warnings
    if problems:
        raise ValidationError(_unique(problems), label)
    warnings, notes = _unique(doc.warnings + warnings), _unique(notes)
    for w in warnings:
        LOG.warning("%s", w)
    for n in notes:
        LOG.info("%s", n)
    # modelDescription problems accepted by validation="warn" were logged when the FMU was read
    logged = _unique(w for f in {id(m): m for m in fmus.values()}.values() for w in f.warnings)
    return System(
        name=doc.system.name,
        label=label,
        path=path,
        document=doc,
        components=flat.components,
        links=links,
        system_inputs=system_inputs,
        layers=layers,
        parameters=assignments,
        warnings=_unique(logged + warnings + notes),
        workspace=workspace,
        units=base_units,
        notes=notes,
    )
