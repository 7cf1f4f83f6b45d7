"""What a campaign varies and how: grids, distributions, variants, and the deterministic list of runs they give.

A :class:`CampaignSpec` is plain data (it is stored as ``spec.json`` in the campaign folder and compared on
``--resume``). :meth:`CampaignSpec.runs` turns it into :class:`RunSpec` objects, the same list on every call and
every machine: a sweep is the full factorial product of its grids (first grid slowest), a Monte Carlo draws
``samples`` points from ``numpy.random.default_rng(seed)`` (plain random or Latin hypercube) and maps them
through each parameter's inverse CDF. Every variant runs on the same samples; ``run_id = sample * n_variants +
variant_index``.

Parameter names are qualified ``component.variable``. A bare ``variable`` is accepted where exactly one component
has a variable of that name (:func:`resolve_spec`); values of variants and fixed parameters stay text and are
parsed by the orchestrator against the variable's type.
"""

from __future__ import annotations

import difflib
import itertools
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from orchestrator import split_assignment

from .errors import CampaignError
from .metrics import AUTO

SPEC_FORMAT = 1
KINDS = ("sweep", "montecarlo")
METHODS = ("random", "lhs")
DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class GridAxis:
    """One swept parameter and its values (in SI units, as the FMU variable)."""

    name: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", tuple(float(v) for v in self.values))


