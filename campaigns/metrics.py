"""Metrics plug-ins: what a campaign computes from each run's result, and where the plug-ins come from.

A plug-in is a :class:`MetricsPlugin`. The worker records ``required_variables`` (``None``: every output), calls
``compute(data, params)`` after each run and stores the returned floats as the run's metrics (the table's metric
columns, the summary's statistics). A plug-in is named in three ways (:func:`load_plugin`):

- ``generic``: built in (:data:`GENERIC`), per recorded output its final value, minimum, maximum and RMS, so a
  campaign works on any SSP;
- the name of an entry point of the group ``cosim.metrics`` (:data:`ENTRY_POINTS`), e.g. the paper's
  ``paper = "studies.paper_metrics:PAPER"``;
- ``module:attribute``, a plug-in object importable from wherever the workers run.

``auto`` (the default, :func:`choose_plugin`) picks, once per campaign, the first installed entry-point plug-in
(by name) whose ``needs`` are all outputs of the SSP, else ``generic``: on ``models.ssp`` that is the paper's
plug-in, as before plug-ins existed. The chosen name is stored in the campaign's ``spec.json``, so a resumed
campaign computes the same metrics.
"""

from __future__ import annotations

import fnmatch
import importlib
import re
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

import numpy as np

from orchestrator import did_you_mean

from .errors import CampaignError

ENTRY_POINTS = "cosim.metrics"
AUTO = "auto"

Params = Mapping[tuple[str, str], object]


@dataclass(frozen=True)
class MetricsPlugin:
    """A set of per-run metrics.

    Attributes
    ----------
    name : str
        Short name, shown in messages.
    compute : callable
        ``compute(data, params) -> dict[str, float]``. ``data``: the run's result, a structured array of shape
        (n,) with a ``time`` column [s] and one column per recorded variable (``component.variable``, SI units);
        ``params``: ``(component, variable) -> value`` of the run (the SSP's values overlaid with the run's own).
        Metric names must match ``[A-Za-z_]\\w*`` to be usable in ``--require``. Raising KeyError, ValueError or
        ArithmeticError marks the run ``failed`` with the message.
    required_variables : tuple of str, optional
        Variables to record (names or glob patterns, as ``cosim run --variables``); ``None``: every output.
    needs : tuple of str
        Outputs an SSP must have for ``auto`` to choose this plug-in (empty: never chosen by ``auto``).
    focus : tuple of str or callable
        Metrics shown by default in the scatter plot and the comparison table: the first three of these that a
        campaign has, or ``focus(names) -> names`` for a rule of its own.
    description : str
    names : callable, optional
        ``names(recorded) -> names``: every metric ``compute`` may return for a run that records the variables
        ``recorded`` (``component.variable``). Lets a campaign check ``--require``, ``--worst-by`` and
        ``--plot-metric`` before its first run; ``None``: not checked.
    describe : callable, optional
        ``describe(name) -> str``: the metric in words with its unit, for figure labels ("settling time,
        pitch [s]"); ``None``: the name, with the unit its ``_deg``/``_deg_s`` suffix says.
    """

    name: str
    compute: Callable[[np.ndarray, Params], Mapping[str, float]]
    required_variables: tuple[str, ...] | None = None
    needs: tuple[str, ...] = ()
    focus: tuple[str, ...] | Callable[[Sequence[str]], Sequence[str]] = ()
    description: str = ""
    names: Callable[[Sequence[str]], Sequence[str]] | None = None
    describe: Callable[[str], str] | None = None

    def default_focus(self, names: Sequence[str]) -> list[str]:
        """The focus metrics among ``names`` (the metrics a campaign computed, in table order)."""
        if callable(self.focus):
            return [m for m in self.focus(names) if m in names]
        return [m for m in self.focus if m in names][:3]

    def applies_to(self, outputs: Collection[str]) -> bool:
        """Whether ``auto`` may choose it for an SSP with these outputs (``component.variable``)."""
        return bool(self.needs) and all(n in outputs for n in self.needs)


# ----------------------------------------------------------------------------------------- generic


def metric_stem(variable: str) -> str:
    """``gain.y`` -> ``gain_y``: a recorded variable's name as the start of a metric name (``--require`` syntax)."""
    return re.sub(r"\W", "_", variable)


def generic_metrics(data: np.ndarray, params: Params) -> dict[str, float]:
    """Per recorded variable ``v`` (every column but ``time``): ``v_final``, ``v_min``, ``v_max``, ``v_rms``.

    ``v_rms`` is ``sqrt(mean(y**2))`` over the recorded samples (the grid, start time included); units those of
    the variable. ``params`` is not used.
    """
    if len(data) == 0:
        raise ValueError("the run recorded no samples")
    out: dict[str, float] = {}
    for name in data.dtype.names or ():
        if name == "time":
            continue
        y = np.asarray(data[name], dtype=float)
        stem = metric_stem(name)
        out[f"{stem}_final"] = float(y[-1])
        out[f"{stem}_min"] = float(y.min())
        out[f"{stem}_max"] = float(y.max())
        out[f"{stem}_rms"] = float(np.sqrt(np.mean(y * y)))
    return out


