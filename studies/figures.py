"""Figures of the paper's kind from recorded runs (matplotlib, Agg backend; degrees only here, at the boundary).

Every function takes ``runs``: a mapping label -> structured array with a ``time`` column and
``component.variable`` columns in SI units, as the orchestrator returns, and writes one PNG.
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


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_attitude(
    runs: Mapping[str, np.ndarray], path: Path, channels: Sequence[str] = ("phi", "theta", "psi"), title: str = ""
) -> Path:
    """Euler angles (deg) of every run against the command of the first run, one panel per channel."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.6 * len(channels)), sharex=True, squeeze=False)
    first = next(iter(runs.values()))
    for ax, ch in zip(axes[:, 0], channels, strict=True):
        name = dict(CHANNELS)[ch]
        ax.plot(first["time"], first[f"command.{ch}_ref"] * RAD2DEG, "k--", lw=1.0, label="command")
        for label, data in runs.items():
            ax.plot(data["time"], data[f"plant.{ch}"] * RAD2DEG, lw=1.2, label=label)
        ax.set_ylabel(f"{ch}_deg ({name})")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    if title:
        axes[0, 0].set_title(title)
    return _save(fig, path)


def plot_deflections(data: np.ndarray, path: Path, title: str = "Control surface deflections") -> Path:
    """The six surface deflections (deg) of one run."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for var, label in SURFACES:
        ax.plot(data["time"], data[f"plant.{var}"] * RAD2DEG, lw=1.1, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("deflection (deg)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    return _save(fig, path)


def plot_disturbance(data: np.ndarray, path: Path, channels: Sequence[str] = ("phi", "theta", "psi")) -> Path:
    """True lumped disturbance D (plant) and its ESO estimate z3 per channel (rad/s^2)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(8, 2.6 * len(channels)), sharex=True, squeeze=False)
    for ax, ch in zip(axes[:, 0], channels, strict=True):
        ax.plot(data["time"], data[f"plant.D_{ch}"], "k", lw=1.4, label=f"D_{ch} (true)")
        ax.plot(data["time"], data[f"eso.D_hat_{ch}"], "r--", lw=1.1, label=f"D_hat_{ch} (ESO)")
        ax.set_ylabel("rad/s^2")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)
