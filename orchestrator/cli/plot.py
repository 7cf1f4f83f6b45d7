"""Time plots of results with matplotlib (Agg backend: works without a display).

Every axes is labelled with its quantity and unit: the unit comes from the SSP when one is given (``cosim run
--plot``, ``cosim plot --ssp``), the values are shown in a unit scaled by a prefix (``MN.m``, ``mrad/s2``) rather
than with matplotlib's offset or ``1e6`` factor, and ``--deg`` shows ``rad`` columns in degrees. A column with a
``*_ref`` partner in the file (``plant.theta`` and ``command.theta_ref``) is drawn over its reference; legends
sit outside the axes.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CosimError, did_you_mean

PREFIXES = ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"))
DEGREES = {"rad": "deg", "rad/s": "deg/s", "rad/s2": "deg/s2"}


def _columns(data: np.ndarray, patterns: Sequence[str] | None) -> list[str]:
    names = [n for n in data.dtype.names if n != "time"]
    if not patterns:
        return names
    out = []
    for pat in patterns:
        hits = [n for n in names if fnmatch.fnmatchcase(n, pat)]
        if not hits:
            hint = did_you_mean(pat, names) or f" (columns: {', '.join(names[:8])}{'...' if len(names) > 8 else ''})"
            raise CosimError(f"--variables '{pat}' matches no column{hint}")
        out += [h for h in hits if h not in out]
    return out


def _groups(columns: Sequence[str]) -> dict[str, list[str]]:
    """Columns grouped by component (the part before the last dot)."""
    groups: dict[str, list[str]] = {}
    for c in columns:
        groups.setdefault(c.rpartition(".")[0] or c, []).append(c)
    return groups


@dataclass(frozen=True)
class Axis:
    """How one column is drawn: ``values * scale`` against time, labelled ``label`` (quantity [unit])."""

    scale: float
    label: str


def axis_for(name: str, values: np.ndarray, unit: str | None, degrees: bool = False) -> Axis:
    """The scale and label of column ``name`` (``unit``: its SI unit, or None when unknown).

    ``degrees`` turns rad, rad/s and rad/s2 into deg, deg/s, deg/s2; then a prefix brings the largest value
    between 1 and 1000 (``N.m`` -> ``MN.m``); a unitless column gets ``x 1e6`` in its label instead.
    """
    scale, shown = 1.0, unit or ""
    if degrees and shown in DEGREES:
        scale, shown = 180.0 / math.pi, DEGREES[shown]
    finite = np.abs(values[np.isfinite(values)]) * scale
    # degrees are read as they are (0.5 deg, not 500 mdeg); SI units take a prefix
    factor, prefix = (1.0, "") if shown.startswith("deg") else _prefix(float(finite.max()) if finite.size else 0.0)
    quantity = name.rpartition(".")[2]
    if shown and shown not in ("-", "1"):
        return Axis(scale / factor, f"{quantity} [{prefix}{shown}]")
    return Axis(scale / factor, quantity + (f" [x 1e{round(math.log10(factor))}]" if factor != 1.0 else " [-]"))


def _prefix(peak: float) -> tuple[float, str]:
    """The factor and SI prefix that bring ``peak`` into [1, 1000) (none for 0 or a peak already there)."""
    if peak == 0.0 or 1.0 <= peak < 1e3:
        return 1.0, ""
    return next(((f, p) for f, p in PREFIXES if peak >= f), PREFIXES[-1])


def reference_of(column: str, names: Sequence[str]) -> str | None:
    """The ``*_ref`` column matching ``column`` (``plant.theta`` -> ``command.theta_ref``), if the file has one."""
    var = column.rpartition(".")[2]
    if var.endswith("_ref"):
        return None
    return next((n for n in names if n != column and n.rpartition(".")[2] == f"{var}_ref"), None)


def plot_results(
    data: np.ndarray,
    output: Path,
    patterns: Sequence[str] | None = None,
    per_component: bool = False,
    title: str | None = None,
    units: Mapping[str, str] | None = None,
    degrees: bool = False,
) -> list[Path]:
    """Plot every selected column against time, one small axes per variable (scales differ too much to share).

    ``per_component`` writes one PNG per component (``<output stem>.<component>.png``) instead of one file;
    ``units``: ``component.variable`` -> unit (from the SSP); ``degrees``: rad columns in degrees. Returns the
    files written.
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
        fig = _figure(plt, data, cols, heading, dict(units or {}), degrees)
        fig.savefig(path, dpi=100)
        plt.close(fig)
    return [b[0] for b in batches]


def _figure(plt, data: np.ndarray, columns: Sequence[str], heading: str | None, units: dict, degrees: bool):
    t = data["time"]
    ncols = min(3, len(columns))
    nrows = -(-len(columns) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, sharex=True, squeeze=False, figsize=(4.6 * ncols, 2.0 * nrows + 0.8), layout="constrained"
    )
    for ax in axes.flat[len(columns) :]:
        ax.set_visible(False)
    for ax, c in zip(axes.flat, columns, strict=False):
        y = np.asarray(data[c], dtype=float)
        ref = reference_of(c, data.dtype.names)
        both = y if ref is None else np.concatenate([y, np.asarray(data[ref], dtype=float)])
        axis = axis_for(c, both, units.get(c), degrees)
        ax.plot(t, y * axis.scale, linewidth=1.0, label=c.rpartition(".")[2])
        if ref is not None:
            ax.plot(t, np.asarray(data[ref], dtype=float) * axis.scale, "k--", linewidth=0.9, label=ref)
            ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, frameon=False)
        ax.set_title(c, fontsize=9, loc="right")
        ax.set_ylabel(axis.label, fontsize=8)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    for col in range(ncols):  # the lowest visible axes of each column carries the time axis
        ax = axes[(len(columns) - 1 - col) // ncols, col]
        ax.set_xlabel("time [s]", fontsize=8)
        ax.tick_params(labelbottom=True)
    if heading:
        fig.suptitle(heading, fontsize=11)
    return fig


def units_of(system) -> dict[str, str]:
    """``component.variable`` -> unit of a loaded system's variables (the SSD connector's, else the FMU's)."""
    out: dict[str, str] = {}
    for c in system.components:
        for v in c.fmu.variables.values():
            conn = c.connectors.get(v.name)
            unit = (conn.unit if conn is not None else None) or v.unit
            if unit:
                out[f"{c.name}.{v.name}"] = unit
    return out
