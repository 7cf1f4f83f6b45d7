"""Per-run metrics of the attitude loop, from an orchestrator result (structured array, SI units).

Column names are those of ``models.ssp``: ``plant.phi``, ``command.phi_ref``, ``plant.D_theta``, ``eso.D_hat_theta``,
``plant.delta_oe_l`` ... The definitions (stated once, used by ``make run``, ``cosim reproduce`` and campaigns):

- settling time: from the command step at ``t_on`` until the angle enters and stays in the 2 % band of the
  commanded step around the new reference, judged on ``[t_on, t_off)`` (``inf`` if it is outside at ``t_off``);
- steady-state error: the largest ``|angle - reference|`` over the last second before ``t_off``;
- peak error after the uncertainty: the largest ``|angle - reference|`` over ``[t_uncertainty, t_off)``;
- peak yaw: the largest ``|psi - psi_ref|`` over the whole run;
- peak deflection / rate: over the six surfaces (rate by first differences of the recorded samples);
- saturation time: time during which any surface is at its deflection limit;
- ESO convergence: the time after ``t_uncertainty`` from which ``|D_hat - D|`` stays within 10 % of the range of
  D (over the window from 0.1 s before ``t_uncertainty`` to the end); ESO RMS error: ``rms(D_hat - D)`` from
  0.5 s after ``t_uncertainty`` to the end, divided by that range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import metrics

CHANNELS = ("phi", "theta", "psi")
SURFACES = ("delta_ie_l", "delta_ie_r", "delta_oe_l", "delta_oe_r", "delta_dr_l", "delta_dr_r")


@dataclass(frozen=True)
class Timing:
    """Times of the scenario (s): command on/off (Section 4: 2 and 8 s) and uncertainty onset (5 s)."""

    t_on: float = 2.0
    t_off: float = 8.0
    t_uncertainty: float = 5.0
    delta_max: float = math.radians(20.0)  # rad, Table 2
    eso_band: float = 0.10
    eso_settle: float = 0.5


def _col(data: np.ndarray, name: str) -> np.ndarray:
    if name not in data.dtype.names:
        raise KeyError(f"result has no column '{name}'; record it (cosim run --variables)")
    return data[name]


def attitude_metrics(data: np.ndarray, timing: Timing = Timing()) -> dict[str, float]:
    """Settling time [s], steady-state error and peak errors [rad] per channel; keys like ``settling_theta``."""
    t = data["time"]
    out: dict[str, float] = {}
    for ch in CHANNELS:
        y, r = _col(data, f"plant.{ch}"), _col(data, f"command.{ch}_ref")
        before = r[t < timing.t_on - 1e-12]
        during = r[(t >= timing.t_on) & (t < timing.t_off)]
        r0 = float(before[-1]) if before.size else float(r[0])
        r1 = float(during[-1]) if during.size else r0
        if abs(r1 - r0) > 0.0:
            out[f"settling_{ch}"] = metrics.settling_time(t, y, r0, r1, timing.t_on, timing.t_off)
        out[f"sse_{ch}"] = metrics.steady_state_error(t, y, r, timing.t_off - 1.0, timing.t_off)
        out[f"peak_err_unc_{ch}"] = metrics.steady_state_error(t, y, r, timing.t_uncertainty, timing.t_off)
    out["peak_yaw"] = float(np.max(np.abs(_col(data, "plant.psi") - _col(data, "command.psi_ref"))))
    return out


def surface_metrics(data: np.ndarray, timing: Timing = Timing()) -> dict[str, float]:
    """Peak deflection [rad], peak rate [rad/s] and saturation time [s] over the six surfaces."""
    t = data["time"]
    deltas = [_col(data, f"plant.{s}") for s in SURFACES]
    at_limit = np.zeros(t.size - 1, dtype=bool)
    for d in deltas:
        at_limit |= np.abs(d[:-1]) >= timing.delta_max * (1.0 - 1e-3)
    return {
        "peak_deflection": max(metrics.peak_abs(t, d) for d in deltas),
        "peak_rate": max(metrics.peak_rate(t, d) for d in deltas),
        "saturation_time": float(np.sum(np.diff(t)[at_limit])),
    }


def eso_metrics(data: np.ndarray, timing: Timing = Timing()) -> dict[str, float]:
    """ESO convergence time [s] and relative RMS tracking error [-] of D per channel (see module docstring)."""
    t = data["time"]
    out: dict[str, float] = {}
    t_u = timing.t_uncertainty
    for ch in CHANNELS:
        d, d_hat = _col(data, f"plant.D_{ch}"), _col(data, f"eso.D_hat_{ch}")
        scale = float(np.ptp(d[t >= t_u - 0.1])) if np.any(t >= t_u - 0.1) else 0.0
        scale = max(scale, 1e-12)
        out[f"eso_conv_{ch}"] = metrics.estimate_convergence(t, d, d_hat, t_u, timing.eso_band * scale)
        w = t >= t_u + timing.eso_settle
        out[f"eso_rms_{ch}"] = metrics.relative_rms_error(d[w], d_hat[w], scale) if w.any() else float("nan")
    return out


def run_metrics(data: np.ndarray, timing: Timing = Timing(), *, eso: bool = True) -> dict[str, float]:
    """Every metric of one closed-loop run (SI units); ``eso=False`` skips the observer metrics."""
    out = attitude_metrics(data, timing)
    out.update(surface_metrics(data, timing))
    if eso:
        out.update(eso_metrics(data, timing))
    return out


ANGLE_KEYS = ("sse_", "peak_err", "peak_yaw", "peak_deflection")


def to_display(values: dict[str, float]) -> dict[str, float]:
    """Angles in degrees with a ``_deg`` suffix (rates ``_deg_s``), for tables and CSV read by people."""
    out = {}
    for k, v in values.items():
        if k.startswith(ANGLE_KEYS):
            out[f"{k}_deg"] = math.degrees(v)
        elif k == "peak_rate":
            out["peak_rate_deg_s"] = math.degrees(v)
        else:
            out[k] = v
    return out
