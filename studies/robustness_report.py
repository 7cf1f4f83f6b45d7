"""``cosim robustness``: the whole box, the worst-case search, the margins, the noise study, the Theorem 1 check
and the settling bands, run and written to one Markdown report with its figures (nothing typed by hand), and the
short table of README's Results section.

Every campaign lives in its own folder under ``work`` and is continued when the command runs again with the same
sizes (an interrupted study picks up where it stopped); the margins and the noise runs are single runs redone
each time.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from campaigns.run import inputs_digest
from campaigns.spec import Variant

from . import box, margins
from .claims import TABLE4
from .robustness_metrics import PLUGIN_NAME
from .worstcase import Bound, SearchOptions, SearchSpec, run_worstcase

README_BEGIN = "<!-- robustness:begin (cosim robustness writes this table) -->"
README_END = "<!-- robustness:end -->"
LAWS_T4 = (("NTSM", "0", "ntsm"), ("FNTSM", "1", "fntsm"), ("IFNTSM", "2", "ifntsm"))


@dataclass(frozen=True)
class Sizes:
    """How big the study is (``--samples``, ``--evaluations``, ``--iterations``, ``--jobs``, ``--stop-time``)."""

    samples: int = 100
    evaluations: int = 2000
    iterations: int = 6
    jobs: int | None = None
    stop_time: float = 10.0
    seed: int = 1


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if v == math.inf:
        return "inf"
    return f"{v:.{digits}g}"


def _where(w: box.Worst) -> str:
    short = {"plant.k_I": "k_I", "plant.k_C": "k_C", "plant.dx_cg": "dx", "plant.dy_cg": "dy", "plant.dz_cg": "dz"}
    return ", ".join(f"{short[n]} {f:+.2f}" for n, f in w.where.items())


def box_section(rows: list[dict]) -> tuple[list[str], list[box.Worst]]:
    lines = ["## The whole box", ""]
    counts = box.status_counts(rows)
    n = len(rows)
    lines.append(
        f"{n} runs: the 32 corners and a Latin-hypercube sample of the interior, per law "
        f"({', '.join(f'{v}: ' + ', '.join(f'{c} {s}' for s, c in sorted(d.items())) for v, d in counts.items())})."
    )
    lines += [
        "Where: each coordinate as a fraction of its half-range (k_I, k_C: 0.3; dx, dy, dz: 10, 2, 2 % c_A); "
        "+-1.00 everywhere is a corner.",
        "",
    ]
    allw = []
    for metric, words in box.WORST_METRICS.items():
        lines += [
            f"**Worst {words}**",
            "",
            "| law | worst | where | corner worst | on a corner |",
            "|---|---|---|---|---|",
        ]
        for w in box.worst_cases(rows, metric):
            allw.append(w)
            lines.append(
                f"| {w.variant} | {_fmt(w.value)} | {_where(w)} | {_fmt(w.corner_worst)} | "
                f"{'yes' if w.on_corner else 'no'} |"
            )
        lines.append("")
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += [
            f"**Runs that did not complete** ({len(failed)}; not in the tables above, each is a loss of the loop "
            "or a numerical failure):",
            "",
            "| law | where | error |",
            "|---|---|---|",
        ]
        for r in failed:
            where = {n: float(r[n]) / h for n, h in box.HALF_RANGES.items()}
            w = box.Worst(r["variant"], "", math.nan, r["design"], int(r["run_id"]), where, math.nan)
            lines.append(f"| {r['variant']} | {_where(w)} | {r['error'].split('; ')[0][:160]} |")
        lines.append("")
    return lines, allw


def _paired_ratios(rows: list[dict], without: str, with_: str, metric: str) -> list[float]:
    """Per box point (same design and sample), ``metric`` without the observer over with it."""
    by = {(r["design"], r["sample"], r["variant"]): box.value(r, metric) for r in rows if r["status"] == "ok"}
    out = []
    for (design, sample, variant), v in by.items():
        w = by.get((design, sample, with_))
        if variant == without and w is not None and w > 0 and math.isfinite(v):
            out.append(v / w)
    return out


def claims_section(rows: list[dict], worst: list[box.Worst]) -> list[str]:
    """What the box says about the paper's claims (every sentence computed from the rows)."""
    lines = ["## What it means for the paper's claims", ""]
    peak = {w.variant: w for w in worst if w.metric == "peak_err_unc_deg"}
    for label, w in peak.items():
        same_sign = w.where["plant.k_I"] * w.where["plant.k_C"] > 0
        lines.append(
            f"- {label}: the worst peak error after the uncertainty, {_fmt(w.value)} deg, lies at {_where(w)} "
            f"({'a corner' if w.on_corner else 'not a corner'}; k_I and k_C of "
            f"{'the same sign, like the paper' if same_sign else 'opposite signs, which the paper never ran'})."
        )
        inner = [
            r for r in rows if r["variant"] == label and r["status"] == "ok" and not r["design"].startswith("corners")
        ]
        above = sum(box.value(r, "peak_err_unc_deg") > w.corner_worst for r in inner)
        lines.append(
            f"  Of {len(inner)} interior samples, {above} exceed the worst corner ({_fmt(w.corner_worst)} deg)"
            + (": the corners are not the worst case." if above else ": the sample finds nothing worse than a corner.")
        )
    for without, with_ in (("IFNTSM", "IFNTSM-ESO"), ("NTSM", "NTSM-ESO")):
        ratios = _paired_ratios(rows, without, with_, "peak_err_unc_deg")
        if ratios:
            lines.append(
                f"- The observer's gain on the peak error ({without} / {with_}, same box point): smallest "
                f"{min(ratios):.3g}x, median {float(np.median(ratios)):.3g}x over {len(ratios)} points "
                f"(the paper's claim, read as >= 5x, holds at {sum(r >= 5 for r in ratios)} of them)."
            )
    return [*lines, ""]


