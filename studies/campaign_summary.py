"""Campaign summary: percentiles, worst cases, requirement pass rates per variant, and the figures.

Statistics are over the runs with status ``ok``; a requirement counts every run of the variant, a failed run
or a missing/NaN value never meeting it. Percentiles are sample values (``numpy.percentile(...,
method="inverted_cdf")``): no interpolation, so a response that never settles (``inf``) shows as ``inf`` rather
than as a made-up number. Degrees only at this boundary (metric names ending in ``_deg`` already are).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .campaign_spec import CampaignSpec, Requirement, RunSpec
from .campaign_store import CampaignFolder, metric_columns

PERCENTILES = (5, 50, 95)
WORST = 5
FOCUS = ("peak_err_unc_deg", "peak_err_unc_theta_deg", "settling_theta", "peak_deflection_deg", "eso_rms_theta")
CHANNELS = (("phi", "roll"), ("theta", "pitch"), ("psi", "yaw"))


@dataclass
class Summary:
    """``text``: the Markdown written to summary.md; ``figures``: the PNGs written."""

    text: str
    figures: list[Path] = field(default_factory=list)


@dataclass(frozen=True)
class _Row:
    run: RunSpec
    status: str
    error: str
    metrics: dict


def _rows(runs: Sequence[RunSpec], records: dict[int, dict]) -> list[_Row]:
    out = []
    for r in runs:
        rec = records.get(r.run_id)
        if rec is not None:
            out.append(_Row(r, rec["status"], rec["error"], rec.get("metrics") or {}))
    return out


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.4g}"


def focus_metrics(names: Sequence[str], requires: Sequence[Requirement], chosen: Sequence[str] = ()) -> list[str]:
    """The metrics shown in scatter plots and comparisons: chosen, else required, else :data:`FOCUS`."""
    picked = list(dict.fromkeys([*chosen, *(q.metric for q in requires)]))
    if not picked:
        picked = [m for m in FOCUS if m in names][:3]
        if "peak_err_unc_deg" in picked and "peak_err_unc_theta_deg" in picked:
            picked.remove("peak_err_unc_theta_deg")
    return [m for m in picked if m in names] or list(names[:2])


def _values(rows: Sequence[_Row], metric: str) -> np.ndarray:
    vals = [r.metrics.get(metric) for r in rows if r.status == "ok"]
    return np.array([v for v in vals if v is not None and not math.isnan(v)], dtype=float)


# ------------------------------------------------------------------------------------------ markdown


def summary_text(
    spec: CampaignSpec,
    runs: Sequence[RunSpec],
    records: dict[int, dict],
    requires: Sequence[Requirement] = (),
    worst_by: str | None = None,
    focus: Sequence[str] = (),
) -> str:
    """The Markdown summary (without the figure links)."""
    rows = _rows(runs, records)
    names = metric_columns(records[r.run_id] for r in runs if r.run_id in records)
    variants = [v.label for v in spec.variants]
    by_variant = {v: [r for r in rows if r.run.variant == v] for v in variants}
    focus = focus_metrics(names, requires, focus)
    parts = [_header(spec, rows, by_variant)]
    if requires:
        parts.append(_requirements(requires, by_variant, names))
    if len(variants) > 1 and focus:
        parts.append(_comparison(focus, by_variant))
    parts.append(_percentiles(names, by_variant))
    key = worst_by or (focus[0] if focus else None)
    if key:
        descending = not any(q.metric == key and q.op in (">", ">=") for q in requires)
        parts.append(_worst(key, descending, by_variant, spec.sampled_names))
    parts.append(_failures(rows))
    return "\n".join(p for p in parts if p)


def _header(spec: CampaignSpec, rows: Sequence[_Row], by_variant: dict) -> str:
    if spec.kind == "sweep":
        design = " x ".join(f"{g.name} ({len(g.values)} values)" for g in spec.grid)
    else:
        design = ", ".join(
            f"{d.name} ~ {'U' if d.kind == 'uniform' else 'N'}({d.a:g}, {d.b:g})" for d in spec.distributions
        )
        design += f"; {spec.samples} samples ({spec.method}, seed {spec.seed})"
    lines = [
        f"# Campaign summary ({spec.kind})",
        "",
        f"- design: {design}",
        f"- variants: {', '.join(by_variant)}; {spec.n_runs} runs, {len(rows)} finished",
        f"- SSP sha256 {spec.ssp_sha256[:16]}; stop time "
        f"{'SSP default' if spec.stop_time is None else f'{spec.stop_time:g} s'}",
        "",
        "| variant | runs | ok | failed | timeout |",
        "|---|---|---|---|---|",
    ]
    for v, rs in by_variant.items():
        c = Counter(r.status for r in rs)
        lines.append(f"| {v} | {len(rs)} | {c['ok']} | {c['failed']} | {c['timeout']} |")
    return "\n".join(lines) + "\n"


def requirement_rates(requires: Sequence[Requirement], rows: Sequence[_Row]) -> tuple[list[int], int]:
    """Runs meeting each requirement, and all of them."""
    each = [sum(r.status == "ok" and q.met(r.metrics.get(q.metric)) for r in rows) for q in requires]
    every = sum(r.status == "ok" and all(q.met(r.metrics.get(q.metric)) for q in requires) for r in rows)
    return each, every


def pass_rates(
    spec: CampaignSpec, runs: Sequence[RunSpec], records: dict[int, dict], requires: Sequence[Requirement]
) -> dict[str, tuple[list[int], int, int]]:
    """Per variant: runs meeting each requirement, runs meeting all, runs of the variant."""
    rows = _rows(runs, records)
    out = {}
    for v in spec.variants:
        rs = [r for r in rows if r.run.variant == v.label]
        each, every = requirement_rates(requires, rs)
        out[v.label] = (each, every, len(rs))
    return out


def _requirements(requires: Sequence[Requirement], by_variant: dict, names: Sequence[str]) -> str:
    lines = ["## Requirements", "", "Fraction of all runs (failed runs count as not meeting them).", ""]
    unknown = [q.metric for q in requires if q.metric not in names]
    if unknown:
        lines += [f"**Unknown metric(s): {', '.join(unknown)}** (metrics: {', '.join(names)})", ""]
    lines.append("| variant | " + " | ".join(f"`{q.text}`" for q in requires) + " | all |")
    lines.append("|---" * (len(requires) + 2) + "|")
    for v, rs in by_variant.items():
        each, every = requirement_rates(requires, rs)
        n = max(len(rs), 1)
        cells = [f"{100 * k / n:.1f} % ({k}/{len(rs)})" for k in (*each, every)]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _comparison(focus: Sequence[str], by_variant: dict) -> str:
    lines = ["## Comparison of the variants", "", "p50 / p95 / max over the ok runs.", ""]
    lines.append("| metric | " + " | ".join(by_variant) + " |")
    lines.append("|---" * (len(by_variant) + 1) + "|")
    for m in focus:
        cells = []
        for rs in by_variant.values():
            x = _values(rs, m)
            cells.append("-" if x.size == 0 else " / ".join(_fmt(float(v)) for v in (*_pct(x, (50, 95)), x.max())))
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pct(x: np.ndarray, qs: Sequence[float]) -> list[float]:
    return [float(np.percentile(x, q, method="inverted_cdf")) for q in qs]


def _percentiles(names: Sequence[str], by_variant: dict) -> str:
    lines = ["## Percentiles", ""]
    for v, rs in by_variant.items():
        if not any(r.status == "ok" for r in rs):
            lines += [f"### {v}", "", "No run finished ok.", ""]
            continue
        lines += [f"### {v}", "", "| metric | p5 | p50 | p95 | max | n |", "|---|---|---|---|---|---|"]
        for m in names:
            x = _values(rs, m)
            if x.size == 0:
                continue
            cells = [_fmt(p) for p in _pct(x, PERCENTILES)] + [_fmt(float(x.max())), str(x.size)]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _worst(key: str, descending: bool, by_variant: dict, params: Sequence[str]) -> str:
    lines = [f"## Worst cases by {key}", ""]
    lines.append("| variant | run_id | " + " | ".join(params) + f" | {key} |")
    lines.append("|---" * (len(params) + 3) + "|")
    for v, rs in by_variant.items():
        ok = [r for r in rs if r.status == "ok" and r.metrics.get(key) is not None and not math.isnan(r.metrics[key])]
        ok.sort(key=lambda r: (-r.metrics[key] if descending else r.metrics[key], r.run.run_id))
        for r in ok[:WORST]:
            vals = " | ".join(_fmt(float(r.run.values[p])) for p in params)
            lines.append(f"| {v} | {r.run.run_id} | {vals} | {_fmt(r.metrics[key])} |")
    return "\n".join(lines) + "\n"


def _failures(rows: Sequence[_Row]) -> str:
    bad = [r for r in rows if r.status != "ok"]
    if not bad:
        return ""
    lines = ["## Failures", "", f"{len(bad)} runs did not finish; most frequent errors:", ""]
    errors = Counter(r.error for r in bad)
    for text, n in errors.most_common(5):
        first = next(r.run.run_id for r in bad if r.error == text)
        lines.append(f"- {n} x (e.g. run {first}): {text}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------- plots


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
    shown = [m for m in names if any(np.isfinite(_values(rs, m)).any() for rs in by_variant.values())]
    if not shown:
        return None
    plt = _plt()
    ncol = min(4, len(shown))
    nrow = math.ceil(len(shown) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), squeeze=False)
    for ax, m in zip(axes.flat, shown, strict=False):
        finite = np.concatenate([x[np.isfinite(x)] for x in (_values(rs, m) for rs in by_variant.values())])
        bins = np.histogram_bin_edges(finite, bins=min(30, max(5, int(math.sqrt(finite.size)))))
        for v, rs in by_variant.items():
            x = _values(rs, m)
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


def write_summary(
    folder: CampaignFolder,
    spec: CampaignSpec,
    runs: Sequence[RunSpec],
    records: dict[int, dict],
    requires: Sequence[Requirement] = (),
    worst_by: str | None = None,
    focus: Sequence[str] = (),
    plots: bool = True,
) -> Summary:
    """Write summary.md and (``plots``) histograms.png, scatter.png, envelope.png into the folder."""
    text = summary_text(spec, runs, records, requires, worst_by, focus)
    figures: list[Path] = []
    if plots:
        rows = _rows(runs, records)
        by_variant = {v.label: [r for r in rows if r.run.variant == v.label] for v in spec.variants}
        names = metric_columns(records[r.run_id] for r in runs if r.run_id in records)
        chosen = focus_metrics(names, requires, focus)
        for fig in (
            plot_envelope(folder.path / "envelope.png", folder, by_variant),
            plot_histograms(folder.path / "histograms.png", names, by_variant),
            plot_scatter(folder.path / "scatter.png", chosen, spec.sampled_names, by_variant),
        ):
            if fig is not None:
                figures.append(fig)
        if figures:
            text += "\n## Figures\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in figures) + "\n"
    (folder.path / "summary.md").write_text(text, encoding="utf-8")
    return Summary(text, figures)
