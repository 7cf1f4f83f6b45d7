"""``cosim robustness``: the whole box for IFNTSM, FNTSM and NTSM each with and without the observer, the
worst-case search, the Theorem 1 check, how FNTSM compares with the other two laws, the margins, the noise study
and the settling bands, run and written to one Markdown report with its figures (nothing typed by hand), and the
short table of README's Results section.

Every campaign lives in its own folder under ``work``, named by its sizes and the variants, and is continued when
the command runs again with the same sizes (an interrupted study picks up where it stopped); the margins, noise
and settling runs are kept in one ``single-*.json`` per SSP, variants and sizes and not run again.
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
    for law, _ in box.LAWS:
        without, with_ = box.variant_label(law, False), box.variant_label(law, True)
        ratios = _paired_ratios(rows, without, with_, "peak_err_unc_deg")
        if ratios:
            lines.append(
                f"- The observer's gain on the peak error ({without} / {with_}, same box point): smallest "
                f"{min(ratios):.3g}x, median {float(np.median(ratios)):.3g}x over {len(ratios)} points "
                f"(the paper's claim, read as >= 5x, holds at {sum(r >= 5 for r in ratios)} of them)."
            )
    return [*lines, ""]


def _order(values: dict[str, float], higher_better: bool) -> str:
    """The laws best first, equal values joined by ``=`` (every value finite)."""
    ranked = sorted(values, key=lambda k: -values[k] if higher_better else values[k])
    out = ranked[0]
    for prev, law in zip(ranked[:-1], ranked[1:], strict=True):
        out += (" = " if values[law] == values[prev] else ", ") + law
    return out


def _rank_row(quantity: str, values: dict[str, float], higher_better: bool = False) -> tuple[str, str | None]:
    """A row of the law comparison (``values``: law label -> value) and where FNTSM stands in it: ``"better"``
    (than both other laws), ``"worse"`` (than both) or ``"between"`` (ties included); ``None`` when a law has no
    value."""
    cells = " | ".join(_fmt(values.get(law), 4) for law, _ in box.LAWS)
    if not all(math.isfinite(values.get(law, math.nan)) for law, _ in box.LAWS):
        return f"| {quantity} | {cells} | n/a |", None
    sign = -1.0 if higher_better else 1.0  # smaller signed value is better
    f = sign * values["FNTSM"]
    others = [sign * values[law] for law, _ in box.LAWS if law != "FNTSM"]
    place = "better" if all(f < o for o in others) else "worse" if all(f > o for o in others) else "between"
    return f"| {quantity} | {cells} | {_order(values, higher_better)} |", place


def _per_law(by_variant: dict[str, float], eso: bool) -> dict[str, float]:
    return {law: by_variant.get(box.variant_label(law, eso), math.nan) for law, _ in box.LAWS}


def _paired_order(rows: list[dict], eso: bool, metric: str) -> tuple[int, int, float, float]:
    """Over the box points where all three laws completed: ``(points, points where FNTSM's metric lies between
    IFNTSM's and NTSM's (ends included), median FNTSM / IFNTSM, median NTSM / FNTSM)``."""
    labels = [box.variant_label(law, eso) for law in ("IFNTSM", "FNTSM", "NTSM")]
    by = {(r["design"], r["sample"], r["variant"]): box.value(r, metric) for r in rows if r["status"] == "ok"}
    points = {(d, s) for d, s, v in by if v == labels[1]}
    triples = [tuple(by.get((d, s, lab), math.nan) for lab in labels) for d, s in sorted(points)]
    triples = [t for t in triples if all(math.isfinite(x) for x in t)]
    between = sum(min(i, n) <= f <= max(i, n) for i, f, n in triples)
    r1 = [f / i for i, f, n in triples if i > 0]
    r2 = [n / f for i, f, n in triples if f > 0]
    return len(triples), between, _median(r1), _median(r2)


def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else math.nan


def _num(v: object) -> float:
    """A metric or margin as a float (``nan`` for ``None`` or empty)."""
    return math.nan if v in (None, "") else float(v)


def law_section(rows: list[dict], worst: list[box.Worst], ms: list[margins.Margin], nominal: list[dict]) -> list[str]:
    """``## How FNTSM compares``: the three laws side by side, FNTSM's place in each row and the verdict."""
    peak = {w.variant: w.value for w in worst if w.metric == "peak_err_unc_deg"}
    failed = {v.label: sum(r["status"] != "ok" for r in rows if r["variant"] == v.label) for v in box.BOX_VARIANTS}
    margin = {(m.variant, m.quantity): m.passing for m in ms}
    settle = {r["law"]: r for r in nominal}
    table, ranks = [], []
    for eso in (False, True):
        words = "with the observer" if eso else "without the observer"
        entries = [
            (f"worst peak error after the uncertainty [deg], {words}", _per_law(peak, eso), False),
            (f"runs that did not complete, {words}", _per_law(failed, eso), False),
            (
                f"delay margin [s], {words}",
                _per_law({v: margin.get((v, "delay margin (plant.delay_act)")) for v in failed}, eso),
                True,
            ),
            (
                f"lowest inertia model scale that passes [-], {words}",
                _per_law({v: margin.get((v, "inertia model scale, lower")) for v in failed}, eso),
                False,
            ),
        ]
        for quantity, values, higher in entries:
            line, rank = _rank_row(quantity, {k: _num(v) for k, v in values.items()}, higher)
            table.append(line)
            ranks.append((quantity, rank))
    for ch in ("theta", "phi"):
        values = {law: _num(settle.get(law, {}).get(f"settling_{ch}")) for law, _ in box.LAWS}
        quantity = f"settling, 2 % band, {ch}, nominal plant [s]"
        line, rank = _rank_row(quantity, values)
        table.append(line)
        ranks.append((quantity, rank))
    lines = [
        "## How FNTSM compares",
        "",
        "FNTSM is the surface (12) with gamma = 0 (the controller's `law` 1; Table 3's FNTSM row, whose m and n then "
        "play no part), with the reaching law (14) and every gain shared with IFNTSM and NTSM. Per row, the order "
        "puts the best law first (smaller is better except the delay margin).",
        "",
        "| quantity | IFNTSM | FNTSM | NTSM | order, best first |",
        "|---|---|---|---|---|",
        *table,
        "",
    ]
    known = [r for _, r in ranks if r is not None]

    def which(place: str) -> str:
        names = [q for q, r in ranks if r == place]
        return f"{len(names)}" + (f" ({'; '.join(names)})" if names else "")

    lines.append(
        f"- In short: of the {len(known)} rows where every law has a value, FNTSM lies between IFNTSM and NTSM "
        f"(ties included) in {known.count('between')}, does better than both in {which('better')} and worse than "
        f"both in {which('worse')}."
    )
    for eso in (False, True):
        n, between, r1, r2 = _paired_order(rows, eso, "peak_err_unc_deg")
        if n:
            where = f"{'with' if eso else 'without'} the observer, {n} point{'s' if n != 1 else ''}"
            lines.append(
                f"- Point by point over the box ({where} where all three completed): FNTSM's peak error after the "
                f"uncertainty lies between IFNTSM's and NTSM's at {between}; median ratio FNTSM / IFNTSM "
                f"{r1:.3g}x, NTSM / FNTSM {r2:.3g}x."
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

    fig, axes = plt.subplots(2, len(box.LAWS), figsize=(12, 6.4), sharex=True, sharey=True, squeeze=False)
    for col, (law, _) in enumerate(box.LAWS):
        for row, eso in enumerate((True, False)):
            ax, label = axes[row][col], box.variant_label(law, eso)
            ok = [r for r in rows if r["variant"] == label and r["status"] == "ok"]
            sc = ax.scatter(
                [float(r["plant.k_I"]) for r in ok],
                [float(r["plant.k_C"]) for r in ok],
                c=[box.value(r, "peak_err_unc_deg") for r in ok],
                s=12,
                cmap="viridis",
            )
            fig.colorbar(sc, ax=ax, label="peak error [deg]")
            ax.set_title(label)
        axes[-1][col].set_xlabel("k_I [-]")
    for row in axes:
        row[0].set_ylabel("k_C [-]")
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
    """Margins, noise runs and nominal settling, and what they cost (``{"runs": n, "cpu_time": s}``); kept in
    ``work/single-*.json`` for the same SSP, variants and sizes (a second ``cosim robustness`` rewrites the report
    without running them again)."""
    digest = inputs_digest(ssp)[:16]
    cache = work / f"single-{digest}-{box.variants_tag()}-it{sizes.iterations}-{sizes.stop_time:g}s.json"
    if cache.is_file():
        d = json.loads(cache.read_text())
        return [margins.Margin(**m) for m in d["margins"]], d["noise"], d["nominal"], d.get("cost", {})
    runs = margins.Runs(ssp, sizes.stop_time, sizes.jobs, margins.CORNER)
    variants = [Variant(v.label, v.params) for v in box.BOX_VARIANTS]
    with runs.executor:  # one set of workers for every bisection batch (not one per batch)
        ms = margins.margins(runs, variants, sizes.iterations)
        noise = margins.noise_runs(runs, variants)
    nominal_runs = margins.Runs(ssp, sizes.stop_time, sizes.jobs)
    with nominal_runs.executor:
        nominal = nominal_settling(nominal_runs)
    cost = {"runs": runs.count + nominal_runs.count, "cpu_time": runs.cpu_time + nominal_runs.cpu_time}
    work.mkdir(parents=True, exist_ok=True)
    d = {"margins": [asdict(m) for m in ms], "noise": noise, "nominal": nominal, "cost": cost}
    tmp = cache.with_suffix(".tmp")
    tmp.write_text(json.dumps(d, default=float))
    tmp.replace(cache)
    return ms, noise, nominal, cost


def _cpu(*folders: Path) -> float:
    """Sum of the ``cpu_time`` [s] of the runs of campaign folders (their ``timings.csv``)."""
    total = 0.0
    for f in folders:
        with open(f / "timings.csv", newline="") as fh:
            total += sum(float(r["cpu_time"] or 0.0) for r in csv.DictReader(fh))
    return total


def _journal_cpu(folder: Path) -> float:
    """Sum of the ``cpu_time`` [s] of the evaluations journaled in a worst-case search folder."""
    total = 0.0
    with open(folder / "journal.jsonl", encoding="utf-8") as fh:
        for line in fh:
            try:
                total += float(json.loads(line).get("cpu_time") or 0.0)
            except ValueError:  # a line cut by an interruption (the search ran it again)
                continue
    return total


def planned_runs(sizes: Sizes) -> dict[str, int]:
    """How many runs the study makes from scratch: ``box`` (every variant at the corners and the interior
    samples), ``search`` (the corners and the differential evolution's budget, :func:`studies.worstcase.de_plan`),
    ``single`` (at most: the three bisections of every variant, ``2 + iterations`` runs each, the noise runs and
    the nominal settling of the three laws)."""
    from .worstcase import de_plan

    nv, n = len(box.BOX_VARIANTS), len(box.HALF_RANGES)
    search = 0
    if sizes.evaluations > 0:
        popsize, maxiter = de_plan(sizes.evaluations, n)
        search = box.CORNERS + popsize * n * (maxiter + 1)
    single = 3 * nv * (2 + sizes.iterations) + nv * len(margins.NOISE_LEVELS) + len(LAWS_T4)
    return {"box": nv * (box.CORNERS + sizes.samples), "search": search, "single": single}


def _search(ssp: str | Path, work: Path, sizes: Sizes, interior_dir: Path):
    """The worst-case search of IFNTSM-ESO over the box (continued when its folder exists); ``None`` without."""
    if sizes.evaluations <= 0:
        return None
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
    options = SearchOptions(
        jobs=sizes.jobs,
        resume=(folder / "search.json").is_file(),
        compare=str(interior_dir),
        compare_variant=box.BOX_VARIANTS[0].label,
    )
    return run_worstcase(ssp, spec, folder, options)


def _header(ssp: str | Path, sizes: Sizes, wall: float, rows: list[dict], cpu: dict[str, float], search, single):
    """The report's first lines: the command, its sizes and what it cost (``cpu``: part -> CPU seconds)."""
    cmd = (
        f"cosim robustness {Path(ssp).name} --samples {sizes.samples} --evaluations {sizes.evaluations} "
        f"--iterations {sizes.iterations} --stop-time {sizes.stop_time:g}"
    )
    counts = {"box": len(rows), "search": search.evaluations if search is not None else 0}
    counts["single"] = single.get("runs")
    parts = [
        f"{counts['box']} in the box ({len(box.BOX_VARIANTS)} variants x ({box.CORNERS} corners + {sizes.samples} "
        "interior samples))",
        f"{counts['search']} of the worst-case search",
        f"{counts['single'] if counts['single'] is not None else 'n/a'} single runs (margins, noise, settling)",
    ]
    known = [k for k in counts if counts[k] is not None and k in cpu]
    runs, seconds = sum(counts[k] for k in known), sum(cpu[k] for k in known)
    per_run = f", {seconds / runs:.2f} s of CPU per run" if runs else ""
    return [
        "# Robustness over the whole uncertainty box",
        "",
        f"Generated by `{cmd}` (this invocation: {wall:.0f} s of wall time on "
        f"{sizes.jobs or 'all usable'} cores, continuing the campaigns and reusing the single runs stored in its "
        f"work folder). Runs: {', '.join(parts)}; they took {seconds:.0f} s of CPU in all{per_run} (each run's "
        "process time, summed from the campaigns' `timings.csv`, the search's journal and the single runs). "
        f"{sizes.stop_time:g} s runs: the pulse 2-8 s, the uncertainty from 5 s. Angles in degrees.",
        "",
    ]


def run_report(
    ssp: str | Path, work: Path, docs: Path, sizes: Sizes, readme: Path | None = None, progress=None, log=print
) -> Path:
    """Run everything (continuing campaigns found in ``work``) and write ``docs/robustness.md``."""
    t0 = time.perf_counter()
    # one folder per size and set of variants, so that a bigger study continues the corners and never clashes
    # with a smaller one or one of other laws
    tag = box.variants_tag()
    corners_dir = work / f"corners-{sizes.stop_time:g}s-{tag}"
    interior_dir = work / f"interior-{sizes.samples}-seed{sizes.seed}-{sizes.stop_time:g}s-{tag}"
    box.run_box(ssp, corners_dir, box.corner_spec(sizes.stop_time), sizes.jobs, progress)
    log(f"box corners done ({time.perf_counter() - t0:.0f} s)")
    box.run_box(ssp, interior_dir, box.interior_spec(sizes.samples, sizes.seed, sizes.stop_time), sizes.jobs, progress)
    log(f"box interior done ({time.perf_counter() - t0:.0f} s)")
    rows = box.read_rows(corners_dir / "runs.csv", interior_dir / "runs.csv")
    search = _search(ssp, work, sizes, interior_dir)
    if search is not None:
        log(f"worst-case search done ({time.perf_counter() - t0:.0f} s)")
    ms, noise, nominal, single = single_runs(ssp, work, sizes)
    log(f"margins, noise and settling done ({time.perf_counter() - t0:.0f} s)")
    cpu = {"box": _cpu(corners_dir, interior_dir)}
    if search is not None:
        cpu["search"] = _journal_cpu(search.folder)
    if "cpu_time" in single:
        cpu["single"] = single["cpu_time"]
    box_lines, worst = box_section(rows)
    fig = _figure(rows, docs / "figures" / "robustness" / "box_peak_error.png")
    lines = _header(ssp, sizes, time.perf_counter() - t0, rows, cpu, search, single)
    lines += [*box_lines, f"![peak error over k_I, k_C]({fig.relative_to(docs).as_posix()})", ""]
    if search is not None:
        lines += search_section(search)
    lines += claims_section(rows, worst) + law_section(rows, worst, ms, nominal) + theorem_section(rows)
    lines += margin_section(ms, noise, sizes.iterations) + settling_section(nominal)
    out = docs / "robustness.md"
    out.write_text("\n".join(lines).rstrip() + "\n")
    if readme is not None:
        update_readme(readme, readme_table(worst, search, ms, rows))
    return out
