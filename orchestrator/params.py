"""Parameter values: collect them from every source, apply SSP precedence, check them against the FMUs.

Precedence, lowest first (a later source overrides an earlier one for the same variable):

1. the FMU's own start values (nothing is set);
2. SSD parameter bindings (``.ssv`` files and inline sets). SSP 1.0: among bindings of one element the later one in
   document order wins; bindings of a higher level (a system) win over those of a lower level (its sub-systems
   and components);
3. parameter sets given by the caller (``--parameter-set``/``--scenario``), in the order given;
4. single values given by the caller (``--param comp.var=value``/``params=``).

Names in SSD bindings that match no variable are ignored with a warning, as the standard says; names given by the
caller must match (a typo is an error). Values are type-checked and range-checked against the modelDescription.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from .errors import UsageError, did_you_mean
from .fmi import Variable
from .ssp import ParameterBinding, ParameterValue
from .units import Unit, UnitError, conversion

TEXT = "text"  # a value typed on the command line, parsed by the target variable's type
_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}
NAME_PATTERN = re.compile(r"[A-Za-z_][\w.\[\]]*")  # a flat variable name as typed in NAME=VALUE


@dataclass(frozen=True)
class Assignment:
    """A value to set in one FMU before initialization."""

    component: str
    variable: Variable
    value: object
    origin: str


@dataclass
class Layer:
    """Values of one precedence level; ``strict``: an unknown name is an error (else a warning)."""

    values: list[ParameterValue]
    units: dict[str, Unit]
    strict: bool


def split_assignment(
    text: str, option: str, *, example: str = "NAME=VALUE", allow_empty: bool = True
) -> tuple[str, str]:
    """``"NAME=VALUE"`` as typed after an option, split at the first ``=``: ``(name, value)``, both stripped.

    The one rule of every subcommand (``--param``, ``--input``, a campaign's ``--grid``, ...).

    Parameters
    ----------
    text : str
        What the user typed, e.g. ``"controller.sigma = 0.1"``.
    option : str
        The option, for the message (``"--param"``).
    example : str
        What was expected, for the message (``"COMPONENT.VARIABLE=VALUE"``).
    allow_empty : bool
        Accept an empty value (``"a.b="``: an empty String parameter). True for ``--param``/``--input``, whose
        value is typed by the target variable later; campaigns, whose value is a list of numbers, say False.

    Returns
    -------
    (str, str)
        The name, matching :data:`NAME_PATTERN` (a letter or ``_``, then letters, digits, ``_``, ``.``, ``[``,
        ``]``: ``controller.sigma``, ``x[1]``), and the value after the first ``=`` (which may hold ``=``).

    Raises
    ------
    UsageError
        ``"{option} '{text}': expected {example}"``, for a missing ``=``, a bad name or a refused empty value.
    """
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or NAME_PATTERN.fullmatch(name) is None or not (value or allow_empty):
        raise UsageError(f"{option} '{text}': expected {example}")
    return name, value


def parse_assignment(text: str) -> ParameterValue:
    """``"comp.var=value"`` (CLI ``--param``) as an untyped value; :class:`UsageError` when malformed."""
    name, value = split_assignment(text, "--param", example="COMPONENT.VARIABLE=VALUE")
    return ParameterValue(name, TEXT, value, None, "--param")


def python_values(params: Mapping[str, object] | None, origin: str = "params") -> list[ParameterValue]:
    """A ``{name: value}`` mapping from Python as :class:`ParameterValue` (str values are parsed like --param)."""
    out = []
    for name, value in (params or {}).items():
        if hasattr(value, "item") and not isinstance(value, str):
            value = value.item()  # numpy scalar
        if isinstance(value, ParameterValue):
            out.append(value)
        elif isinstance(value, bool):
            out.append(ParameterValue(name, "Boolean", value, None, origin))
        elif isinstance(value, int):
            out.append(ParameterValue(name, "Integer", value, None, origin))
        elif isinstance(value, float):
            out.append(ParameterValue(name, "Real", value, None, origin))
        else:
            out.append(ParameterValue(name, TEXT, str(value), None, origin))
    return out


def binding_layers(owners: Sequence[tuple[int, str, list[ParameterBinding]]]) -> list[Layer]:
    """SSD bindings in increasing precedence: deepest level first; within a level, document order."""
    order = sorted(range(len(owners)), key=lambda i: (-owners[i][0], i))
    layers = []
    for i in order:
        _, prefix, bindings = owners[i]
        for b in bindings:
            layers.append(Layer([m for v in b.values for m in _mapped(v, b, prefix)], b.units, strict=False))
    return layers


def _mapped(v: ParameterValue, b: ParameterBinding, owner_prefix: str) -> list[ParameterValue]:
    """Apply the binding's prefix and parameter mapping; the values under their flat names.

    SSP 1.0 (``ssm:ParameterMapping``): with a mapping, only the parameters that a ``MappingEntry`` names are
    applied, one entry per target (a source may feed several targets), each with its own transformation
    (linear: ``target = factor * source + offset``; Boolean/Integer/Enumeration value maps). Without a mapping,
    every parameter is applied under ``prefix + name``.
    """
    name = b.prefix + v.name
    if not b.mapping:
        return [ParameterValue(owner_prefix + name, v.type, v.value, v.unit, v.origin)]
    out = []
    for entry in b.mapping:
        if entry.source not in (name, v.name):
            continue
        value, type_, unit = v.value, v.type, v.unit
        if entry.linear is not None and v.type in ("Real", "Integer"):
            value, type_ = entry.linear[0] * float(value) + entry.linear[1], "Real"
            unit = None if entry.suppress_unit_conversion else v.unit
        elif entry.value_map is not None and value in entry.value_map:
            value = entry.value_map[value]
        out.append(ParameterValue(owner_prefix + entry.target, type_, value, unit, v.origin))
    return out


def _split(name: str, components: Mapping[str, Mapping[str, Variable]]) -> tuple[str, Variable] | None:
    """The (component, variable) a flat name designates; the longest component prefix that works wins."""
    best = None
    for comp, variables in components.items():
        if name.startswith(comp + ".") and name[len(comp) + 1 :] in variables:
            if best is None or len(comp) > len(best[0]):
                best = (comp, variables[name[len(comp) + 1 :]])
    return best


INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1  # fmi2Integer is a C int: a larger value would wrap


def coerce(value: ParameterValue, var: Variable, units: Mapping[str, Unit]) -> object:
    """The value converted to ``var``'s type (and unit); raises ValueError saying what is wrong.

    Integer and Enumeration values must fit FMI's 32-bit ``fmi2Integer`` (a larger one would wrap).
    """
    x = _coerce(value, var, units)
    if var.type in ("Integer", "Enumeration") and not INT32_MIN <= x <= INT32_MAX:
        raise ValueError(f"{x} is outside FMI's 32-bit Integer range [{INT32_MIN}, {INT32_MAX}]")
    return x


def _coerce(value: ParameterValue, var: Variable, units: Mapping[str, Unit]) -> object:
    t, v = value.type, value.value
    if t == TEXT:
        return _parse_text(str(v), var)
    if var.type == "Real":
        if t not in ("Real", "Integer"):
            raise ValueError(f"{t} value {v!r} for a Real variable")
        return _convert_unit(float(v), value.unit, var, units)
    if var.type == "Integer":
        if t != "Integer":
            raise ValueError(f"{t} value {v!r} for an Integer variable")
        return int(v)
    if var.type == "Boolean":
        if t != "Boolean":
            raise ValueError(f"{t} value {v!r} for a Boolean variable")
        return bool(v)
    if var.type == "Enumeration":
        if t == "Integer":
            return int(v)
        if t == "Enumeration":
            return _parse_text(str(v), var)
        raise ValueError(f"{t} value {v!r} for an Enumeration variable")
    if var.type == "String":
        if t != "String":
            raise ValueError(f"{t} value {v!r} for a String variable")
        return str(v)
    raise ValueError(f"variables of type {var.type} cannot be set")


def _parse_text(text: str, var: Variable) -> object:
    try:
        if var.type == "Real":
            return float(text)
        if var.type == "Integer":
            return int(text, 10)
        if var.type == "Boolean":
            if text.lower() in _TRUE | _FALSE:
                return text.lower() in _TRUE
            raise ValueError
        if var.type == "Enumeration":
            return var.items[text] if text in var.items else int(text, 10)
        return text
    except (ValueError, KeyError):
        choices = f" (one of {', '.join(var.items)})" if var.items else ""
        raise ValueError(f"'{text}' is not a valid {var.type} value{choices}") from None


def _convert_unit(x: float, unit: str | None, var: Variable, units: Mapping[str, Unit]) -> float:
    if not unit or not var.unit or unit == var.unit:
        return x
    u1, u2 = units.get(unit), units.get(var.unit)
    if u1 is None or u2 is None:
        missing = unit if u1 is None else var.unit
        raise ValueError(f"unit '{missing}' is not defined, cannot convert '{unit}' to '{var.unit}'")
    try:
        a, b = conversion(u1, u2)
    except UnitError as exc:
        raise ValueError(str(exc)) from None
    return a * x + b


def _range_problem(x, var: Variable) -> str | None:
    if var.type not in ("Real", "Integer", "Enumeration"):
        return None
    if isinstance(x, float) and math.isnan(x):
        return "is NaN"
    if var.min is not None and x < var.min:
        return f"is below the FMU's declared minimum {var.min:g}"
    if var.max is not None and x > var.max:
        return f"is above the FMU's declared maximum {var.max:g}"
    return None


def resolve(
    components: Mapping[str, Mapping[str, Variable]],
    system_inputs: Mapping[str, Sequence[tuple]],
    layers: Iterable[Layer],
    base_units: Mapping[str, Unit],
) -> tuple[dict[tuple[str, str], Assignment], list[str], list[str]]:
    """Apply ``layers`` in order; return ``(assignments, problems, warnings)``.

    ``components`` maps flat component names to their FMU variables; ``system_inputs`` maps a system connector
    nothing drives to the ``(component, variable, a, b)`` it feeds, so a value bound to it becomes their start.
    """
    out: dict[tuple[str, str], Assignment] = {}
    problems, warnings = [], []
    for layer in layers:
        units = {**base_units, **layer.units}
        for value in layer.values:
            targets = _targets(value, components, system_inputs)
            if not targets:
                settable = [f"{c}.{v}" for c, vs in components.items() for v, var in vs.items() if var.settable]
                hint = did_you_mean(value.name, [*settable, *system_inputs])
                msg = f"parameter '{value.name}' (from {value.origin}) matches no variable{hint}"
                (problems if layer.strict else warnings).append(msg + ("" if layer.strict else "; ignored"))
                continue
            for comp, var, a, b in targets:
                try:
                    x = coerce(value, var, units)
                    if (a, b) != (1.0, 0.0) and var.type == "Real":
                        x = a * x + b
                except ValueError as exc:
                    problems.append(f"parameter '{comp}.{var.name}' (from {value.origin}): {exc}")
                    continue
                why = (
                    None
                    if var.settable
                    else (
                        f"cannot be set (causality {var.causality}, variability "
                        f"{var.variability}, initial {var.initial})"
                    )
                )
                why = why or _range_problem(x, var)
                if why:
                    problems.append(f"parameter '{comp}.{var.name}' = {x!r} (from {value.origin}) {why}")
                    continue
                out[(comp, var.name)] = Assignment(comp, var, x, value.origin)
    return out, problems, warnings


def _targets(value: ParameterValue, components, system_inputs) -> list[tuple]:
    hit = _split(value.name, components)
    if hit is not None:
        return [(hit[0], hit[1], 1.0, 0.0)]
    if value.name in system_inputs:
        return [(c, components[c][v], a, b) for c, v, a, b in system_inputs[value.name] if v in components[c]]
    return []
