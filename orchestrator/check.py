"""Cross-check the SSD against each FMU's modelDescription; every problem is collected, none stops the check.

Errors: a connector the FMU does not have, a connector whose type or kind does not match the FMU variable's
type or causality, a unit that contradicts the FMU's, a link between different types, a transformation on a
non-Real link. Warnings: FMU inputs that nothing drives (they keep their start value).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from .system import ComponentModel, Link

# SSP 1.0: for FMI 2.0 the causality of the variable must match the kind of the connector.
_KIND_CAUSALITY = {
    "input": "input",
    "output": "output",
    "parameter": "parameter",
    "calculatedParameter": "calculatedParameter",
}


def _suggest(name: str, candidates: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=3)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


def check_connectors(components: Sequence[ComponentModel]) -> list[str]:
    """Problems between each component's SSD connectors and its FMU's variables."""
    problems = []
    for comp in components:
        fmu = comp.fmu
        for conn in comp.connectors.values():
            where = f"component '{comp.name}', connector '{conn.name}'"
            var = fmu.variables.get(conn.name)
            if var is None:
                same_kind = [v.name for v in fmu.variables.values() if v.causality == _KIND_CAUSALITY.get(conn.kind)]
                problems.append(f"{where}: no variable '{conn.name}' in {fmu.label}{_suggest(conn.name, same_kind)}")
                continue
            if conn.kind == "inout":
                problems.append(f"{where}: kind 'inout' is only allowed on signal dictionary references")
            elif _KIND_CAUSALITY.get(conn.kind) != var.causality:
                problems.append(
                    f"{where}: kind '{conn.kind}' does not match the FMU variable's causality '{var.causality}'"
                )
            if conn.type is not None and conn.type != var.type:
                problems.append(f"{where}: type {conn.type} does not match the FMU variable's type {var.type}")
            if conn.unit and var.unit and conn.unit != var.unit:
                problems.append(f"{where}: unit '{conn.unit}' differs from the FMU variable's unit '{var.unit}'")
    return problems


def check_links(components: Sequence[ComponentModel], links: Sequence[Link]) -> list[str]:
    """Problems of resolved links: type mismatches, transformations on non-Real signals, String signals."""
    by_name = {c.name: c for c in components}
    problems = []
    for link in links:
        if link.src not in by_name or link.dst not in by_name:
            continue  # a component whose FMU did not load; reported already
        src = by_name[link.src].fmu.variables.get(link.src_var)
        dst = by_name[link.dst].fmu.variables.get(link.dst_var)
        if src is None or dst is None:
            continue  # already reported by check_connectors
        where = f"connection {link.describe()}"
        if src.type != dst.type:
            problems.append(f"{where}: type mismatch, {src.type} output to {dst.type} input")
        elif src.type == "String":
            problems.append(f"{where}: String connections are not supported")
        elif src.type != "Real" and not link.identity:
            problems.append(f"{where}: a linear transformation or unit conversion needs Real signals, not {src.type}")
    return problems


def unconnected_inputs(components: Sequence[ComponentModel], links: Sequence[Link]) -> tuple[list[str], list[str]]:
    """(warnings, notes) for FMU inputs that no link drives.

    An input the SSD declares as a connector but leaves unconnected is probably a wiring mistake: a warning. An
    input the SSD does not even declare was left out on purpose (e.g. an FMU with alternative input sets): a
    note, shown by ``cosim check`` and ``cosim info`` and with ``-v``, not on every run.
    """
    driven = {(lk.dst, lk.dst_var) for lk in links}
    warnings, notes = [], []
    for comp in components:
        for var in comp.fmu.variables.values():
            if var.causality == "input" and (comp.name, var.name) not in driven:
                declared = var.name in comp.connectors
                (warnings if declared else notes).append(
                    f"component '{comp.name}': input '{var.name}' is not connected"
                    + ("" if declared else " (not a connector of the SSD)")
                    + f"; it keeps its start value {var.start!r} unless a parameter sets it"
                )
    return warnings, notes


# fmpy findings that every stock pythonfmu FMU (and many exporters) produce and that `cosim run` accepts: the
# master never reads <InitialUnknowns>, so `cosim check` reports them as warnings, not errors
WARNING_FINDINGS = ("ModelStructure/InitialUnknowns",)


def validate_fmu_files(components: Sequence[ComponentModel], validation: str = "strict") -> tuple[list[str], list[str]]:
    """fmpy's full ``validate`` of every distinct FMU file (variable names, model structure, start values).

    Returns ``(problems, warnings)``: findings that ``cosim run`` accepts (:data:`WARNING_FINDINGS`; every
    finding with ``validation="warn"``) are warnings, so that ``cosim check`` never fails on what runs.
    """
    from fmpy.validation import validate_fmu

    problems, warnings, seen = [], [], set()
    for comp in components:
        path = comp.fmu.path
        if path in seen:
            continue
        seen.add(path)
        for p in validate_fmu(str(path)):
            text = f"component '{comp.name}' ({comp.fmu.label}): {p}"
            lenient = validation == "warn" or p.startswith(WARNING_FINDINGS)
            (warnings if lenient else problems).append(text)
    return problems, warnings