def theorem_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Theorem 1's condition",
        "",
        "Per run, `thm1_ratio` = max |D| x error_scale / epsilon over the three channels (D: the plant's lumped "
        "disturbance, eq. 16; error unit degrees, epsilon = 20): the condition epsilon_i > |d_i| holds for the "
        "measured D when the ratio is below 1. With the observer, `thm2_ratio` judges the estimation error "
        "|D - D_hat| (from 0.5 s after the onset) as Theorem 2 asks.",
        "",
        "| law | runs | thm1 holds | max thm1_ratio | thm2 holds | max thm2_ratio |",
        "|---|---|---|---|---|---|",
    ]
    for v in box.BOX_VARIANTS:
        ok = [r for r in rows if r["variant"] == v.label and r["status"] == "ok"]
        if not ok:
            continue
        t1 = [box.value(r, "thm1_ratio") for r in ok]
        t2 = [x for x in (box.value(r, "thm2_ratio") for r in ok) if not math.isnan(x)]
        h1 = sum(x < 1 for x in t1)
        h2 = f"{sum(x < 1 for x in t2)} / {len(t2)}" if t2 else "n/a"
        lines.append(
            f"| {v.label} | {len(ok)} | {h1} / {len(ok)} | {_fmt(max(t1))} | {h2} | {_fmt(max(t2)) if t2 else 'n/a'} |"
        )
    lines += [
        "",
        "Where the ratio exceeds 1 the theorem's sufficient condition does not hold for the measured "
        "disturbance, so it predicts nothing there (finite-time convergence is not guaranteed); the loop "
        "may still track, as the peak errors above show.",
        "",
    ]
    return lines


def settling_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Settling definitions",
        "",
        "Nominal plant (k_I = k_C = 0, no CG offset), no observer; settling from the 2 s step, in a 2 % and a 5 % "
        "band of the step (the paper states none).",
        "",
        "| law | channel | paper Table 4 [s] | 2 % band [s] | 5 % band [s] |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        for ch in ("theta", "phi"):
            paper = TABLE4[ch][2][r["key"]]
            lines.append(
                f"| {r['law']} | {ch} | {paper:.3f} | {_fmt(r.get(f'settling_{ch}'), 4)} | "
                f"{_fmt(r.get(f'settling_5pct_{ch}'), 4)} |"
            )
    return [*lines, ""]


def margin_section(ms: list[margins.Margin], noise: list[dict], iterations: int) -> list[str]:
    lines = [
        "## Margins",
        "",
        f"At the +30 % corner (k_I = k_C = 0.3, CG offset +(10, 2, 2) % c_A). A run fails when it does not "
        f"complete or its peak attitude error after the uncertainty exceeds {margins.BOUND_DEG:g} deg (the roll "
        f"command); bisection, {iterations} halvings (the margin is the last passing value).",
        "",
        "| law | quantity | passes up to | fails at |",
        "|---|---|---|---|",
    ]
    for m in ms:
        passing = f"{_fmt(m.passing, 4)} {m.unit}" if m.passing is not None else "fails already at the nominal value"
        failing = f"{_fmt(m.failing, 4)} {m.unit}" if m.failing is not None else "never (passes at the far end)"
        lines.append(f"| {m.variant} | {m.quantity} | {passing} | {failing} |")
    lines += [
        "",
        "## Sensor noise",
        "",
        "White noise of the stated std per 1 ms sample on every sensor channel (angles [rad], rates [rad/s]), "
        "seed 1, at the +30 % corner.",
        "",
        "| law | noise std | status | peak error [deg] | surface rate RMS [deg/s] | D_hat noise, pitch [rad/s2] |",
        "|---|---|---|---|---|---|",
    ]
    for r in noise:
        lines.append(
            f"| {r['variant']} | {r['noise_std']:g} | {r['status']} | {_fmt(r.get('peak_err_unc_deg'))} | "
            f"{_fmt(r.get('surface_rate_rms_deg_s'))} | {_fmt(r.get('eso_noise_theta', math.nan))} |"
        )
    return [*lines, ""]


