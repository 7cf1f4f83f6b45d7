"""The campaign summary, ``summary.md``: run counts, requirement pass rates, a comparison of the variants,
percentiles, worst cases and failures per variant, then the figures' links.

The numbers are :mod:`campaigns.stats`' (ok runs only, sample percentiles), the figures :mod:`campaigns.plots`'.
Values are shown as the metrics plug-in gives them (names ending in ``_deg`` are already in degrees).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .plots import plot_envelope, plot_histograms, plot_scatter
from .spec import CampaignSpec, Requirement, RunSpec
from .stats import (
    PERCENTILES,
    Row,
    finished_rows,
    focus_metrics,
    group_by_variant,
    ok_values,
    percentiles,
    requirement_rates,
    worst_rows,
)
from .store import CampaignFolder, metric_columns

DefaultFocus = Callable[[Sequence[str]], Sequence[str]]


@dataclass
class Summary:
    """``text``: the Markdown written to summary.md; ``figures``: the PNGs written."""

    text: str
    figures: list[Path] = field(default_factory=list)


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.4g}"


# ------------------------------------------------------------------------------------------ markdown


def summary_text(
    spec: CampaignSpec,
    runs: Sequence[RunSpec],
    records: dict[int, dict],
    requires: Sequence[Requirement] = (),
    worst_by: str | None = None,
    focus: Sequence[str] = (),
    default_focus: DefaultFocus | None = None,
) -> str:
    """The Markdown summary (without the figure links).

    ``focus``: the metrics compared across variants (else the required ones, else ``default_focus(names)``, the
    metrics plug-in's choice, :func:`campaigns.stats.focus_metrics`); ``worst_by``: the ranking metric (else the
    first focus metric).
    """
    rows = finished_rows(runs, records)
    names = metric_columns(records[r.run_id] for r in runs if r.run_id in records)
    groups = group_by_variant(spec, rows)
    focus = focus_metrics(names, requires, focus, default_focus)
    parts = [_header(spec, rows, groups)]
    if requires:
        parts.append(_requirements(requires, groups, names))
    if len(groups) > 1 and focus:
        parts.append(_comparison(focus, groups))
    parts.append(_percentiles(names, groups))
    key = worst_by or (focus[0] if focus else None)
    if key:
        descending = not any(q.metric == key and q.op in (">", ">=") for q in requires)
        parts.append(_worst(key, descending, groups, spec.sampled_names))
    parts.append(_failures(rows))
    return "\n".join(p for p in parts if p)


def _header(spec: CampaignSpec, rows: Sequence[Row], by_variant: dict) -> str:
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
            x = ok_values(rs, m)
            shown = () if x.size == 0 else (*percentiles(x, (50, 95)), x.max())
            cells.append(" / ".join(_fmt(float(v)) for v in shown) or "-")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _percentiles(names: Sequence[str], by_variant: dict) -> str:
    lines = ["## Percentiles", ""]
    for v, rs in by_variant.items():
        if not any(r.status == "ok" for r in rs):
            lines += [f"### {v}", "", "No run finished ok.", ""]
            continue
        lines += [f"### {v}", "", "| metric | p5 | p50 | p95 | max | n |", "|---|---|---|---|---|---|"]
        for m in names:
            x = ok_values(rs, m)
            if x.size == 0:
                continue
            cells = [_fmt(p) for p in percentiles(x, PERCENTILES)] + [_fmt(float(x.max())), str(x.size)]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _worst(key: str, descending: bool, by_variant: dict, params: Sequence[str]) -> str:
    lines = [f"## Worst cases by {key}", ""]
    lines.append("| variant | run_id | " + " | ".join(params) + f" | {key} |")
    lines.append("|---" * (len(params) + 3) + "|")
    for v, rs in by_variant.items():
        for r in worst_rows(rs, key, descending):
            vals = " | ".join(_fmt(float(r.run.values[p])) for p in params)
            lines.append(f"| {v} | {r.run.run_id} | {vals} | {_fmt(r.metrics[key])} |")
    return "\n".join(lines) + "\n"


def _failures(rows: Sequence[Row]) -> str:
    bad = [r for r in rows if r.status != "ok"]
    if not bad:
        return ""
    lines = ["## Failures", "", f"{len(bad)} runs did not finish; most frequent errors:", ""]
    errors = Counter(r.error for r in bad)
    for text, n in errors.most_common(5):
        first = next(r.run.run_id for r in bad if r.error == text)
        lines.append(f"- {n} x (e.g. run {first}): {text}")
    return "\n".join(lines) + "\n"


def write_summary(
    folder: CampaignFolder,
    spec: CampaignSpec,
    runs: Sequence[RunSpec],
    records: dict[int, dict],
    requires: Sequence[Requirement] = (),
    worst_by: str | None = None,
    focus: Sequence[str] = (),
    plots: bool = True,
    default_focus: DefaultFocus | None = None,
    describe: Callable[[str], str] | None = None,
) -> Summary:
    """Write summary.md and (``plots``) histograms.png, scatter.png, envelope.png into the folder.

    ``describe(metric) -> text``: the metric in words with its unit for the figures' labels (the plug-in's)."""
    text = summary_text(spec, runs, records, requires, worst_by, focus, default_focus)
    figures: list[Path] = []
    if plots:
        groups = group_by_variant(spec, finished_rows(runs, records))
        names = metric_columns(records[r.run_id] for r in runs if r.run_id in records)
        chosen = focus_metrics(names, requires, focus, default_focus)
        for fig in (
            plot_envelope(folder.path / "envelope.png", folder, groups),
            plot_histograms(folder.path / "histograms.png", names, groups, describe),
            plot_scatter(folder.path / "scatter.png", chosen, spec.sampled_names, groups, describe),
        ):
            if fig is not None:
                figures.append(fig)
        if figures:
            text += "\n## Figures\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in figures) + "\n"
    (folder.path / "summary.md").write_text(text, encoding="utf-8")
    return Summary(text, figures)
