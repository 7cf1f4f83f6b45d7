"""The paper's campaign metrics as a :class:`campaigns.metrics.MetricsPlugin` (entry point ``cosim.metrics``
``paper``): :func:`studies.analysis.run_metrics` in display units, timed by each run's own command and onset.

``auto`` chooses it for an SSP with the aircraft's attitude, commands and surfaces (``models.ssp``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from campaigns.metrics import MetricsPlugin

from . import analysis

_TRUE = {"1", "true", "yes", "on"}

# Candidates of the scatter plot and comparison table, most telling first (see paper_focus).
FOCUS = ("peak_err_unc_deg", "peak_err_unc_theta_deg", "settling_theta", "peak_deflection_deg", "eso_rms_theta")
NEEDS = (
    *(f"plant.{ch}" for ch in analysis.CHANNELS),
    *(f"command.{ch}_ref" for ch in analysis.CHANNELS),
    *(f"plant.{s}" for s in analysis.SURFACES),
)


def timing_of(values: Mapping[tuple[str, str], object]) -> analysis.Timing:
    """The metrics' :class:`~studies.analysis.Timing` from the run's command times and uncertainty onset."""
    return analysis.timing_from_parameters(values)


def _truthy(v: object) -> bool:
    return str(v).strip().lower() in _TRUE if isinstance(v, str) else bool(v)


def paper_metrics(data: np.ndarray, params: Mapping[tuple[str, str], object]) -> dict[str, float]:
    """Every metric of :func:`studies.analysis.run_metrics` of one run, angles in degrees (``_deg``, ``_deg_s``).

    ``params``: ``(component, variable) -> value`` of the run; the ESO metrics only when ``controller.use_eso``
    is true (a run without the observer has no estimate to judge).
    """
    timing = timing_of(params)
    eso = _truthy(params.get(("controller", "use_eso"), True))
    return analysis.to_display(analysis.run_metrics(data, timing, eso=eso))


def paper_focus(names: Sequence[str]) -> list[str]:
    """The first three of :data:`FOCUS` present; the pitch peak error is dropped when the overall one is shown
    (the overall peak is the pitch one in the paper's pitch-pulse scenario)."""
    picked = [m for m in FOCUS if m in names][:3]
    if "peak_err_unc_deg" in picked and "peak_err_unc_theta_deg" in picked:
        picked.remove("peak_err_unc_theta_deg")
    return picked


def paper_names(recorded: Sequence[str]) -> list[str]:
    """Every metric :func:`paper_metrics` may return (display names), whatever the run records."""
    return list(analysis.to_display(dict.fromkeys(analysis.metric_names(eso=True), 0.0)))


_WORDS = (  # longest stems first: settling_off before settling
    ("settling_off", "settling time after the pulse", "s"),
    ("settling", "settling time from the step", "s"),
    ("sse", "steady-state error", None),
    ("err_end", "error at the end of the pulse", None),
    ("t_peak_err_unc", "time of the peak error", "s"),
    ("peak_err_unc", "peak error after the uncertainty", None),
    ("t_peak_yaw", "time of the peak yaw error", "s"),
    ("peak_yaw_unc", "peak yaw error after the uncertainty", None),
    ("peak_yaw", "peak yaw error", None),
    ("peak_deflection", "peak surface deflection", None),
    ("peak_rate", "peak surface rate", None),
    ("saturation_time", "time at a deflection limit", "s"),
    ("eso_conv_hold", "ESO convergence, pulse held", "s"),
    ("eso_conv", "ESO convergence", "s"),
    ("eso_rms", "ESO RMS error", "fraction of the range of D"),
)
_AXES = {"phi": "roll", "theta": "pitch", "psi": "yaw"}


def paper_describe(name: str) -> str:
    """A metric of :func:`paper_names` in words with its unit: ``settling_theta`` -> "settling time from the step,
    pitch [s]", ``peak_err_unc_deg`` -> "peak error after the uncertainty [deg]"."""
    stem, unit = name, None
    for suffix, u in (("_deg_s", "deg/s"), ("_deg", "deg")):
        if stem.endswith(suffix):
            stem, unit = stem[: -len(suffix)], u
    axis = next((a for ch, a in _AXES.items() if stem.endswith("_" + ch)), None)
    if axis is not None:
        stem = stem.rsplit("_", 1)[0]
    for key, words, u in _WORDS:
        if stem == key:
            return f"{words}{', ' + axis if axis else ''} [{unit or u or '-'}]"
    return name


PAPER = MetricsPlugin(
    "paper",
    paper_metrics,
    required_variables=None,  # every output, as campaigns recorded before plug-ins: same runs, same statuses
    needs=NEEDS,
    focus=paper_focus,
    description="the paper's attitude, surface and ESO metrics (studies.analysis.run_metrics)",
    names=paper_names,
    describe=paper_describe,
)