def search_section(res) -> list[str]:
    return [
        "## Worst-case search",
        "",
        f"Differential evolution maximizing the peak attitude error after the uncertainty of IFNTSM-ESO over the "
        f"box ({res.evaluations} evaluations including the 32 corners, {res.failed} failed):",
        "",
        "```text",
        res.text(),
        "```",
        "",
    ]


def _figure(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(box.BOX_VARIANTS), figsize=(14, 3.4), sharey=True)
    for ax, v in zip(axes, box.BOX_VARIANTS, strict=True):
        ok = [r for r in rows if r["variant"] == v.label and r["status"] == "ok"]
        sc = ax.scatter(
            [float(r["plant.k_I"]) for r in ok],
            [float(r["plant.k_C"]) for r in ok],
            c=[box.value(r, "peak_err_unc_deg") for r in ok],
            s=12,
            cmap="viridis",
        )
        fig.colorbar(sc, ax=ax, label="peak error [deg]")
        ax.set_title(v.label)
        ax.set_xlabel("k_I [-]")
    axes[0].set_ylabel("k_C [-]")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def readme_table(worst: list[box.Worst], search, ms: list[margins.Margin], rows: list[dict] = ()) -> str:
    peak = {w.variant: w for w in worst if w.metric == "peak_err_unc_deg"}
    dm = {m.variant: m for m in ms if m.quantity.startswith("delay")}
    lines = [
        README_BEGIN,
        "",
        "Robustness over the whole box ([docs/robustness.md](docs/robustness.md), `cosim robustness`):",
        "",
        "| law | runs | did not complete | worst peak error after the uncertainty [deg] | on a corner | "
        "delay margin [s] |",
        "|---|---|---|---|---|---|",
    ]
    for label, w in peak.items():
        d = dm.get(label)
        mine = [r for r in rows if r["variant"] == label]
        failed = sum(r["status"] != "ok" for r in mine)
        lines.append(
            f"| {label} | {len(mine)} | {failed} | {_fmt(w.value)} | {'yes' if w.on_corner else 'no'} | "
            f"{_fmt(d.passing, 4) if d and d.passing is not None else 'n/a'} |"
        )
    if search is not None:
        lines += [
            "",
            f"Worst-case search (IFNTSM-ESO): {_fmt(search.worst_value)} deg against "
            f"{_fmt(search.corner_value)} deg at the worst corner.",
        ]
    return "\n".join([*lines, "", README_END])


def update_readme(readme: Path, table: str) -> None:
    """Replace the table between the markers (refuse when they are missing: the README is not rewritten)."""
    text = readme.read_text()
    pat = re.compile(re.escape(README_BEGIN) + ".*?" + re.escape(README_END), re.S)
    if not pat.search(text):
        raise FileNotFoundError(f"{readme}: no '{README_BEGIN}' marker; add the markers to the Results section")
    readme.write_text(pat.sub(lambda _: table, text))


def nominal_settling(runs: margins.Runs) -> list[dict]:
    nominal = {
        "plant.k_I": 0.0,
        "plant.k_C": 0.0,
        "plant.dx_cg": 0.0,
        "plant.dy_cg": 0.0,
        "plant.dz_cg": 0.0,
        "controller.use_eso": "false",
    }
    outs = runs.run([{**nominal, "controller.law": law} for _, law, _ in LAWS_T4])
    return [
        {"law": name, "key": key, **(o.get("metrics") or {})} for (name, _, key), o in zip(LAWS_T4, outs, strict=True)
    ]


