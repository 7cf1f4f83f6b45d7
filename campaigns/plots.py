"""The figures of a campaign summary (matplotlib, Agg): metric histograms, metrics against the sampled parameters,
and the envelope of the attitude responses.

Every function takes the ok runs grouped by variant (:func:`campaigns.stats.group_by_variant`) and returns the PNG it
wrote, or ``None`` when there is nothing to draw. Angles of the envelope are shown in degrees (the attitude is
kept in rad, :data:`campaigns.worker.ATTITUDE`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .stats import ok_values
from .store import CampaignFolder

CHANNELS = (("phi", "roll"), ("theta", "pitch"), ("psi", "yaw"))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path


def plot_histograms(path: Path, names: Sequence[str], by_variant: dict) -> Path | None:
    """One panel per metric, the variants overlaid (non-finite values counted in the legend)."""
    shown = [m for m in names if any(np.isfinite(ok_values(rs, m)).any() for rs in by_variant.values())]
    if not shown:
        return None
    plt = _plt()
    ncol = min(4, len(shown))
    nrow = math.ceil(len(shown) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), squeeze=False)
    for ax, m in zip(axes.flat, shown, strict=False):
        finite = np.concatenate([x[np.isfinite(x)] for x in (ok_values(rs, m) for rs in by_variant.values())])
        bins = np.histogram_bin_edges(finite, bins=min(30, max(5, int(math.sqrt(finite.size)))))
        for v, rs in by_variant.items():
            x = ok_values(rs, m)
            n_inf = int(np.sum(~np.isfinite(x)))
            label = v + (f" ({n_inf} inf)" if n_inf else "")
            ax.hist(x[np.isfinite(x)], bins=bins, histtype="step", lw=1.3, label=label)
        ax.set_title(m, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(shown) :]:
        ax.set_visible(False)
    return _save(fig, path)


def plot_scatter(path: Path, focus: Sequence[str], params: Sequence[str], by_variant: dict) -> Path | None:
    """Each focus metric against each sampled parameter, one colour per variant."""
    if not focus or not params:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(focus), len(params), figsize=(3.2 * len(params), 2.6 * len(focus)), squeeze=False)
    for i, m in enumerate(focus):
        for j, p in enumerate(params):
            ax = axes[i, j]
            for v, rs in by_variant.items():
                pts = [(r.run.values[p], r.metrics.get(m)) for r in rs if r.status == "ok"]
                pts = [(x, y) for x, y in pts if y is not None and math.isfinite(y)]
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.scatter(xs, ys, s=8, alpha=0.6, label=v)
            ax.set_xlabel(p, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
            ax.tick_params(labelsize=7)
    if axes[0, 0].get_legend_handles_labels()[0]:
        axes[0, 0].legend(fontsize=7)
    return _save(fig, path)


def plot_envelope(path: Path, folder: CampaignFolder, by_variant: dict) -> Path | None:
    """Min-max band and median of the attitude of every ok run per variant, with the first run's command."""
    series = {
        v: [a for a in (folder.attitude(r.run.run_id) for r in rs if r.status == "ok") if a is not None]
        for v, rs in by_variant.items()
    }
    if not any(series.values()):
        return None
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    first = next(s[0] for s in series.values() if s)
    for i, (ax, (ch, name)) in enumerate(zip(axes, CHANNELS, strict=True)):
        ax.plot(first[0], np.degrees(first[4 + i]), "k--", lw=1.0, label="command")
        for v, arrays in series.items():
            if not arrays:
                continue
            n = min(a.shape[1] for a in arrays)
            y = np.degrees(np.stack([a[1 + i, :n] for a in arrays]).astype(float))
            t = arrays[0][0, :n]
            lines = ax.plot(t, np.median(y, axis=0), lw=1.1, label=f"{v} (median of {len(arrays)})")
            ax.fill_between(t, y.min(axis=0), y.max(axis=0), color=lines[0].get_color(), alpha=0.25, lw=0)
        ax.set_ylabel(f"{ch}_deg ({name})")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    axes[0].set_title("Envelope (min-max band) of the attitude responses")
    axes[-1].set_xlabel("time (s)")
    return _save(fig, path)
