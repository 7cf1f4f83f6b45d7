"""Per-run metrics of the attitude loop, from an orchestrator result (structured array, SI units).

Column names are those of ``models.ssp``: ``plant.phi``, ``command.phi_ref``, ``plant.D_theta``, ``eso.D_hat_theta``,
``plant.delta_oe_l`` ... The definitions (stated once, used by ``make run``, ``cosim reproduce`` and campaigns):

- settling time (``settling_<ch>``): from the command step at ``t_on`` until the angle enters and stays in the 2 %
  band of the commanded step around the new reference, judged on ``[t_on, t_off)`` (``inf`` if it is outside at
  ``t_off``). Only for channels with a step (not yaw in the paper's case). With the uncertainty switched on at
  ``t_uncertainty`` inside the pulse, a response that leaves the band then counts as unsettled until it is back;
- settling after the pulse (``settling_off_<ch>``): the same from the step back at ``t_off`` to the end of the run;
- steady-state error (``sse_<ch>``): the largest ``|angle - reference|`` over the last second before ``t_off``;
  ``err_end_<ch>``: ``|angle - reference|`` at the last sample before ``t_off`` (the error when the pulse ends);
- peak error after the uncertainty (``peak_err_unc_<ch>``): the largest ``|angle - reference|`` over
  ``[t_uncertainty, t_off)``; ``peak_err_unc`` is the largest of the three channels (the peak attitude error),
  reached at ``t_peak_err_unc``;
- peak yaw (``peak_yaw``): the largest ``|psi - psi_ref|`` over the whole run, at time ``t_peak_yaw``;
  ``peak_yaw_unc``: the same over ``[t_uncertainty, end]``;
- peak deflection / rate: over the six surfaces (rate by first differences of the recorded samples, a lower bound
  of the true peak rate);
- saturation time: time during which any surface is within 0.1 % of its deflection limit;
- ESO convergence (``eso_conv_<ch>``): the time after ``t_uncertainty`` from which ``|D_hat - D|`` stays within
  10 % of the range of D (over the window from 0.1 s before ``t_uncertainty`` to the end); ESO RMS error
  (``eso_rms_<ch>``): ``rms(D_hat - D)`` from 0.5 s after ``t_uncertainty`` to the end, divided by that range;
  ``eso_conv_hold_<ch>``: the convergence time judged only while the pulse is held, on ``[t_uncertainty, t_off)``
  (the step back at ``t_off`` moves D quickly and can take the estimate out of the band again).

A metric whose window holds no sample (a run stopped before ``t_off``, say) is ``nan``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import metrics

CHANNELS = ("phi", "theta", "psi")
SURFACES = ("delta_ie_l", "delta_ie_r", "delta_oe_l", "delta_oe_r", "delta_dr_l", "delta_dr_r")
NAN = float("nan")


@dataclass(frozen=True)
class Timing:
    """Times of the scenario (s): command on/off (Section 4: 2 and 8 s) and uncertainty onset (5 s).

    ``delta_max`` [rad] and ``rate_max`` [rad/s] are the surface limits of Table 2 (20 deg, 100 deg/s).
    """

    t_on: float = 2.0
    t_off: float = 8.0
    t_uncertainty: float = 5.0
    delta_max: float = math.radians(20.0)  # rad, Table 2
    eso_band: float = 0.10
    eso_settle: float = 0.5
    rate_max: float = math.radians(100.0)  # rad/s, Table 2


def timing_from_parameters(values: Mapping[tuple[str, str], object], channel: str = "theta") -> Timing:
    """The :class:`Timing` of a loaded system from its parameter values (``System.parameters``-like mapping).

    ``values`` maps ``(component, variable)`` to an object with ``.value`` (or to the value itself); the command
    times of ``channel``, ``plant.t_uncertainty`` and the plant's limits are read, defaults kept where absent.
    """
    default = Timing()

    def get(comp: str, var: str, fallback: float) -> float:
        v = values.get((comp, var), fallback)
        return float(getattr(v, "value", v))

    limits = [get("plant", f"delta_max_{s}", default.delta_max) for s in ("ie", "oe", "dr")]
    rates = [get("plant", f"rate_max_{s}", default.rate_max) for s in ("ie", "oe", "dr")]
    return Timing(
        t_on=get("command", f"{channel}_t_on", default.t_on),
        t_off=get("command", f"{channel}_t_off", default.t_off),
        t_uncertainty=get("plant", "t_uncertainty", default.t_uncertainty),
        delta_max=min(limits),
        rate_max=min(rates),
    )


def _col(data: np.ndarray, name: str) -> np.ndarray:
    if name not in data.dtype.names:
        raise KeyError(f"result has no column '{name}'; record it (cosim run --variables)")
    return data[name]


def _has(t: np.ndarray, t_start: float, t_end: float) -> bool:
    return bool(np.any((t >= t_start - 1e-12) & (t < t_end - 1e-12)))


def _max_error(t, y, r, t_start: float, t_end: float) -> float:
    return metrics.steady_state_error(t, y, r, t_start, t_end) if _has(t, t_start, t_end) else NAN


def _levels(t: np.ndarray, r: np.ndarray, timing: Timing) -> tuple[float, float]:
    """Reference before ``t_on`` and during the pulse (``r1 == r0`` when there is no step)."""
    before = r[t < timing.t_on - 1e-12]
    during = r[(t >= timing.t_on - 1e-12) & (t < timing.t_off - 1e-12)]
    r0 = float(before[-1]) if before.size else float(r[0])
    r1 = float(during[-1]) if during.size else r0
    return r0, r1


def _peak_attitude_error(data: np.ndarray, timing: Timing) -> tuple[float, float]:
    """Largest error of any channel over ``[t_uncertainty, t_off)`` [rad] and when it occurs [s]."""
    t = data["time"]
    w = (t >= timing.t_uncertainty - 1e-12) & (t < timing.t_off - 1e-12)
    if not w.any():
        return NAN, NAN
    err = np.max([np.abs(data[f"plant.{ch}"][w] - data[f"command.{ch}_ref"][w]) for ch in CHANNELS], axis=0)
    k = int(np.argmax(err))
    return float(err[k]), float(t[w][k])


def attitude_metrics(data: np.ndarray, timing: Timing = Timing()) -> dict[str, float]:
    """Settling times [s], steady-state and peak errors [rad] per channel; keys like ``settling_theta``."""
    t = data["time"]
    out: dict[str, float] = {}
    for ch in CHANNELS:
        y, r = _col(data, f"plant.{ch}"), _col(data, f"command.{ch}_ref")
        r0, r1 = _levels(t, r, timing)
        if abs(r1 - r0) > 0.0:
            on = _has(t, timing.t_on, timing.t_off)
            out[f"settling_{ch}"] = metrics.settling_time(t, y, r0, r1, timing.t_on, timing.t_off) if on else NAN
            off = _has(t, timing.t_off, math.inf)
            out[f"settling_off_{ch}"] = metrics.settling_time(t, y, r1, r0, timing.t_off, math.inf) if off else NAN
        out[f"sse_{ch}"] = _max_error(t, y, r, timing.t_off - 1.0, timing.t_off)
        held = t < timing.t_off - 1e-12
        reached = t[-1] >= timing.t_off - 1e-12
        out[f"err_end_{ch}"] = float(abs(y[held][-1] - r[held][-1])) if reached and held.any() else NAN
        out[f"peak_err_unc_{ch}"] = _max_error(t, y, r, timing.t_uncertainty, timing.t_off)
    out["peak_err_unc"], out["t_peak_err_unc"] = _peak_attitude_error(data, timing)
    yaw_err = np.abs(_col(data, "plant.psi") - _col(data, "command.psi_ref"))
    k = int(np.argmax(yaw_err))
    out["peak_yaw"] = float(yaw_err[k])
    out["t_peak_yaw"] = float(t[k])
    late = t >= timing.t_uncertainty - 1e-12
    out["peak_yaw_unc"] = float(np.max(yaw_err[late])) if late.any() else NAN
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
        if not np.any(t >= t_u - 1e-12):
            out[f"eso_conv_{ch}"] = out[f"eso_rms_{ch}"] = out[f"eso_conv_hold_{ch}"] = NAN
            continue
        scale = max(float(np.ptp(d[t >= t_u - 0.1])), 1e-12)
        out[f"eso_conv_{ch}"] = metrics.estimate_convergence(t, d, d_hat, t_u, timing.eso_band * scale)
        k = int(np.searchsorted(t, timing.t_off - 1e-12))
        held = k > 0 and t[k - 1] >= t_u - 1e-12
        out[f"eso_conv_hold_{ch}"] = (
            metrics.estimate_convergence(t[:k], d[:k], d_hat[:k], t_u, timing.eso_band * scale) if held else NAN
        )
        w = t >= t_u + timing.eso_settle
        out[f"eso_rms_{ch}"] = metrics.relative_rms_error(d[w], d_hat[w], scale) if w.any() else NAN
    return out


def run_metrics(data: np.ndarray, timing: Timing = Timing(), *, eso: bool = True) -> dict[str, float]:
    """Every metric of one closed-loop run (SI units); ``eso=False`` skips the observer metrics."""
    out = attitude_metrics(data, timing)
    out.update(surface_metrics(data, timing))
    if eso:
        out.update(eso_metrics(data, timing))
    return out


def metric_names(*, eso: bool = True) -> list[str]:
    """Every key :func:`run_metrics` may return (SI names; ``settling_*`` only for channels with a step)."""
    keys = [f"{m}_{ch}" for ch in CHANNELS for m in ("settling", "settling_off", "sse", "err_end", "peak_err_unc")]
    keys += ["peak_err_unc", "t_peak_err_unc", "peak_yaw", "t_peak_yaw", "peak_yaw_unc"]
    keys += ["peak_deflection", "peak_rate", "saturation_time"]
    if eso:
        keys += [f"{m}_{ch}" for ch in CHANNELS for m in ("eso_conv", "eso_rms", "eso_conv_hold")]
    return keys


ANGLE_KEYS = ("sse_", "err_end", "peak_err", "peak_yaw", "peak_deflection")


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