def single_runs(ssp: str | Path, work: Path, sizes: Sizes):
    """Margins, noise runs and nominal settling; kept in ``work/single-*.json`` for the same SSP and sizes (a
    second ``cosim robustness`` rewrites the report without running them again)."""
    digest = inputs_digest(ssp)[:16]
    cache = work / f"single-{digest}-it{sizes.iterations}-{sizes.stop_time:g}s.json"
    if cache.is_file():
        d = json.loads(cache.read_text())
        return [margins.Margin(**m) for m in d["margins"]], d["noise"], d["nominal"]
    runs = margins.Runs(ssp, sizes.stop_time, sizes.jobs, margins.CORNER)
    variants = [Variant(v.label, v.params) for v in box.BOX_VARIANTS]
    ms = margins.margins(runs, variants, sizes.iterations)
    noise = margins.noise_runs(runs, variants)
    nominal = nominal_settling(margins.Runs(ssp, sizes.stop_time, sizes.jobs))
    work.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".tmp")
    tmp.write_text(json.dumps({"margins": [asdict(m) for m in ms], "noise": noise, "nominal": nominal}, default=float))
    tmp.replace(cache)
    return ms, noise, nominal


def _cpu(*folders: Path) -> float:
    """Sum of the ``cpu_time`` [s] of the runs of campaign folders (their ``timings.csv``)."""
    total = 0.0
    for f in folders:
        with open(f / "timings.csv", newline="") as fh:
            total += sum(float(r["cpu_time"] or 0.0) for r in csv.DictReader(fh))
    return total


def run_report(
    ssp: str | Path, work: Path, docs: Path, sizes: Sizes, readme: Path | None = None, progress=None, log=print
) -> Path:
    """Run everything (continuing campaigns found in ``work``) and write ``docs/robustness.md``."""
    t0 = time.perf_counter()
    # one folder per size, so that a bigger study continues the corners and never clashes with a smaller one
    corners_dir = work / f"corners-{sizes.stop_time:g}s"
    interior_dir = work / f"interior-{sizes.samples}-seed{sizes.seed}-{sizes.stop_time:g}s"
    box.run_box(ssp, corners_dir, box.corner_spec(sizes.stop_time), sizes.jobs, progress)
    log(f"box corners done ({time.perf_counter() - t0:.0f} s)")
    box.run_box(ssp, interior_dir, box.interior_spec(sizes.samples, sizes.seed, sizes.stop_time), sizes.jobs, progress)
    log(f"box interior done ({time.perf_counter() - t0:.0f} s)")
    rows = box.read_rows(corners_dir / "runs.csv", interior_dir / "runs.csv")
    search = None
    if sizes.evaluations > 0:
        bounds = tuple(Bound(n, -h, h) for n, h in box.HALF_RANGES.items())
        spec = SearchSpec(
            "peak_err_unc_deg",
            bounds,
            evaluations=sizes.evaluations,
            seed=sizes.seed,
            corners=True,
            params=box.BOX_VARIANTS[0].params,
            stop_time=sizes.stop_time,
            metrics=PLUGIN_NAME,
        )
        folder = work / f"worstcase-{sizes.evaluations}-seed{sizes.seed}-{sizes.stop_time:g}s"
        search = run_worstcase(
            ssp,
            spec,
            folder,
            SearchOptions(
                jobs=sizes.jobs,
                resume=(folder / "search.json").is_file(),
                compare=str(interior_dir),
                compare_variant="IFNTSM-ESO",
            ),
        )
        log(f"worst-case search done ({time.perf_counter() - t0:.0f} s)")
    ms, noise, nominal = single_runs(ssp, work, sizes)
    log(f"margins, noise and settling done ({time.perf_counter() - t0:.0f} s)")
    box_lines, worst = box_section(rows)
    fig = _figure(rows, docs / "figures" / "robustness" / "box_peak_error.png")
    wall = time.perf_counter() - t0
    cmd = (
        f"cosim robustness {Path(ssp).name} --samples {sizes.samples} --evaluations {sizes.evaluations} "
        f"--iterations {sizes.iterations} --stop-time {sizes.stop_time:g}"
    )
    lines = [
        "# Robustness over the whole uncertainty box",
        "",
        f"Generated by `{cmd}` (this invocation: {wall:.0f} s of wall time on "
        f"{sizes.jobs or 'all usable'} cores, continuing the campaigns and reusing the single runs stored in its "
        f"work folder; the box's runs took {_cpu(corners_dir, interior_dir):.0f} s of CPU in all, summed from their "
        "`timings.csv`). "
        f"{sizes.stop_time:g} s runs: the pulse 2-8 s, the uncertainty from 5 s. Angles in degrees.",
        "",
        *box_lines,
        f"![peak error over k_I, k_C]({fig.relative_to(docs).as_posix()})",
        "",
    ]
    if search is not None:
        lines += search_section(search)
    lines += claims_section(rows, worst) + theorem_section(rows)
    lines += margin_section(ms, noise, sizes.iterations) + settling_section(nominal)
    out = docs / "robustness.md"
    out.write_text("\n".join(lines).rstrip() + "\n")
    if readme is not None:
        update_readme(readme, readme_table(worst, search, ms, rows))
    return out