def generic_names(recorded: Sequence[str]) -> list[str]:
    """The names :func:`generic_metrics` returns for a run recording ``recorded``."""
    return [f"{metric_stem(v)}_{k}" for v in recorded for k in ("final", "min", "max", "rms")]


_GENERIC_WORDS = {"final": "final value", "min": "minimum", "max": "maximum", "rms": "RMS"}


def generic_describe(name: str) -> str:
    """``gain_y_max`` -> "maximum of gain_y" (units: those of the variable, which the campaign does not know)."""
    stem, _, kind = name.rpartition("_")
    return f"{_GENERIC_WORDS[kind]} of {stem}" if kind in _GENERIC_WORDS and stem else name


GENERIC = MetricsPlugin(
    "generic",
    generic_metrics,
    description="per recorded output: final value, minimum, maximum, RMS",
    names=generic_names,
    describe=generic_describe,
)
BUILT_IN = {"generic": GENERIC}


# ---------------------------------------------------------------------------------------- registry


def installed() -> dict[str, EntryPoint]:
    """The ``cosim.metrics`` entry points by name."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINTS)}


def known_names() -> list[str]:
    """What ``--metrics`` accepts by name (besides ``module:attribute``)."""
    return [AUTO, *sorted({*BUILT_IN, *installed()})]


def _unknown(name: str) -> CampaignError:
    return CampaignError(
        f"unknown metrics plug-in '{name}' (known: {', '.join(known_names())}; or give module:attribute)"
    )


def load_plugin(name: str) -> MetricsPlugin:
    """The plug-in called ``name``: built in, an entry point, or ``module:attribute`` (see the module docstring).

    Raises
    ------
    CampaignError
        Unknown name, a module or attribute that does not import, or an object that is not a MetricsPlugin.
    """
    if name in BUILT_IN:
        return BUILT_IN[name]
    eps = installed()
    try:
        if name in eps:
            obj = eps[name].load()
        elif re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*", name):
            module, _, attr = name.partition(":")
            obj = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        else:
            raise _unknown(name)
    except (ImportError, AttributeError) as exc:
        raise CampaignError(f"metrics plug-in '{name}' cannot be loaded: {exc}") from None
    if not isinstance(obj, MetricsPlugin):
        kind = type(obj).__name__
        raise CampaignError(f"metrics plug-in '{name}' is a {kind}, not a campaigns.metrics.MetricsPlugin")
    return obj


def check_name(name: str) -> str:
    """``name`` if it names a plug-in (or is ``auto``); the CLI's ``--metrics`` type (a CampaignError is exit 2)."""
    if name != AUTO:
        load_plugin(name)
    return name


def choose_plugin(name: str, outputs: Collection[str]) -> str:
    """The plug-in name a campaign uses: ``name`` itself, or for ``auto`` the first entry point (by name) whose
    plug-in applies to an SSP with ``outputs``, else ``generic``."""
    if name != AUTO:
        load_plugin(name)
        return name
    for ep_name in sorted(installed()):
        if load_plugin(ep_name).applies_to(outputs):
            return ep_name
    return "generic"


class UnknownMetric(CampaignError):
    """A metric name (``--require``, ``--worst-by``, ``--plot-metric``) the campaign's plug-in never computes: a
    usage error, raised before the first run (the CLI exits 2)."""


def check_metric_names(plugin: MetricsPlugin, outputs: Sequence[str], used: Sequence[tuple[str, str]]) -> None:
    """Raise :class:`UnknownMetric` when a name of ``used`` (``(option, metric)`` pairs) is not among the metrics
    ``plugin`` computes for an SSP with ``outputs`` (``component.variable``, the variables a run records when
    the plug-in asks for every output). A plug-in without ``names`` is not checked."""
    if plugin.names is None or not used:
        return
    recorded = outputs if plugin.required_variables is None else _matching(outputs, plugin.required_variables)
    known = list(dict.fromkeys(plugin.names(recorded)))
    for option, name in used:
        if name not in known:
            raise UnknownMetric(
                f"{option}: the '{plugin.name}' metrics have no '{name}'{did_you_mean(name, known)}; "
                f"they are: {', '.join(known)}"
            )


def _matching(outputs: Sequence[str], patterns: Sequence[str]) -> list[str]:
    return [o for o in outputs if any(fnmatch.fnmatchcase(o, p) for p in patterns)]
