"""Figures of the paper's kind from recorded runs (matplotlib, Agg backend; degrees only here, at the boundary).

Every function takes ``runs``: a mapping label -> structured array with a ``time`` column and
``component.variable`` columns in SI units, as the orchestrator returns, and writes one PNG (``dpi`` dots per
inch; the default 110 keeps a three-panel figure near 100 kB).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

RAD2DEG = 180.0 / np.pi
CHANNELS = (("phi", "roll"), ("theta", "pitch"), ("psi", "yaw"))
SURFACES = (
    ("delta_ie_l", "inner elevon L"),
    ("delta_ie_r", "inner elevon R"),
    ("delta_oe_l", "outer elevon L"),
    ("delta_oe_r", "outer elevon R"),
    ("delta_dr_l", "drag rudder L"),
    ("delta_dr_r", "drag rudder R"),
)
DPI = 110


def _save(fig, path: Path, dpi: int = DPI) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _zoom_limits(
    ax, series: Sequence[tuple[np.ndarray, np.ndarray]], window: tuple[float, float], half_height: float | None
) -> None:
    """x limits to ``window``; y limits to the data inside it (10 % margin), or to the command at the window's end
    (``series[0]``) +- ``half_height``."""
    ax.set_xlim(*window)
    if half_height is not None:
        t, r = series[0]
        centre = float(r[min(np.searchsorted(t, window[1]), t.size - 1)])
        ax.set_ylim(centre - half_height, centre + half_height)
        return
    lo, hi = np.inf, -np.inf
    for t, y in series:
        w = (t >= window[0]) & (t <= window[1])
        if w.any():
            lo, hi = min(lo, float(np.min(y[w]))), max(hi, float(np.max(y[w])))
    if np.isfinite(lo) and np.isfinite(hi):
        pad = max(0.1 * (hi - lo), 1e-6)
        ax.set_ylim(lo - pad, hi + pad)


def plot_attitude(
    runs: Mapping[str, np.ndarray],
    path: Path,
    channels: Sequence[str] = ("phi", "theta", "psi"),
    title: str = "",
    zoom: tuple[float, float] | None = None,
    dpi: int = DPI,
    zoom_height_deg: Mapping[str, float] | None = None,
) -> Path:
    """Euler angles (deg) of every run against the command of the first run, one row per channel.

    ``zoom = (t0, t1)`` adds a right column showing that time window (the paper's "partial enlarged drawings")
    with the y axis fitted to the data there, or, for a channel in ``zoom_height_deg``, centred on the command at
    ``t1`` with that half-height in degrees (to see a response enter its settling band).
    """
    zoom_height_deg = zoom_height_deg or {}
    ncols = 2 if zoom else 1
    fig, axes = plt.subplots(len(channels), ncols, figsize=(8 + 4 * (ncols - 1), 2.6 * len(channels)), squeeze=False)
    first = next(iter(runs.values()))
    for row, ch in enumerate(channels):
        name = dict(CHANNELS)[ch]
        series = [(first["time"], first[f"command.{ch}_ref"] * RAD2DEG)]
        series += [(d["time"], d[f"plant.{ch}"] * RAD2DEG) for d in runs.values()]
        for col in range(ncols):
            ax = axes[row, col]
            ax.plot(*series[0], "k--", lw=1.0, label="command")
            for label, (t, y) in zip(runs, series[1:], strict=True):
                ax.plot(t, y, lw=1.2, label=label)
            ax.grid(True, alpha=0.3)
            if col == 1:
                _zoom_limits(ax, series, zoom, zoom_height_deg.get(ch))
                ax.set_title(f"{name}, {zoom[0]:g}-{zoom[1]:g} s", fontsize=9)
        axes[row, 0].set_ylabel(f"{ch}_deg ({name})")
    axes[0, 0].legend(loc="best", fontsize=8)
    for col in range(ncols):
        axes[-1, col].set_xlabel("time (s)")
    if title:
        axes[0, 0].set_title(title)
    return _save(fig, path, dpi)


def plot_deflections(
    data: np.ndarray,
    path: Path,
    title: str = "Control surface deflections",
    limit_deg: float | None = None,
    dpi: int = DPI,
) -> Path:
    """The six surface deflections (deg) of one run; ``limit_deg`` draws the deflection limits."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for var, label in SURFACES:
        ax.plot(data["time"], data[f"plant.{var}"] * RAD2DEG, lw=1.1, label=label)
    if limit_deg is not None:
        for sign in (1.0, -1.0):
            ax.axhline(sign * limit_deg, color="k", ls=":", lw=1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("deflection (deg)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    return _save(fig, path, dpi)


def plot_disturbance(
    data: np.ndarray,
    path: Path,
    channels: Sequence[str] = ("phi", "theta", "psi"),
    title: str = "",
    dpi: int = DPI,
) -> Path:
    """True lumped disturbance D (plant) and its ESO estimate z3 per channel (rad/s^2)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.6 * len(channels)), sharex=True, squeeze=False)
    for ax, ch in zip(axes[:, 0], channels, strict=True):
        ax.plot(data["time"], data[f"plant.D_{ch}"], "k", lw=1.4, label=f"D_{ch} (true)")
        ax.plot(data["time"], data[f"eso.D_hat_{ch}"], "r--", lw=1.1, label=f"D_hat_{ch} (ESO)")
        ax.set_ylabel(f"{dict(CHANNELS)[ch]} (rad/s^2)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        axes[0, 0].set_title(title)
    return _save(fig, path, dpi)
