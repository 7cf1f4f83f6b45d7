"""The figures of a campaign summary (matplotlib, Agg): metric histograms, metrics against the sampled parameters,
and the envelope of the attitude responses.

Every function takes the ok runs grouped by variant (:func:`campaigns.stats.group_by_variant`) and returns the PNG it
wrote, or ``None`` when there is nothing to draw. Angles of the envelope are shown in degrees (the attitude is
kept in rad, :data:`campaigns.worker.ATTITUDE`).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Sequence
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


def metric_label(name: str, describe: Callable[[str], str] | None = None) -> str:
    """A metric in words with its unit: the plug-in's ``describe``, else the name and its suffix's unit."""
    if describe is not None:
        return describe(name)
    for suffix, unit in (("_deg_s", "deg/s"), ("_deg", "deg")):
        if name.endswith(suffix):
            return f"{name[: -len(suffix)]} [{unit}]"
    return name


def _bins(finite: np.ndarray) -> np.ndarray:
    """Histogram edges; a (nearly) constant metric gets a small window around its value, so that the ticks
    read as numbers and not as an offset plus 1e-10 steps."""
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo <= 1e-9 * max(abs(lo), abs(hi), 1e-300):
        half = abs(lo) * 1e-2 if lo != 0.0 else 1.0  # +-1 % (or +-1 around a metric that is always 0)
        return np.linspace(lo - half, hi + half, 6)
    return np.histogram_bin_edges(finite, bins=min(30, max(5, int(math.sqrt(finite.size)))))


def _save_with_legend(fig, path: Path, handles, labels, title: bool = False) -> Path:
    """One legend for the figure, above the axes (it never covers data), then write."""
    height = fig.get_figheight()
    head = 0.3 if title else 0.0
    if labels:
        fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 3), fontsize=7, frameon=False,
                   bbox_to_anchor=(0.5, 1.0 - head / height))  # fmt: skip
    rows = -(-len(labels) // 3) if labels else 0
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - (head + 0.18 * rows + 0.05) / height))
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path


def plot_histograms(
    path: Path, names: Sequence[str], by_variant: dict, describe: Callable[[str], str] | None = None
) -> Path | None:
    """One panel per metric (its name in words and unit on the x axis), the variants overlaid, one legend for
    the figure above the panels (non-finite values counted there)."""
    shown = [m for m in names if any(np.isfinite(ok_values(rs, m)).any() for rs in by_variant.values())]
    if not shown:
        return None
    plt = _plt()
    from matplotlib.ticker import MaxNLocator

    ncol = min(4, len(shown))
    nrow = math.ceil(len(shown) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 2.7 * nrow + 0.5), squeeze=False)
    for ax, m in zip(axes.flat, shown, strict=False):
        finite = np.concatenate([x[np.isfinite(x)] for x in (ok_values(rs, m) for rs in by_variant.values())])
        bins = _bins(finite)
        for v, rs in by_variant.items():
            x = ok_values(rs, m)
            n_inf = int(np.sum(~np.isfinite(x)))
            ax.hist(
                x[np.isfinite(x)], bins=bins, histtype="step", lw=1.3, label=v + (f" ({n_inf} inf)" if n_inf else "")
            )
        ax.set_xlabel(textwrap.fill(metric_label(m, describe), 38), fontsize=8)
        ax.set_ylabel("runs", fontsize=8)
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(shown) :]:
        ax.set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 4), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / fig.get_figheight()))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_scatter(
    path: Path,
    focus: Sequence[str],
    params: Sequence[str],
    by_variant: dict,
    describe: Callable[[str], str] | None = None,
) -> Path | None:
    """Each focus metric against each sampled parameter, one colour per variant."""
    if not focus or not params:
        return None
    plt = _plt()
    size = (3.4 * len(params), 2.6 * len(focus) + 0.4)
    fig, axes = plt.subplots(len(focus), len(params), figsize=size, squeeze=False)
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
            ax.set_ylabel(textwrap.fill(metric_label(m, describe), 30), fontsize=8)
            ax.ticklabel_format(useOffset=False)
            ax.tick_params(labelsize=7)
    return _save_with_legend(fig, path, *axes[0, 0].get_legend_handles_labels())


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
        ax.set_ylabel(f"{name} angle {ch} [deg]")
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Envelope (min-max band) of the attitude responses", fontsize=11)
    return _save_with_legend(fig, path, *axes[0].get_legend_handles_labels(), title=True)
