"""The numbers of a campaign summary: runs grouped by variant, metric values, percentiles, requirement pass rates.

Statistics are over the runs with status ``ok``; a requirement counts every run of the variant, a failed run
or a missing/NaN value never meeting it. Percentiles are sample values (``numpy.percentile(...,
method="inverted_cdf")``): no interpolation, so a response that never settles (``inf``) shows as ``inf`` rather
than as a made-up number.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .spec import CampaignSpec, Requirement, RunSpec

PERCENTILES = (5, 50, 95)
WORST = 5


@dataclass(frozen=True)
class Row:
    """One finished run: its spec, status, error text and metrics (``name -> float``)."""

    run: RunSpec
    status: str
    error: str
    metrics: dict


def finished_rows(runs: Sequence[RunSpec], records: dict[int, dict]) -> list[Row]:
    """The runs that have a journal record, in the order of ``runs``."""
    out = []
    for r in runs:
        rec = records.get(r.run_id)
        if rec is not None:
            out.append(Row(r, rec["status"], rec["error"], rec.get("metrics") or {}))
    return out


def group_by_variant(spec: CampaignSpec, rows: Sequence[Row]) -> dict[str, list[Row]]:
    """``variant label -> rows``, variants in the spec's order."""
    return {v.label: [r for r in rows if r.run.variant == v.label] for v in spec.variants}


def focus_metrics(
    names: Sequence[str],
    requires: Sequence[Requirement],
    chosen: Sequence[str] = (),
    default: Callable[[Sequence[str]], Sequence[str]] | None = None,
) -> list[str]:
    """The metrics shown in scatter plots and comparisons: chosen, else required, else the plug-in's
    ``default(names)`` (:meth:`campaigns.metrics.MetricsPlugin.default_focus`), else the first two."""
    picked = list(dict.fromkeys([*chosen, *(q.metric for q in requires)]))
    if not picked and default is not None:
        picked = list(default(names))
    return [m for m in picked if m in names] or list(names[:2])


def ok_values(rows: Sequence[Row], metric: str) -> np.ndarray:
    """Values of ``metric`` over the ok runs that have it (NaN and missing left out), shape (n,)."""
    vals = [r.metrics.get(metric) for r in rows if r.status == "ok"]
    return np.array([v for v in vals if v is not None and not math.isnan(v)], dtype=float)


def percentiles(x: np.ndarray, qs: Sequence[float]) -> list[float]:
    """Sample percentiles ``qs`` [%] of ``x`` (values of ``x``, never interpolated)."""
    return [float(np.percentile(x, q, method="inverted_cdf")) for q in qs]


def worst_rows(rows: Sequence[Row], key: str, descending: bool) -> list[Row]:
    """The :data:`WORST` ok runs by ``key`` (largest first when ``descending``), ties by run_id."""
    ok = [r for r in rows if r.status == "ok" and r.metrics.get(key) is not None and not math.isnan(r.metrics[key])]
    ok.sort(key=lambda r: (-r.metrics[key] if descending else r.metrics[key], r.run.run_id))
    return ok[:WORST]


def requirement_rates(requires: Sequence[Requirement], rows: Sequence[Row]) -> tuple[list[int], int]:
    """Runs meeting each requirement, and all of them."""
    each = [sum(r.status == "ok" and q.met(r.metrics.get(q.metric)) for r in rows) for q in requires]
    every = sum(r.status == "ok" and all(q.met(r.metrics.get(q.metric)) for q in requires) for r in rows)
    return each, every


def pass_rates(
    spec: CampaignSpec, runs: Sequence[RunSpec], records: dict[int, dict], requires: Sequence[Requirement]
) -> dict[str, tuple[list[int], int, int]]:
    """Per variant: runs meeting each requirement, runs meeting all, runs of the variant."""
    out = {}
    for label, rs in group_by_variant(spec, finished_rows(runs, records)).items():
        each, every = requirement_rates(requires, rs)
        out[label] = (each, every, len(rs))
    return out
