"""Response metrics computed from recorded time series (plain numpy, no FMI).

All functions take a strictly increasing time vector ``t`` (s), shape (N,), and signals of the same shape, in SI
units; they return floats in the same units (``nan`` where a quantity does not exist, e.g. a response that never
settles has settling time ``inf``).
"""

from __future__ import annotations

import numpy as np


def _window(t: np.ndarray, t_start: float, t_end: float) -> np.ndarray:
    return (t >= t_start - 1e-12) & (t < t_end - 1e-12)


def settling_time(
    t: np.ndarray, y: np.ndarray, y_initial: float, y_final: float, t_step: float, t_end: float, band: float = 0.02
) -> float:
    """Time from ``t_step`` until ``y`` enters and stays in the ``band`` (fraction of the step) around ``y_final``.

    The step size is ``|y_final - y_initial|``; the check runs on samples in ``[t_step, t_end)``. Returns ``inf``
    when the last sample of the window is outside the band.
    """
    w = _window(t, t_step, t_end)
    tw, yw = t[w], y[w]
    if tw.size == 0:
        raise ValueError(f"no samples between t = {t_step} s and t = {t_end} s")
    tol = band * abs(y_final - y_initial)
    outside = np.abs(yw - y_final) > tol
    if outside[-1]:
        return float("inf")
    if not outside.any():
        return 0.0
    last_out = np.flatnonzero(outside)[-1]
    return float(tw[last_out + 1] - t_step)


def steady_state_error(t: np.ndarray, y: np.ndarray, r: np.ndarray, t_start: float, t_end: float) -> float:
    """Largest ``|y - r|`` over ``[t_start, t_end)``: the residual error once the response has settled."""
    w = _window(t, t_start, t_end)
    if not w.any():
        raise ValueError(f"no samples between t = {t_start} s and t = {t_end} s")
    return float(np.max(np.abs(y[w] - r[w])))


def peak_abs(t: np.ndarray, y: np.ndarray, t_start: float = -np.inf, t_end: float = np.inf) -> float:
    """Largest ``|y|`` over ``[t_start, t_end)``."""
    w = _window(t, t_start, t_end)
    return float(np.max(np.abs(y[w]))) if w.any() else float("nan")


def peak_rate(t: np.ndarray, y: np.ndarray) -> float:
    """Largest ``|dy/dt|`` by first differences of the samples (a lower bound of the true peak rate)."""
    if t.size < 2:
        return float("nan")
    return float(np.max(np.abs(np.diff(y) / np.diff(t))))


def time_at_limit(t: np.ndarray, y: np.ndarray, limit: float, rel_tol: float = 1e-3) -> float:
    """Total time (s) during which ``|y|`` is within ``rel_tol`` of ``limit`` (saturated), sample-and-hold."""
    at = np.abs(y[:-1]) >= limit * (1.0 - rel_tol)
    return float(np.sum(np.diff(t)[at]))


def estimate_convergence(t: np.ndarray, x: np.ndarray, x_hat: np.ndarray, t_start: float, tol: float) -> float:
    """Time after ``t_start`` from which ``|x_hat - x| <= tol`` holds to the end (``inf`` if it never does)."""
    w = t >= t_start - 1e-12
    err = np.abs(x_hat[w] - x[w]) > tol
    if err[-1]:
        return float("inf")
    if not err.any():
        return 0.0
    return float(t[w][np.flatnonzero(err)[-1] + 1] - t_start)


def relative_rms_error(x: np.ndarray, x_hat: np.ndarray, scale: float | None = None) -> float:
    """``rms(x_hat - x) / scale``; ``scale`` defaults to the peak-to-peak range of ``x`` (never 0)."""
    if scale is None:
        scale = float(np.ptp(x))
    scale = max(scale, np.finfo(float).tiny)
    return float(np.sqrt(np.mean((x_hat - x) ** 2)) / scale)
