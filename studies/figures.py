"""Figures of the paper's kind from recorded runs (matplotlib, Agg backend; degrees only here, at the boundary).

Every function takes ``runs``: a mapping label -> structured array with a ``time`` column and
``component.variable`` columns in SI units, as the orchestrator returns, and writes one PNG (``dpi`` dots per
inch; the default 110 keeps a three-panel figure near 100 kB).
"""

from __future__ import annotations

import textwrap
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


def _save(fig, path: Path, dpi: int = DPI, top: float = 1.0) -> Path:
    """Lay out (``top``: the fraction of the height left to the axes, the rest holds a figure legend) and write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _heading(fig, title: str, handles, labels, ncol: int) -> float:
    """Title and legend above the axes (a legend never covers data); returns the ``top`` for :func:`_save`."""
    height = fig.get_figheight()
    rows = -(-len(labels) // ncol) if labels else 0
    needed = (0.3 if title else 0.05) + 0.19 * rows  # inches: the title line, then the legend rows
    top = 1.0 - needed / height
    if title:
        fig.suptitle(textwrap.fill(title, 90), fontsize=10, y=1.0 - 0.05 / height, va="top")
    if labels:
        fig.legend(handles, labels, loc="upper center", ncol=ncol, fontsize=8, frameon=False,
                   bbox_to_anchor=(0.5, 1.0 - (0.3 if title else 0.05) / height))  # fmt: skip
    return top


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
    ``t1`` with that half-height in degrees (to see a response enter its settling band). The legend (command and
    runs) sits above the axes.
    """
    zoom_height_deg = zoom_height_deg or {}
    ncols = 2 if zoom else 1
    fig, axes = plt.subplots(len(channels), ncols, figsize=(8 + 4 * (ncols - 1), 2.6 * len(channels) + 0.8),
                             squeeze=False)  # fmt: skip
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
            ax.ticklabel_format(axis="y", useOffset=False)
            ax.set_ylabel(f"{name} angle {ch} [deg]", fontsize=9)
            if col == 1:
                _zoom_limits(ax, series, zoom, zoom_height_deg.get(ch))
                ax.set_title(f"zoom: {name}, {zoom[0]:g}-{zoom[1]:g} s", fontsize=9)
    for col in range(ncols):
        axes[-1, col].set_xlabel("time [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    top = _heading(fig, title, handles, labels, ncol=min(len(labels), 3))
    return _save(fig, path, dpi, top)


def plot_deflections(
    data: np.ndarray,
    path: Path,
    title: str = "Control surface deflections",
    limit_deg: float | None = None,
    dpi: int = DPI,
) -> Path:
    """The six surface deflections (deg) of one run; ``limit_deg`` draws the deflection limits, labelled."""
    fig, ax = plt.subplots(figsize=(8, 4.6))
    for var, label in SURFACES:
        ax.plot(data["time"], data[f"plant.{var}"] * RAD2DEG, lw=1.1, label=label)
    if limit_deg is not None:
        for sign in (1.0, -1.0):
            ax.axhline(
                sign * limit_deg, color="k", ls=":", lw=1.0, label=f"+-{limit_deg:g} deg limit" if sign > 0 else None
            )
        ax.set_ylim(-1.15 * limit_deg, 1.15 * limit_deg)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("deflection [deg]")
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    top = _heading(fig, title, handles, labels, ncol=4)
    return _save(fig, path, dpi, top)


def plot_disturbance(
    data: np.ndarray,
    path: Path,
    channels: Sequence[str] = ("phi", "theta", "psi"),
    title: str = "",
    dpi: int = DPI,
) -> Path:
    """True lumped disturbance D (plant) and its ESO estimate D_hat per channel [rad/s2], eq. (16)-(17)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.6 * len(channels) + 0.6), sharex=True, squeeze=False)
    for ax, ch in zip(axes[:, 0], channels, strict=True):
        ax.plot(data["time"], data[f"plant.D_{ch}"], "k", lw=1.4, label="D, true (plant)")
        ax.plot(data["time"], data[f"eso.D_hat_{ch}"], "r--", lw=1.1, label="D_hat, estimate (ESO)")
        ax.set_ylabel(f"{dict(CHANNELS)[ch]} D_{ch} [rad/s2]", fontsize=9)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    top = _heading(fig, title, handles, labels, ncol=2)
    return _save(fig, path, dpi, top)