@dataclass(frozen=True)
class Distribution:
    """One sampled parameter: ``uniform`` on ``[a, b)`` or ``normal`` with mean ``a`` and standard deviation ``b``."""

    name: str
    kind: str
    a: float
    b: float

    def __post_init__(self) -> None:
        if self.kind not in DISTRIBUTIONS:
            raise CampaignError(f"distribution '{self.kind}' of {self.name} is not one of {', '.join(DISTRIBUTIONS)}")
        object.__setattr__(self, "a", float(self.a))
        object.__setattr__(self, "b", float(self.b))

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Map unit samples ``u`` in ``[0, 1)``, shape (n,), to this distribution (inverse CDF)."""
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        from scipy.special import ndtri

        # u = 0 has probability 2**-53 per draw; clip it so that ndtri stays finite (-37.5 sigma)
        return self.a + self.b * ndtri(np.clip(u, np.finfo(float).tiny, 1.0))


@dataclass(frozen=True)
class Variant:
    """A named set of fixed values (``controller.law=0``) crossed with every sample."""

    label: str
    params: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class RunSpec:
    """One co-simulation of a campaign.

    Attributes
    ----------
    run_id : int
        ``sample * n_variants + variant_index``; the table is sorted by it.
    sample, variant_index : int
    variant : str
        The variant's label.
    values : dict
        Sampled (or swept) parameter values, ``component.variable -> float or int``.
    variant_params : dict
        The variant's values as text (``"controller.law" -> "0"``).
    """

    run_id: int
    sample: int
    variant_index: int
    variant: str
    values: dict[str, float | int]
    variant_params: dict[str, str]

    def params(self, fixed: Mapping[str, str]) -> dict[str, object]:
        """Every value this run sets on top of the SSP (fixed, variant and sampled never share a name)."""
        return {**fixed, **self.variant_params, **self.values}


@dataclass(frozen=True)
class CampaignSpec:
    """A sweep or a Monte Carlo campaign over one SSP; see the module docstring.

    Attributes
    ----------
    kind : str
        ``"sweep"`` or ``"montecarlo"``.
    grid : tuple of GridAxis
        Sweep axes (full factorial, first axis slowest).
    distributions : tuple of Distribution
        Monte Carlo parameters.
    samples : int
        Monte Carlo sample count.
    seed : int
        Seed of ``numpy.random.default_rng``.
    method : str
        ``"random"`` or ``"lhs"`` (Latin hypercube: each parameter's range cut in ``samples`` equal-probability
        strata, one sample per stratum).
    variants : tuple of Variant
        Compared configurations (default: one, ``"default"``, changing nothing).
    params : tuple of (str, str)
        Values set in every run (``--param``), text.
    parameter_sets : tuple of str
        ``.ssv`` names applied when loading (``--parameter-set``; ``scenario:NAME`` for ``--scenario``).
    stop_time, step : float, optional
        Time grid [s]; ``None`` takes the SSP's DefaultExperiment and step annotation.
    types : tuple of (str, str)
        FMI type of every sampled parameter (Integer values are rounded).
    envelope_interval : float, optional
        Sampling interval [s] of the attitude kept per run for the envelope plot (``None``: none kept).
    ssp_sha256 : str
        Digest of the SSP file the campaign ran on (resume refuses another).
    metrics : str
        The metrics plug-in (:mod:`campaigns.metrics`); ``auto`` is replaced by the chosen one before the
        campaign starts, so ``spec.json`` names the plug-in its runs used.
    """

    kind: str
    grid: tuple[GridAxis, ...] = ()
    distributions: tuple[Distribution, ...] = ()
    samples: int = 0
    seed: int = 0
    method: str = "random"
    variants: tuple[Variant, ...] = (Variant("default"),)
    params: tuple[tuple[str, str], ...] = ()
    parameter_sets: tuple[str, ...] = ()
    stop_time: float | None = None
    step: float | None = None
    types: tuple[tuple[str, str], ...] = ()
    envelope_interval: float | None = 0.02
    ssp_sha256: str = ""
    metrics: str = AUTO
    format: int = field(default=SPEC_FORMAT)

    # -- derived

    @property
    def sampled_names(self) -> list[str]:
        """Names of the swept or sampled parameters, in the order given."""
        return [g.name for g in self.grid] if self.kind == "sweep" else [d.name for d in self.distributions]

    @property
    def variant_names(self) -> list[str]:
        """Names set by any variant, in order of first appearance."""
        return list(dict.fromkeys(n for v in self.variants for n, _ in v.params))

    @property
    def n_samples(self) -> int:
        return math.prod(len(g.values) for g in self.grid) if self.kind == "sweep" else self.samples

    @property
    def n_runs(self) -> int:
        return self.n_samples * len(self.variants)

    def sample_values(self) -> list[dict[str, float | int]]:
        """The design: one ``{name: value}`` per sample, deterministic for a given spec."""
        if self.kind == "sweep":
            points = itertools.product(*(g.values for g in self.grid))
            rows = [dict(zip(self.sampled_names, p, strict=True)) for p in points]
        else:
            u = unit_samples(self.samples, len(self.distributions), self.seed, self.method)
            cols = [d.transform(u[:, j]) for j, d in enumerate(self.distributions)]
            rows = [
                {d.name: float(c[i]) for d, c in zip(self.distributions, cols, strict=True)}
                for i in range(self.samples)
            ]
        types = dict(self.types)
        return [{k: _typed(v, types.get(k, "Real")) for k, v in row.items()} for row in rows]

    def runs(self) -> list[RunSpec]:
        """Every run of the campaign, sorted by ``run_id``."""
        nv = len(self.variants)
        out = []
        for s, values in enumerate(self.sample_values()):
            for j, v in enumerate(self.variants):
                out.append(RunSpec(s * nv + j, s, j, v.label, values, dict(v.params)))
        return out

    # -- storage

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str) -> CampaignSpec:
        d = json.loads(text)
        if d.get("format") != SPEC_FORMAT:
            raise CampaignError(f"campaign spec format {d.get('format')!r} is not {SPEC_FORMAT}")
        return cls(
            kind=d["kind"],
            grid=tuple(GridAxis(g["name"], tuple(g["values"])) for g in d["grid"]),
            distributions=tuple(Distribution(**x) for x in d["distributions"]),
            samples=d["samples"],
            seed=d["seed"],
            method=d["method"],
            variants=tuple(Variant(v["label"], tuple(map(tuple, v["params"]))) for v in d["variants"]),
            params=tuple(map(tuple, d["params"])),
            parameter_sets=tuple(d["parameter_sets"]),
            stop_time=d["stop_time"],
            step=d["step"],
            types=tuple(map(tuple, d["types"])),
            envelope_interval=d["envelope_interval"],
            ssp_sha256=d["ssp_sha256"],
            metrics=d.get("metrics", LEGACY_METRICS),
        )

    def differences(self, other: CampaignSpec) -> list[str]:
        """What differs, in the CLI's words (what ``--resume`` reports when it refuses)."""
        a, b = json.loads(self.to_json()), json.loads(other.to_json())
        return [_FIELD_WORDS.get(k, k) for k in sorted(a) if a[k] != b.get(k)]


_FIELD_WORDS = {
    "distributions": "--uniform/--normal",
    "grid": "--grid",
    "samples": "--samples",
    "method": "sampling method (--lhs)",
    "variants": "--variant",
    "params": "--param",
    "parameter_sets": "--parameter-set/--scenario",
    "stop_time": "--stop-time",
    "step": "--step",
    "envelope_interval": "--envelope-interval",
    "ssp_sha256": "SSP (its content changed)",
    "types": "parameter types (the SSP changed)",
    "metrics": "--metrics",
}
# spec.json files written before metrics plug-ins existed: their runs have the paper's metrics (the entry point's
# name here is data, not an import: campaigns never import studies)
LEGACY_METRICS = "paper"


