"""The paper's metrics for any results file: each metric judged only on the data it needs, or "n/a" and why.

:func:`studies.analysis.run_metrics` needs every column of ``models.ssp``'s closed loop and gives ``nan`` for a
window without samples. Here each family of metrics is computed when its columns are there, and each metric is
kept only when the run covers the window its definition judges (``studies.analysis``'s docstring):

========================  ===========================================================================
metric                    needs the run to reach
========================  ===========================================================================
``settling_<ch>``         ``t_off``: the band is judged on ``[t_on, t_off)``
``settling_off_<ch>``     ``t_off + (t_off - t_on)``: after the step back, as long a window as the pulse
``sse_*``, ``err_end_*``  ``t_off`` (the last second of the pulse)
``peak_err_unc*``         ``t_off`` (the whole of ``[t_uncertainty, t_off)``)
``peak_yaw_unc``          past ``t_uncertainty``
``eso_conv*``, ``eso_rms*``  ``t_off`` (``eso_conv_hold``) or ``t_uncertainty + eso_settle`` (the others)
========================  ===========================================================================

A user's own controller in the loop of ``models.ssp`` (``cosim replace``) records the same plant and command
columns, so ``cosim metrics`` gives it the table ``cosim scenario`` gives ours.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import analysis

NAN = float("nan")


@dataclass(frozen=True)
class Judged:
    """One metric: its value in SI units (``nan`` when not judged) and, when not judged, ``reason``."""

    value: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


def _missing(data: np.ndarray, columns: Sequence[str]) -> str:
    names = data.dtype.names or ()
    absent = [c for c in columns if c not in names]
    return f"no column {', '.join(absent[:3])}{' ...' if len(absent) > 3 else ''} in the results" if absent else ""


def _needs(t_end: float, t_needed: float, what: str) -> str:
    if t_end >= t_needed - 1e-9:
        return ""
    return f"{what}: needs the run to reach {t_needed:g} s; it ends at {t_end:g} s"


def _coverage(key: str, t_end: float, timing: analysis.Timing) -> str:
    """Why ``key`` cannot be judged on a run ending at ``t_end`` ('' if it can)."""
    on, off, unc = timing.t_on, timing.t_off, timing.t_uncertainty
    if key.startswith("settling_off_"):
        return _needs(t_end, off + (off - on), f"judged over {off - on:g} s after the step back at {off:g} s")
    if key.startswith("settling_"):
        return _needs(t_end, off, f"judged on [{on:g}, {off:g}) s")
    if key.startswith(("sse_", "err_end_", "peak_err_unc", "t_peak_err_unc", "eso_conv_hold_")):
        return _needs(t_end, off, f"judged up to the step back at {off:g} s")
    if key.startswith(("eso_conv_", "eso_rms_")):
        return _needs(t_end, unc + timing.eso_settle, f"judged from {unc:g} s + {timing.eso_settle:g} s")
    if key == "peak_yaw_unc":
        return _needs(t_end, unc + 1e-6, f"judged after the uncertainty at {unc:g} s")
    return ""


def _family(data, columns, compute, keys, timing) -> dict[str, Judged]:
    why = _missing(data, columns)
    if why:
        return {k: Judged(NAN, why) for k in keys}
    t_end = float(data["time"][-1])
    out = {}
    for k, v in compute(data, timing).items():
        reason = _coverage(k, t_end, timing)
        out[k] = Judged(NAN if reason else v, reason or ("" if math.isfinite(v) or math.isinf(v) else "no sample"))
    return out


ATTITUDE = (*(f"plant.{ch}" for ch in analysis.CHANNELS), *(f"command.{ch}_ref" for ch in analysis.CHANNELS))
SURFACES = tuple(f"plant.{s}" for s in analysis.SURFACES)
ESO = (*(f"plant.D_{ch}" for ch in analysis.CHANNELS), *(f"eso.D_hat_{ch}" for ch in analysis.CHANNELS))


PAPER_TIMING = analysis.Timing()  # Section 4: the pulse from 2 s to 8 s, the uncertainty from 5 s


def judge_metrics(data: np.ndarray, timing: analysis.Timing = PAPER_TIMING, *, eso: bool = True) -> dict[str, Judged]:
    """Every metric of :func:`studies.analysis.run_metrics` (SI keys), each judged or "n/a" with its reason.

    ``data``: a results array (``time`` [s] and ``component.variable`` columns in SI units, shape (n,));
    ``eso=False`` leaves the observer metrics out (a run without the observer in the law).
    """
    if data.size == 0:
        return {k: Judged(NAN, "the results hold no row") for k in analysis.metric_names(eso=eso)}
    keys = analysis.metric_names(eso=False)
    out = _family(data, ATTITUDE, analysis.attitude_metrics, [k for k in keys if not _surface(k)], timing)
    # a channel without a step has no settling time (run_metrics leaves it out, so does the table); a run that
    # ends before the step cannot tell which channels step
    t_end = float(data["time"][-1])
    if t_end < timing.t_on and not _missing(data, ATTITUDE):
        for k in (f"{m}_{ch}" for ch in analysis.CHANNELS for m in ("settling", "settling_off")):
            out[k] = Judged(NAN, _coverage(k, t_end, timing))
    out.update(_family(data, SURFACES, analysis.surface_metrics, [k for k in keys if _surface(k)], timing))
    if eso:
        eso_keys = [k for k in analysis.metric_names(eso=True) if k.startswith("eso_")]
        out.update(_family(data, ESO, analysis.eso_metrics, eso_keys, timing))
    return out


def _surface(key: str) -> bool:
    return key in ("peak_deflection", "peak_rate", "saturation_time")


def values(judged: dict[str, Judged]) -> dict[str, float]:
    """The values alone (``nan`` for those not judged), as :func:`studies.analysis.run_metrics` returns them."""
    return {k: j.value for k, j in judged.items()}
