"""The whole uncertainty box (``cosim robustness``): k_I, k_C in [-0.3, 0.3] independently and each CG offset
component over +-(10, 2, 2) % of c_A in both directions, for the three laws of Table 3 (IFNTSM, eq. 12; FNTSM,
eq. 12 with gamma = 0, the controller's ``law`` 1; NTSM, eq. 11; each with the reaching law 14) each with and
without the observer (laws 20 and 15). Two campaigns on the same variants: every corner (a sweep, 2**5 points) and
a Latin-hypercube sample of the interior (a Monte Carlo). :func:`worst_cases` finds, per metric and law, the worst
run and where in the box it lies (each coordinate as a fraction of its half-range: -1 and +1 are the faces).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

from campaigns.run import CampaignOptions, CampaignResult, Progress, run_campaign
from campaigns.spec import CampaignSpec, Distribution, GridAxis, Variant

from .robustness import C_A
from .robustness_metrics import PLUGIN_NAME

LAWS = (("IFNTSM", "2"), ("FNTSM", "1"), ("NTSM", "0"))  # label -> controller.law (eqs. 12, 12 with gamma = 0, 11)


def variant_label(law: str, eso: bool) -> str:
    """The box variant of ``law`` (a label of :data:`LAWS`) with (law 20) or without (law 15) the observer."""
    return f"{law}-ESO" if eso else law


BOX_VARIANTS = (  # IFNTSM-ESO first: the worst-case search's law
    Variant("IFNTSM-ESO", (("controller.law", "2"), ("controller.use_eso", "true"))),
    Variant("IFNTSM", (("controller.law", "2"), ("controller.use_eso", "false"))),
    Variant("FNTSM-ESO", (("controller.law", "1"), ("controller.use_eso", "true"))),
    Variant("FNTSM", (("controller.law", "1"), ("controller.use_eso", "false"))),
    Variant("NTSM-ESO", (("controller.law", "0"), ("controller.use_eso", "true"))),
    Variant("NTSM", (("controller.law", "0"), ("controller.use_eso", "false"))),
)
HALF_RANGES = {  # name -> half-range in SI units (Section 4's box, both signs)
    "plant.k_I": 0.3,
    "plant.k_C": 0.3,
    "plant.dx_cg": 0.10 * C_A,
    "plant.dy_cg": 0.02 * C_A,
    "plant.dz_cg": 0.02 * C_A,
}
# metric of the worst-case tables -> what it is (display units)
WORST_METRICS = {
    "peak_err_unc_deg": "peak attitude error after the uncertainty [deg]",
    "peak_deflection_deg": "peak surface deflection [deg]",
    "saturation_time": "time at a deflection limit [s]",
}
CORNERS = 2 ** len(HALF_RANGES)  # corners of the box: 32


def variants_tag(variants: tuple[Variant, ...] = BOX_VARIANTS) -> str:
    """8 hex digits of the variants' labels and values: names the campaign folders and the single runs' cache, so
    that a work folder of another set of laws is never continued with this one."""
    text = json.dumps([[v.label, [list(p) for p in v.params]] for v in variants])
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def corner_spec(stop_time: float = 10.0, params: tuple[tuple[str, str], ...] = ()) -> CampaignSpec:
    """Every corner of the box (:data:`CORNERS` points) for each variant (a sweep)."""
    grid = tuple(GridAxis(n, (-h, h)) for n, h in HALF_RANGES.items())
    return CampaignSpec(
        "sweep", grid=grid, variants=BOX_VARIANTS, params=params, stop_time=stop_time, metrics=PLUGIN_NAME
    )


def interior_spec(
    samples: int, seed: int = 1, stop_time: float = 10.0, params: tuple[tuple[str, str], ...] = ()
) -> CampaignSpec:
    """A Latin-hypercube sample of ``samples`` points of the box for each variant (a Monte Carlo)."""
    dists = tuple(Distribution(n, "uniform", -h, h) for n, h in HALF_RANGES.items())
    return CampaignSpec(
        "montecarlo",
        distributions=dists,
        samples=samples,
        seed=seed,
        method="lhs",
        variants=BOX_VARIANTS,
        params=params,
        stop_time=stop_time,
        metrics=PLUGIN_NAME,
    )


def run_box(
    ssp: str | Path, out: Path, spec: CampaignSpec, jobs: int | None, progress: Progress | None = None
) -> CampaignResult:
    """Run (or continue: same spec in ``out``) one box campaign; figures off (the report draws its own)."""
    resume = (out / "spec.json").is_file()
    options = CampaignOptions(
        jobs=jobs,
        resume=resume,
        plots=False,
        worst_by="peak_err_unc_deg",
        focus=tuple(WORST_METRICS),
        progress=progress,
    )
    return run_campaign(ssp, spec, out, options)


def read_rows(*tables: Path) -> list[dict]:
    """The rows of the campaigns' runs.csv, each tagged with ``design`` (the folder name)."""
    rows = []
    for table in tables:
        with open(table, newline="") as f:
            rows += [dict(r, design=table.parent.name) for r in csv.DictReader(f)]
    return rows


def value(row: dict, metric: str) -> float:
    """The metric of one row as a float (``nan`` when empty)."""
    v = row.get(metric, "")
    return float(v) if v not in ("", None) else math.nan


@dataclass(frozen=True)
class Worst:
    """The worst run of one variant for one metric, and where it lies (``where``: name -> fraction of the
    half-range, -1..1)."""

    variant: str
    metric: str
    value: float
    design: str
    run_id: int
    where: dict[str, float]
    corner_worst: float  # the worst over the corners only

    @property
    def on_corner(self) -> bool:
        return all(abs(abs(f) - 1.0) < 1e-9 for f in self.where.values())


def worst_cases(rows: list[dict], metric: str) -> list[Worst]:
    """Per variant (in :data:`BOX_VARIANTS` order), the worst ok run of ``metric`` over all rows."""
    out = []
    for v in BOX_VARIANTS:
        mine = [r for r in rows if r["variant"] == v.label and r["status"] == "ok"]
        mine = [r for r in mine if math.isfinite(value(r, metric)) or value(r, metric) == math.inf]
        if not mine:
            continue
        best = max(mine, key=lambda r: value(r, metric))
        corner = [value(r, metric) for r in mine if r["design"].startswith("corners")]
        where = {n: float(best[n]) / h for n, h in HALF_RANGES.items()}
        out.append(
            Worst(
                v.label,
                metric,
                value(best, metric),
                best["design"],
                int(best["run_id"]),
                where,
                max(corner) if corner else math.nan,
            )
        )
    return out


def status_counts(rows: list[dict]) -> dict[str, dict[str, int]]:
    """variant -> status -> runs."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        d = out.setdefault(r["variant"], {})
        d[r["status"]] = d.get(r["status"], 0) + 1
    return out