def _typed(value: float, type_: str) -> float | int | bool:
    if type_ in ("Integer", "Enumeration"):
        return int(round(value))
    if type_ == "Boolean":
        return round(value) != 0
    return float(value)


def unit_samples(n: int, d: int, seed: int, method: str = "random") -> np.ndarray:
    """``n`` points in ``[0, 1)^d``, shape (n, d), from ``numpy.random.default_rng(seed)``.

    ``lhs``: column ``j`` is ``(perm_j + U) / n`` with a random permutation ``perm_j`` of ``0..n-1`` and ``U``
    uniform on ``[0, 1)``, so each of the ``n`` strata ``[i/n, (i+1)/n)`` holds exactly one point per column.
    """
    rng = np.random.default_rng(seed)
    if method == "random":
        return rng.random((n, d))
    if method == "lhs":
        u = np.empty((n, d))
        for j in range(d):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
        return u
    raise CampaignError(f"sampling method '{method}' is not one of {', '.join(METHODS)}")


# ------------------------------------------------------------------------------------------ parsing

_EXAMPLE = "NAME=VALUES, e.g. plant.k_I=-0.3,0.3"


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    """``NAME=VALUE`` with a non-empty value; the message of every option of a campaign names a grid example."""
    return split_assignment(text, option, example=_EXAMPLE, allow_empty=False)


