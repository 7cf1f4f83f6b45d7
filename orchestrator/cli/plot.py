"""Time plots of results with matplotlib (Agg backend: works without a display)."""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import CosimError


def _columns(data: np.ndarray, patterns: Sequence[str] | None) -> list[str]:
    names = [n for n in data.dtype.names if n != "time"]
    if not patterns:
        return names
    out = []
    for pat in patterns:
        hits = [n for n in names if fnmatch.fnmatchcase(n, pat)]
        if not hits:
            raise CosimError(f"--variables '{pat}' matches no column (columns: {', '.join(names[:8])}...)")
        out += [h for h in hits if h not in out]
    return out


def _groups(columns: Sequence[str]) -> dict[str, list[str]]:
    """Columns grouped by component (the part before the last dot)."""
    groups: dict[str, list[str]] = {}
    for c in columns:
        groups.setdefault(c.rpartition(".")[0] or c, []).append(c)
    return groups


def plot_results(
    data: np.ndarray,
    output: Path,
    patterns: Sequence[str] | None = None,
    per_component: bool = False,
    title: str | None = None,
) -> list[Path]:
    """Plot every selected column against time, one small axes per variable (scales differ too much to share).

    ``per_component`` writes one PNG per component (``<output stem>.<component>.png``) instead of one file.
    Returns the files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if data.dtype.names is None or "time" not in data.dtype.names:
        raise CosimError("results have no 'time' column")
    columns = _columns(data, patterns)
    if not columns:
        raise CosimError("nothing to plot: the results have no variable columns")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    if per_component:
        batches = [
            (output.with_name(f"{output.stem}.{g}.png"), cols, f"{title}: {g}" if title else g)
            for g, cols in _groups(columns).items()
        ]
    else:
        batches = [(output, columns, title)]
    for path, cols, heading in batches:
        fig = _figure(plt, data["time"], data, cols, heading)
        fig.savefig(path, dpi=100)
        plt.close(fig)
    return [b[0] for b in batches]


def _figure(plt, t: np.ndarray, data: np.ndarray, columns: Sequence[str], heading: str | None):
    ncols = min(3, len(columns))
    nrows = -(-len(columns) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, sharex=True, squeeze=False, figsize=(4.2 * ncols, 1.9 * nrows + 0.8), layout="constrained"
    )
    for ax in axes.flat[len(columns) :]:
        ax.set_visible(False)
    for ax, c in zip(axes.flat, columns, strict=False):
        ax.plot(t, data[c], linewidth=1.0)
        ax.set_title(c, fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    for col in range(ncols):  # the lowest visible axes of each column carries the time axis
        ax = axes[(len(columns) - 1 - col) // ncols, col]
        ax.set_xlabel("time [s]", fontsize=8)
        ax.tick_params(labelbottom=True)
    if heading:
        fig.suptitle(heading, fontsize=11)
    return fig
