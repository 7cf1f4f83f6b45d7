"""The robustness study's metrics plug-in (``studies.robustness_metrics:ROBUSTNESS``): the paper's metrics
(:mod:`studies.paper_metrics`) plus what the robustness report needs per run.

Added metrics (angles in degrees at this boundary, as the paper's plug-in):

- ``settling_5pct_<ch>`` [s]: the settling time of ``settling_<ch>`` (2 % band) in a 5 % band of the step;
- ``D_max_<ch>`` [rad/s2]: the largest ``|D|`` of the plant's lumped disturbance (eq. 16, ``plant.D_<ch>``) over
  the whole run; ``thm1_ratio_<ch>`` [-]: ``D_max_<ch> * error_scale / epsilon_<ch>``, the measured disturbance
  against the switching gain in the controller's error unit (Theorem 1's condition ``epsilon_i > |d_i|`` holds
  for the measured D when the ratio is below 1); ``thm1_ratio`` the largest of the three;
- ``thm2_ratio_<ch>``, ``thm2_ratio`` (runs with the observer): the same with the estimation error
  ``|D - D_hat|`` from 0.5 s after ``t_uncertainty`` to the end (Theorem 2's ``epsilon_i > |D_i - z3_i|``);
- ``surface_rate_rms_deg_s``: RMS over the six surfaces of the surface rate (first differences) over
  ``[t_uncertainty, end]``;
- ``eso_noise_<ch>`` [rad/s2] (with the observer): ``rms(D_hat - D)`` over the same window as ``thm2``.

The plant's ``D`` is ``F x2 + d`` (the lumped disturbance the observer estimates); Theorem 1's ``d`` is that minus
the nominal ``F x2`` that law (15) cancels, which the FMUs do not output: ``thm1_ratio`` judges ``|D|``, an
upper reading whenever ``F x2`` and ``d`` do not cancel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from campaigns.metrics import MetricsPlugin

from . import analysis, metrics
from .paper_metrics import NEEDS, paper_focus, paper_metrics, paper_names, timing_of

_TRUE = {"1", "true", "yes", "on"}
ESO_SETTLE = 0.5  # s after t_uncertainty before the estimation error is judged (analysis.Timing.eso_settle)
STEP_CHANNELS = ("phi", "theta")
VARIABLES = (
    *NEEDS,
    *(f"plant.D_{ch}" for ch in analysis.CHANNELS),
    *(f"eso.D_hat_{ch}" for ch in analysis.CHANNELS),
)


def _truthy(v: object) -> bool:
    return str(v).strip().lower() in _TRUE if isinstance(v, str) else bool(v)


def _param(params: Mapping[tuple[str, str], object], comp: str, var: str, fallback: float) -> float:
    v = params.get((comp, var), fallback)
    return float(v) if v is not None else fallback


def settling_bands(data: np.ndarray, timing: analysis.Timing, band: float) -> dict[str, float]:
    """``settling_<pct>pct_<ch>`` [s] for the stepped channels in a ``band`` (fraction of the step) band."""
    t = data["time"]
    out = {}
    for ch in STEP_CHANNELS:
        y, r = data[f"plant.{ch}"], data[f"command.{ch}_ref"]
        before = r[t < timing.t_on - 1e-12]
        during = r[(t >= timing.t_on - 1e-12) & (t < timing.t_off - 1e-12)]
        if not before.size or not during.size or abs(during[-1] - before[-1]) == 0.0:
            continue
        key = f"settling_{round(band * 100)}pct_{ch}"
        out[key] = metrics.settling_time(t, y, float(before[-1]), float(during[-1]), timing.t_on, timing.t_off, band)
    return out


def theorem_metrics(data: np.ndarray, params: Mapping[tuple[str, str], object], eso: bool) -> dict[str, float]:
    """``D_max_*``, ``thm1_ratio*`` and, with the observer, ``thm2_ratio*``, ``eso_noise_*`` (module docstring)."""
    t = data["time"]
    scale = _param(params, "controller", "error_scale", 180.0 / math.pi)
    t_u = timing_of(params).t_uncertainty
    late = t >= t_u + ESO_SETTLE - 1e-12
    out: dict[str, float] = {}
    for ch in analysis.CHANNELS:
        d = data[f"plant.D_{ch}"]
        eps = _param(params, "controller", f"epsilon_{ch}", 20.0)
        out[f"D_max_{ch}"] = float(np.max(np.abs(d)))
        out[f"thm1_ratio_{ch}"] = out[f"D_max_{ch}"] * scale / eps
        if eso:
            err = data[f"eso.D_hat_{ch}"] - d
            out[f"thm2_ratio_{ch}"] = float(np.max(np.abs(err[late]))) * scale / eps if late.any() else math.nan
            out[f"eso_noise_{ch}"] = float(np.sqrt(np.mean(err[late] ** 2))) if late.any() else math.nan
    out["thm1_ratio"] = max(out[f"thm1_ratio_{ch}"] for ch in analysis.CHANNELS)
    if eso:
        out["thm2_ratio"] = max(out[f"thm2_ratio_{ch}"] for ch in analysis.CHANNELS)
    return out


def surface_rate_rms(data: np.ndarray, t_start: float) -> float:
    """RMS [rad/s] over the six surfaces of their rate (first differences) on ``[t_start, end]``."""
    t = data["time"]
    w = t[1:] >= t_start - 1e-12
    if not w.any():
        return math.nan
    rates = [np.diff(data[f"plant.{s}"]) / np.diff(t) for s in analysis.SURFACES]
    return float(np.sqrt(np.mean(np.concatenate([r[w] for r in rates]) ** 2)))


def robustness_metrics(data: np.ndarray, params: Mapping[tuple[str, str], object]) -> dict[str, float]:
    """The paper's metrics of one run plus those of the module docstring."""
    out = paper_metrics(data, params)
    timing = timing_of(params)
    eso = _truthy(params.get(("controller", "use_eso"), True))
    out.update(settling_bands(data, timing, 0.05))
    out.update(theorem_metrics(data, params, eso))
    out["surface_rate_rms_deg_s"] = math.degrees(surface_rate_rms(data, timing.t_uncertainty))
    return out


def robustness_names(recorded: Sequence[str]) -> list[str]:
    """Every metric :func:`robustness_metrics` may return."""
    chs = analysis.CHANNELS
    extra = [f"settling_5pct_{ch}" for ch in STEP_CHANNELS]
    extra += [f"{m}_{ch}" for ch in chs for m in ("D_max", "thm1_ratio", "thm2_ratio", "eso_noise")]
    return [*paper_names(recorded), *extra, "thm1_ratio", "thm2_ratio", "surface_rate_rms_deg_s"]


ROBUSTNESS = MetricsPlugin(
    "robustness",
    robustness_metrics,
    required_variables=VARIABLES,
    focus=paper_focus,
    description="the paper's metrics plus settling bands, Theorem 1/2 ratios and noise (studies.robustness_metrics)",
    names=robustness_names,
)
PLUGIN_NAME = "studies.robustness_metrics:ROBUSTNESS"