def _float(text: str, option: str, whole: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{option} '{whole}': '{text}' is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{option} '{whole}': '{text}' is not a finite number")
    return x


def parse_grid(text: str) -> GridAxis:
    """``NAME=LO:HI:N`` (``N`` evenly spaced values, ends included) or ``NAME=V1,V2,...``."""
    name, spec = _split_assignment(text, "--grid")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ValueError(f"--grid '{text}': a range is LO:HI:N, e.g. plant.k_I=-0.3:0.3:7")
        lo, hi = (_float(p, "--grid", text) for p in parts[:2])
        try:
            n = int(parts[2])
        except ValueError:
            raise ValueError(f"--grid '{text}': N = '{parts[2]}' must be a whole number") from None
        if n < 1 or (n == 1 and lo != hi):
            raise ValueError(f"--grid '{text}': N = {n} must be >= 2 (or LO = HI with N = 1)")
        values = tuple(float(v) for v in np.linspace(lo, hi, n))
    else:
        values = tuple(_float(p.strip(), "--grid", text) for p in spec.split(","))
    if len(set(values)) != len(values):
        raise ValueError(f"--grid '{text}': values repeat")
    return GridAxis(name, values)


def parse_distribution(kind: str, text: str) -> Distribution:
    """``--uniform NAME=LO,HI`` (``LO < HI``) or ``--normal NAME=MEAN,STD`` (``STD > 0``)."""
    option = f"--{kind}"
    name, spec = _split_assignment(text, option)
    parts = spec.split(",")
    what = "LO,HI" if kind == "uniform" else "MEAN,STD"
    if len(parts) != 2:
        raise ValueError(f"{option} '{text}': expected NAME={what}")
    a, b = (_float(p.strip(), option, text) for p in parts)
    if kind == "uniform" and not a < b:
        raise ValueError(f"{option} '{text}': LO = {a:g} must be < HI = {b:g}")
    if kind == "normal" and not b > 0:
        raise ValueError(f"{option} '{text}': STD = {b:g} must be > 0")
    return Distribution(name, kind, a, b)


def parse_variant(text: str) -> Variant:
    """``[LABEL:]NAME=VALUE[,NAME=VALUE...]``; the label defaults to the text itself."""
    label, sep, body = text.partition(":")
    if not sep or "=" in label:
        label, body = text, text
    label = label.strip()
    params = [_split_assignment(item, "--variant") for item in body.split(",")]
    names = [n for n, _ in params]
    if not label or len(set(names)) != len(names):
        raise ValueError(f"--variant '{text}': expected [LABEL:]NAME=VALUE[,NAME=VALUE...], each name once")
    return Variant(label, tuple(params))


def parse_param(text: str) -> tuple[str, str]:
    """``NAME=VALUE`` (``--param``)."""
    return _split_assignment(text, "--param")


# -------------------------------------------------------------------------------------- resolution


def settable_names(system) -> dict[str, str]:
    """``component.variable -> FMI type`` of every variable a run may set (parameters and inputs)."""
    return {f"{c.name}.{v.name}": v.type for c in system.components for v in c.fmu.variables.values() if v.settable}


def qualify(name: str, known: Mapping[str, str]) -> str:
    """The qualified name; a bare variable name only where exactly one component has it."""
    if name in known:
        return name
    hits = sorted(q for q in known if q.rpartition(".")[2] == name)
    if len(hits) == 1:
        return hits[0]
    if hits:
        raise CampaignError(f"parameter '{name}' is ambiguous ({', '.join(hits)}): give component.variable")
    bare = name.rpartition(".")[2].lower()
    close = set(difflib.get_close_matches(bare, [q.rpartition(".")[2].lower() for q in known], 5, 0.7))
    near = sorted(q for q in known if bare in q.lower() or q.rpartition(".")[2].lower() in close)[:5]
    hint = f" (did you mean {', '.join(near)}?)" if near else " (cosim info SSP lists the parameters)"
    raise CampaignError(f"no settable variable '{name}' in the SSP{hint}")


def resolve_spec(spec: CampaignSpec, system) -> CampaignSpec:
    """Qualify every name against the loaded ``system``, record the sampled types, check for conflicts."""
    known = settable_names(system)
    grid = tuple(replace(g, name=qualify(g.name, known)) for g in spec.grid)
    dists = tuple(replace(d, name=qualify(d.name, known)) for d in spec.distributions)
    variants = tuple(Variant(v.label, tuple((qualify(n, known), x) for n, x in v.params)) for v in spec.variants)
    params = tuple((qualify(n, known), x) for n, x in spec.params)
    spec = replace(spec, grid=grid, distributions=dists, variants=variants, params=params)
    sampled = spec.sampled_names
    _check_unique(sampled, "sampled twice")
    _check_unique([n for n, _ in params], "given twice with --param")
    _check_unique([v.label for v in variants], "used by two variants (labels must differ)")
    owners = {n: "--param" for n, _ in params}
    for n in spec.variant_names:
        if n in owners:
            raise CampaignError(f"parameter '{n}' is set by both --param and --variant: choose one")
        owners[n] = "--variant"
    for n in sampled:
        if n in owners:
            raise CampaignError(f"parameter '{n}' is both sampled and set by {owners[n]}: choose one")
    bad = [n for n in sampled if known[n] not in ("Real", "Integer", "Enumeration", "Boolean")]
    if bad:
        raise CampaignError(f"cannot sample {', '.join(bad)} ({known[bad[0]]}); set it with --variant")
    return replace(spec, types=tuple((n, known[n]) for n in sampled))


def _check_unique(names: Iterable[str], what: str) -> None:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise CampaignError(f"parameter '{n}' is {what}")
        seen.add(n)


# ------------------------------------------------------------------------------------ requirements

_OPS = {
    "<=": lambda x, y: x <= y,
    ">=": lambda x, y: x >= y,
    "<": lambda x, y: x < y,
    ">": lambda x, y: x > y,
}


@dataclass(frozen=True)
class Requirement:
    """``metric OP value`` with OP one of ``<, <=, >, >=`` (``--require "settling_theta<3"``)."""

    metric: str
    op: str
    value: float

    @property
    def text(self) -> str:
        return f"{self.metric}{self.op}{self.value:g}"

    def met(self, x: float | None) -> bool:
        """Whether a value meets it; a missing or NaN value never does."""
        return x is not None and not math.isnan(x) and _OPS[self.op](x, self.value)


def parse_requirement(text: str) -> Requirement:
    m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*(<=|>=|<|>)\s*(\S+)\s*", text)
    if not m:
        raise ValueError(f"--require '{text}': expected METRIC<VALUE (or <=, >, >=), e.g. settling_theta<3")
    try:
        value = float(m.group(3))
    except ValueError:
        raise ValueError(f"--require '{text}': '{m.group(3)}' is not a number") from None
    return Requirement(m.group(1), m.group(2), value)


def format_value(x: object) -> str:
    """Table cell text: floats by ``repr`` (round-trips exactly), ints as ints, ``None`` empty."""
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(int(x))
    if isinstance(x, float):
        return float.__repr__(x)  # numpy 2 scalars repr as 'np.float64(...)'; their float repr is the digits
    return str(x)


def design_csv(spec: CampaignSpec) -> str:
    """The sample design as CSV text (``samples.csv``): ``sample`` then every sampled parameter."""
    names = spec.sampled_names
    lines = [",".join(["sample", *names])]
    for i, row in enumerate(spec.sample_values()):
        lines.append(",".join([str(i), *(format_value(row[n]) for n in names)]))
    return "\n".join(lines) + "\n"
