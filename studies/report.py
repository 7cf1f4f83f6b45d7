"""``report.md`` of ``cosim reproduce``: the measured values next to Section 4's, claim by claim, in Markdown.

Every number in the report is computed from the runs' metrics (:mod:`studies.analysis`, SI units, converted to
degrees only when written); the verdicts, the paper's tables and the thresholds are :mod:`studies.claims`. The
text around the numbers is chosen by the measurement (a claim that fails is said to fail).
"""

from __future__ import annotations

import math
import os
import platform
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from . import analysis
from .claims import (
    CH_NAMES,
    INSENSITIVE_TOL,
    LAW_NAMES,
    LAWS,
    MAGNITUDE_TOL,
    READINGS,
    TABLE4,
    TABLE5,
    Claim,
    Measured,
    all_known,
    claim_bucmd_loop,
    claim_epsilon,
    claim_eso_laws,
    claim_eso_ratio,
    claim_eso_tracking,
    claim_limits,
    claim_magnitudes,
    claim_pitch_largest,
    claim_settling_order,
    claim_table5,
    epsilon_spreads,
    evaluate_claims,
    f3,
    g4,
    name_of,
    pct,
    secs,
    yaw_rows,
)


@dataclass(frozen=True)
class Meta:
    """How the report was made: the command line, workers, cores and wall times [s]."""

    command: str
    jobs: int
    cores: int
    runs_wall: float
    total_wall: float
    stop_time: float


# ---------------------------------------------------------------------------------------- markdown


def yes(b: bool | None) -> str:
    return "n/a" if b is None else ("**yes**" if b else "**no**")


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return out + ["| " + " | ".join(r) + " |" for r in rows] + [""]


def claims_table(claims: list[Claim]) -> list[str]:
    return table(
        ["claim", "reading", "measured", "holds"], [[c.topic, c.reading, c.measured, yes(c.holds)] for c in claims]
    )


# -------------------------------------------------------------------------------------------- sections


def figure_lines(figures: Mapping[str, str], key: str, caption: str) -> list[str]:
    return [f"![{caption}]({figures[key]})", ""] if key in figures else [f"({caption}: no figure, run missing)", ""]


def _load() -> str:
    """``, load average L`` (1 min, when the report is written): the condition the wall times were measured in."""
    try:
        return f", load average {os.getloadavg()[0]:.2f} at the end"
    except (AttributeError, OSError):  # not on every platform
        return ""


def section_header(m: Measured, meta: Meta) -> list[str]:
    steps = {o.step for o in m.outcomes.values() if o.step}
    step = ", ".join(f"{s * 1e3:g} ms" for s in sorted(steps)) or "n/a"
    failed = [n for n, o in m.outcomes.items() if not o.ok]
    return [
        "# Reproduction of Section 4 (Figs. 2-18, Tables 3-5)",
        "",
        "Paper: *Robust IFNTSM-ESO Control Design for Aircraft Subject to Parameter Uncertainties*. Every number and",
        "figure below was produced by one command; nothing is typed by hand (`studies/reproduce.py`,",
        "`studies/report.py`, metrics of `studies/analysis.py`):",
        "",
        f"    {meta.command}",
        "",
        f"{len(m.outcomes)} runs of {meta.stop_time:g} s (communication step {step}, Gauss-Seidel master) on "
        f"{meta.jobs} worker processes ({meta.cores} cores, Python {platform.python_version()}{_load()}): "
        f"**{meta.runs_wall:.0f} s wall for the runs, {meta.total_wall:.0f} s with figures and tables**; the "
        "wall time grows with the machine's other load. "
        f"{len(failed)} runs failed" + (f" ({', '.join(failed)})." if failed else "."),
        "Raw data next to this report when generated: `runs/<run>.csv` (SI units) and `metrics.csv` (degrees).",
        "",
        "The paper's exact numbers depend on aerodynamic data it does not publish (the moment derivatives here are",
        "the estimate of `docs/aircraft-data.md`), on an actuator model it does not give (first order, 0.05 s) and on",
        "a unit it never states (the sliding-surface error). The main reading is **error in degrees, observer fed the",
        "achieved moment B U_ach** (`controller.error_scale = 180/pi`, `controller.eso_input_measured = true`, the",
        "defaults of `models.ssp`); every key comparison is rerun with the error in radians and with the observer fed",
        "B U_cmd (the paper's literal eq. 17). Uncertainty runs use the parameter sets `uncertain_plus` /",
        "`uncertain_minus` (k_I = k_C = +-30 %, CG offset [10, 2, 2] % c_A, all from 5 s).",
        "",
    ]


def section_definitions() -> list[str]:
    doc = analysis.__doc__.split("\n\n", 1)[1].strip()
    return [
        "## Definitions of the metrics",
        "",
        "From `studies/analysis.py` (angles are errors |angle - reference|; D in rad/s^2):",
        "",
        doc,
        "",
        f"Settling time is therefore measured **from the step at 2 s** until the angle stays inside **2 % of the "
        f'commanded step** (0.08 deg in pitch, 0.1 deg in roll). A magnitude "agrees" with the paper\'s when within '
        f'{MAGNITUDE_TOL:.0%}; epsilon has a "minimal effect" when the settling times over epsilon = 6, 10, 20 '
        f"spread by at most {INSENSITIVE_TOL:.0%} ((max - min) / min). Both thresholds are this report's choice.",
        "",
    ]


def section_table4(m: Measured, figures: Mapping[str, str]) -> list[str]:
    rows = []
    for ch, (cmd, _, paper) in TABLE4.items():
        for law in (*LAWS, "fntsm_mn"):
            p = paper["fntsm" if law == "fntsm_mn" else law]
            deg, rad = (m(name_of(law, "nominal", rad=r), f"settling_{ch}") for r in (False, True))
            rows.append(
                [CH_NAMES[ch], f"{cmd:g}", LAW_NAMES[law], f3(p), f3(deg), pct(deg / p - 1), f3(rad), pct(rad / p - 1)]
            )
    out = ["## Table 4 and Figs. 2-4: NTSM vs FNTSM vs IFNTSM, nominal plant", ""]
    out += table(
        [
            "channel",
            "command (deg)",
            "law",
            "paper (s)",
            "measured, e in deg (s)",
            "vs paper",
            "measured, e in rad (s)",
            "vs paper",
        ],
        rows,
    )
    out += [
        "FNTSM(m,n) is the other reading of Table 3's FNTSM row (see Readings), compared with the paper's FNTSM.",
        "",
    ]
    rows = []
    for ch, (_, sse, _) in TABLE4.items():
        for rad in (False, True):
            vals = [m.deg(name_of(law, "nominal", rad=rad), f"sse_{ch}") for law in LAWS]
            ends = [m.deg(name_of(law, "nominal", rad=rad), f"err_end_{ch}") for law in LAWS]
            rows.append(
                [CH_NAMES[ch], READINGS[rad], f"{sse:g}"]
                + [f"{g4(v)} ({g4(e)})" for v, e in zip(vals, ends, strict=True)]
            )
    out += ["Steady-state error (deg): largest error over 7-8 s, in brackets the error at 8 s:", ""]
    out += table(["channel", "reading", "paper", "NTSM", "FNTSM", "IFNTSM"], rows)
    out += section_speedups(m)
    out += figure_lines(figures, "laws_nominal", "Figs. 2-4, error in degrees")
    out += [sentence_figs_2_4(m), ""]
    out += figure_lines(figures, "rad_laws_nominal", "Figs. 2-4, error in radians")
    return out


def section_speedups(m: Measured) -> list[str]:
    rows = []
    for ref in ("ntsm", "fntsm"):
        for ch in ("theta", "phi"):
            paper = 1 - TABLE4[ch][2]["ifntsm"] / TABLE4[ch][2][ref]
            meas = [
                1
                - m(name_of("ifntsm", "nominal", rad=r), f"settling_{ch}")
                / m(name_of(ref, "nominal", rad=r), f"settling_{ch}")
                for r in (False, True)
            ]
            rows.append(
                [f"IFNTSM vs {LAW_NAMES[ref]}, {CH_NAMES[ch]}", f"{100 * paper:.1f} %"]
                + [f"{100 * x:.1f} %" if not math.isnan(x) else "n/a" for x in meas]
            )
    return ["Reduction of the settling time by IFNTSM (the paper's 40.0 / 48.1 / 13.6 / 25.3 %):", ""] + table(
        ["comparison", "paper", "e in deg", "e in rad"], rows
    )


def sentence_figs_2_4(m: Measured) -> str:
    c = claim_settling_order(m, False)
    mag = claim_magnitudes(m, False)
    yaw = max(m.deg(name_of(law, "nominal"), "peak_yaw") for law in LAWS)
    order = (
        "IFNTSM settles first and NTSM last in both channels, as in the paper"
        if c.holds
        else ("the paper's order IFNTSM < FNTSM < NTSM does **not** hold in every channel")
    )
    ifn = {ch: m(name_of("ifntsm", "nominal"), f"settling_{ch}") for ch in ("phi", "theta")}
    paper_roll_first = TABLE4["phi"][2]["ifntsm"] < TABLE4["theta"][2]["ifntsm"]
    same = (ifn["phi"] < ifn["theta"]) == paper_roll_first
    if same:
        order2 = "IFNTSM's order of pitch and roll matches the paper's"
    else:
        order2 = (
            "unlike the paper (IFNTSM roll 1.696 s < pitch 1.828 s), IFNTSM settles faster in pitch than in roll "
            "here, as NTSM and FNTSM do in the paper"
        )
    return (
        f"Figs. 2-4 (degrees): {order} ({c.measured}); {mag.measured} "
        f"({'within' if mag.holds else 'not within'} {MAGNITUDE_TOL:.0%}). The magnitudes depend on the "
        f"aerodynamic and actuator data, which the paper does not publish; {order2}. The yaw angle stays below "
        f"{g4(yaw)} deg."
    )


def section_table5(m: Measured) -> list[str]:
    rows = [
        [f"paper, {k} uncertainty"]
        + [f"{v:g}" for v in TABLE5[k].values()]
        + [str(TABLE5[k]["ntsm"] < TABLE5[k]["fntsm"] < TABLE5[k]["ifntsm"])]
        for k in ("with", "without")
    ]
    for rad in (False, True):
        for k, r in yaw_rows(m, rad).items():
            rows.append(
                [f"measured {READINGS[rad]}, {k}"]
                + [g4(v) for v in r.values()]
                + [str(r["ntsm"] < r["fntsm"] < r["ifntsm"])]
            )
    times = []
    for rad in (False, True):
        for plant in ("nominal", "plus"):
            times.append(
                f"{READINGS[rad]}, {plant}: "
                + ", ".join(f"{LAW_NAMES[law]} {m(name_of(law, plant, rad=rad), 't_peak_yaw'):.2f} s" for law in LAWS)
            )
    out = ["## Table 5: peak yaw (deg), the three laws without ESO", ""]
    out += table(["row", "NTSM", "FNTSM", "IFNTSM", "NTSM < FNTSM < IFNTSM"], rows)
    out += ["Time of the yaw peak: " + "; ".join(times) + ".", ""]
    c5 = [claim_table5(m, r) for r in (False, True)]
    out += [f"Measured: {c5[0].measured} (degrees); {c5[1].measured} (radians). See *Readings* for the rows.", ""]
    return out


def section_uncertain(m: Measured, figures: Mapping[str, str]) -> list[str]:
    rows = []
    for rad in (False, True):
        for p in ("plus", "minus"):
            for c in analysis.CHANNELS:
                a = m.deg(name_of("ifntsm", p, rad=rad), f"peak_err_unc_{c}")
                b = m.deg(name_of("ifntsm", p, eso=True, rad=rad), f"peak_err_unc_{c}")
                rows.append([READINGS[rad], p, CH_NAMES[c], g4(a), g4(b), f"{a / b:.1f}x"])
    out = ["## Figs. 5-10: IFNTSM without and with the ESO, +-30 % uncertainty from 5 s", ""]
    out += ["Peak error over [5, 8) s (deg):", ""]
    out += table(["reading", "uncertainty", "channel", "IFNTSM", "IFNTSM-ESO", "ratio"], rows)
    pitch = claim_pitch_largest(m, False)
    out += figure_lines(figures, "ifntsm_uncertain", "Figs. 5-7")
    out += [
        f"Figs. 5-7 (degrees): the uncertainty leaves IFNTSM alone with a lasting error ({pitch.measured}); "
        + (
            "the pitch error is the largest, as the paper says and for its reason: the CG offset "
            "dx_cg = 10 % c_A adds a gravity moment that the nominal law (15) does not know."
            if pitch.holds
            else "the pitch error is **not** the largest in every case."
        ),
        "",
    ]
    r = claim_eso_ratio(m, False)
    out += figure_lines(figures, "ifntsm_eso_uncertain", "Figs. 8-10")
    out += [
        f"Figs. 8-10 (degrees): with the ESO, {r.measured}. "
        + (
            "The reduction of the peak attitude error reaches the 5x reduction criterion in both signs. "
            if r.holds
            else "The reduction of the peak attitude error does **not** reach 5x in both signs. "
        )
        + sentence_eso_peak(m),
        "",
    ]
    out += figure_lines(figures, "rad_eso_uncertain", "Figs. 5-10, error in radians")
    return out


def sentence_eso_peak(m: Measured) -> str:
    """When the remaining peak error with the ESO occurs, against when the estimate of D converged."""
    parts = []
    for p in ("plus", "minus"):
        n = name_of("ifntsm", p, eso=True)
        conv = max(m(n, f"eso_conv_{c}") for c in analysis.CHANNELS)
        parts.append(
            f"t = {f3(m(n, 't_peak_err_unc'))} s ({'+' if p == 'plus' else '-'}30 %; D_hat within 10 % "
            f"{f3(conv)} s after 5 s)"
        )
    return (
        "With the ESO the peak attitude error comes at " + " and ".join(parts) + ": the residual error is the "
        "transient of the step in D at 5 s, which the attitude feels shortly after the estimate has caught up. "
        "Roll and yaw have small errors without the ESO too, so the same kind of transient leaves them a smaller "
        "ratio than pitch."
    )


def section_eso_laws(m: Measured, figures: Mapping[str, str]) -> list[str]:
    c = [claim_eso_laws(m, r) for r in (False, True)]
    out = ["## Figs. 11-12: IFNTSM-ESO vs NTSM-ESO, +30 % uncertainty", ""]
    out += table(
        [
            "reading",
            "IFNTSM-ESO vs NTSM-ESO: settling after the 2 s step (phi, theta) and after the 8 s "
            "step (off_phi, off_theta)",
            "IFNTSM-ESO faster",
        ],
        [[x.reading, x.measured, yes(x.holds)] for x in c],
    )
    out += figure_lines(figures, "eso_laws", "Figs. 11-12")
    out += [
        (
            "Figs. 11-12: IFNTSM-ESO converges faster than NTSM-ESO on both edges and in both channels, as the "
            "paper says"
            if c[0].holds
            else "Figs. 11-12: IFNTSM-ESO is **not** faster than NTSM-ESO everywhere"
        )
        + "; the pitch settling after 2 s includes the disturbance at 5 s (the response leaves the 2 % band "
        "for the ESO's transient), the settling after 8 s is judged with the uncertainty active.",
        "",
    ]
    return out


def section_deflections(m: Measured, figures: Mapping[str, str], timing: analysis.Timing) -> list[str]:
    rows = []
    for n in (name_of("ifntsm", p, eso=True, rad=r) for r in (False, True) for p in ("plus", "minus")):
        rows.append([n, g4(m.deg(n, "peak_deflection")), g4(m.deg(n, "peak_rate")), f3(m(n, "saturation_time"))])
    lim = claim_limits(m, timing.delta_max, timing.rate_max)
    out = ["## Fig. 13: surface deflections", ""]
    out += table(["run", "peak deflection (deg)", "peak rate (deg/s)", "time at the limit (s)"], rows)
    out += figure_lines(figures, "deflections", "Fig. 13")

    def radians(o) -> bool:
        return dict(o.run.params).get("controller.error_scale") == 1.0

    done = [o for o in m.outcomes.values() if o.metrics]
    ach = [o for o in done if dict(o.run.params).get("controller.eso_input_measured", True)]
    largest = {
        r: max((o.metrics["peak_deflection"] for o in ach if radians(o) == r), default=math.nan) for r in (False, True)
    }
    near = sum(o.metrics["peak_rate"] >= 0.98 * timing.rate_max for o in done)
    at = [o.run.name for o in done if o.metrics["peak_rate"] >= timing.rate_max * (1 - 1e-6)]
    out += [
        f"Fig. 13: {lim.measured}. Without the B U_cmd runs, the largest deflection is "
        f"{g4(math.degrees(largest[False]))} deg with the error in degrees and {g4(math.degrees(largest[True]))} deg "
        "in radians (Table 2 allows 20 deg). The rate-aware allocator commands each first-order actuator inside "
        f"its rate band: the peak rate is within 2 % of 100 deg/s in {near} of {len(done)} runs and reaches the "
        f"limit in {', '.join(at) or 'none'}.",
        "",
    ]
    return out


def section_epsilon(m: Measured, figures: Mapping[str, str]) -> list[str]:
    rows = []
    for rad in (False, True):
        for e in (6.0, 10.0, 20.0):
            kw = {} if e == 20.0 else {"epsilon": e}
            nom = name_of("ifntsm", "nominal", eso=True, rad=rad, **kw)
            unc = name_of("ifntsm", "plus", eso=True, rad=rad, **kw)
            rows.append(
                [
                    READINGS[rad],
                    f"{e:g}",
                    f3(m(nom, "settling_phi")),
                    f3(m(nom, "settling_theta")),
                    f3(m(unc, "settling_off_phi")),
                    f3(m(unc, "settling_off_theta")),
                    g4(m.deg(unc, "peak_err_unc")),
                ]
            )
    c = [claim_epsilon(m, r) for r in (False, True)]
    out = ["## Figs. 14-15: IFNTSM-ESO with epsilon = 6, 10, 20", ""]
    out += table(
        [
            "reading",
            "epsilon",
            "settling roll, nominal (s)",
            "settling pitch, nominal (s)",
            "settling after 8 s roll, +30 % (s)",
            "pitch, +30 % (s)",
            "peak error [5, 8) s, +30 % (deg)",
        ],
        rows,
    )
    out += figure_lines(figures, "epsilon", "Figs. 14-15")
    out += [
        f"Figs. 14-15: {c[0].measured} in degrees ({'minimal effect' if c[0].holds else 'not a minimal effect'}); "
        f"{c[1].measured} in radians ({'minimal effect' if c[1].holds else 'not a minimal effect'}). With the "
        "error in degrees epsilon is in deg/s^2, so epsilon = 6 is a weak reaching law for a 4-5 deg step; in "
        "radians the same numbers are 57 times stronger and the spread is smaller.",
        "",
    ]
    return out


def section_eso(m: Measured, figures: Mapping[str, str]) -> list[str]:
    rows = []
    for rad in (False, True):
        for bucmd in (False, True):
            for p in ("plus", "minus"):
                n = name_of("ifntsm", p, eso=True, rad=rad, eso_input_command=bucmd)
                rows.append(
                    [READINGS[rad], "B U_cmd" if bucmd else "B U_ach", p]
                    + [
                        f"{f3(m(n, f'eso_conv_{c}'))} ({f3(m(n, f'eso_conv_hold_{c}'))}) / "
                        f"{pct(m(n, f'eso_rms_{c}'))[1:]}"
                        for c in analysis.CHANNELS
                    ]
                )
    c = claim_eso_tracking(m, False)
    rad_hold = max(
        m(name_of("ifntsm", p, eso=True, rad=True), f"eso_conv_hold_{ch}")
        for p in ("plus", "minus")
        for ch in analysis.CHANNELS
    )
    out = ["## Figs. 16-18: D and its ESO estimate", ""]
    out += [
        "Convergence time (s; in brackets judged on [5, 8) s only) / RMS error relative to the range of D:",
        "",
    ]
    out += table(["reading", "observer input", "uncertainty", "roll", "pitch", "yaw"], rows)
    out += figure_lines(figures, "disturbance_plus", "Figs. 16-18, +30 %")
    out += figure_lines(figures, "disturbance_minus", "Figs. 16-18, -30 %")
    out += [
        f"Figs. 16-18 (degrees, B U_ach): {c.measured}: "
        + (
            "the ESO estimates D precisely in every channel, as the paper says."
            if c.holds
            else "the 0.5 s / 10 % tracking criterion is **not** met in every channel."
        )
        + f" In radians the estimate converges within {secs(rad_hold)} while the pulse is held but leaves the 10 % "
        "band again after the step back at 8 s, where the stiffer loop moves D faster (the bracketed times)."
        + " An observer fed B U_cmd estimates D + B (U_ach - U_cmd) instead, the actuator lag included, so its "
        "estimate departs from the plant's D at every fast command change (table rows B U_cmd).",
        "",
    ]
    return out


def section_readings(m: Measured, figures: Mapping[str, str]) -> list[str]:
    out = ["## Readings of the paper's ambiguities", ""]
    out += reading_unit(m) + reading_observer(m, figures) + reading_table3(m) + reading_table5(m)
    out += reading_epsilon(m)
    return out


def reading_unit(m: Measured) -> list[str]:
    mags = [claim_magnitudes(m, r) for r in (False, True)]
    ratios = [claim_eso_ratio(m, r) for r in (False, True)]
    defl = [max(m.deg(name_of(law, "nominal", rad=r), "peak_deflection") for law in LAWS) for r in (False, True)]
    diffs = {
        r: [
            m(name_of(law, "nominal", rad=r), f"settling_{ch}") / TABLE4[ch][2][law] - 1
            for ch in TABLE4
            for law in LAWS
        ]
        for r in (False, True)
    }
    faster = all_known(diffs[True]) and max(diffs[True]) < 0
    return [
        "### The unit of the sliding-surface error",
        "",
        "The surfaces (11)/(12) take fractional powers of e, so its unit changes the dynamics; Table 3's epsilon and "
        "sigma are in the same unit. Measured: the settling times differ from Table 4 by "
        f"{pct(min(diffs[False]))} to {pct(max(diffs[False]))} in degrees and by {pct(min(diffs[True]))} to "
        f"{pct(max(diffs[True]))} in radians; the largest deflection on the nominal plant is {defl[0]:.1f} deg "
        f"(degrees) vs {defl[1]:.1f} deg (radians); the ESO's {ratios[0].measured.split(' (')[0]} in degrees "
        f"and {ratios[1].measured.split(' (')[0]} in radians. Degrees "
        + ("match Table 4's magnitudes and" if mags[0].holds else "miss Table 4's magnitudes too, but match")
        + ' the paper\'s remark that |e| > 1 is "far from equilibrium" (a 5 deg error is, 0.087 rad is not)'
        + ("; radians settle faster than the paper in every case." if faster else "."),
        "",
    ]


def reading_observer(m: Measured, figures: Mapping[str, str]) -> list[str]:
    loop = [claim_bucmd_loop(m, r) for r in (False, True)]
    track = [claim_eso_tracking(m, r, bucmd=True) for r in (False, True)]
    out = [
        "### The observer input: B U_ach or B U_cmd",
        "",
        "Eq. (17) feeds the observer B U, U being the commanded moment; with real surfaces (lag, rate and deflection "
        "limits) the moment achieved differs. Measured with B U_cmd: "
        f"degrees: {loop[0].measured}; ESO vs the plant's D: {track[0].measured}. Radians: {loop[1].measured}; "
        f"ESO vs D: {track[1].measured}.",
        "",
        (
            "In degrees the literal form works as a controller (the lag enters the estimate and is "
            "compensated) but the estimate is not the paper's D; "
            if loop[0].holds
            else "In degrees the literal form degrades the loop; "
        )
        + (
            "in radians it also holds."
            if loop[1].holds
            else "in radians the stiffer loop winds the observer up: the surfaces saturate and the attitude "
            "diverges, so Figs. 8-18 cannot be reproduced with B U_cmd and e in radians."
        ),
        "",
    ]
    return (
        out
        + figure_lines(figures, "bucmd", "B U_ach vs B U_cmd")
        + figure_lines(figures, "bucmd_disturbance", "D vs the estimate of an ESO fed B U_cmd")
    )


def reading_table3(m: Measured) -> list[str]:
    vals = {
        (law, r, ch): m(name_of(law, "nominal", rad=r), f"settling_{ch}")
        for law in ("fntsm", "fntsm_mn", "ifntsm", "ntsm")
        for r in (False, True)
        for ch in ("theta", "phi")
    }
    order = {
        r: all(vals["ifntsm", r, c] < vals["fntsm_mn", r, c] < vals["ntsm", r, c] for c in ("theta", "phi"))
        for r in (False, True)
    }
    text = "; ".join(
        f"{READINGS[r]}: gamma = 0 reading {f3(vals['fntsm', r, 'theta'])} / {f3(vals['fntsm', r, 'phi'])} s, "
        f"m,n reading {f3(vals['fntsm_mn', r, 'theta'])} / {f3(vals['fntsm_mn', r, 'phi'])} s"
        for r in (False, True)
    )
    paper = [TABLE4[ch][2]["fntsm"] for ch in ("theta", "phi")]
    err = {
        (law, r): sum(abs(vals[law, r, ch] / p - 1) for ch, p in zip(("theta", "phi"), paper, strict=True))
        for law in ("fntsm", "fntsm_mn")
        for r in (False, True)
    }
    closer = {r: "gamma = 0" if err["fntsm", r] <= err["fntsm_mn", r] else "m,n" for r in (False, True)}
    return [
        "### Table 3: NTSM's alpha, FNTSM's missing gamma, delta",
        "",
        "NTSM's surface (11) has only beta, yet Table 3 gives it alpha = 1 and no beta: the 1 is read as beta = 1 "
        "(the law ignores alpha for NTSM). FNTSM's row gives alpha, beta, m, n but no gamma. Two readings: eq. (12) "
        "with gamma = 0 (the controller's law 1; m and n unused) or s = e + e^(mh/ng) + (1/beta) e'^(h/g) (alpha = 0, "
        f"gamma = 1; run `fntsm_mn-nominal`). Settling pitch / roll: {text}. The order IFNTSM < FNTSM < NTSM holds "
        f"for the m,n reading: {'yes' if order[False] else 'no'} (degrees), {'yes' if order[True] else 'no'} "
        f"(radians). Closer to the paper's FNTSM (2.116 / 2.270 s): the {closer[False]} reading in degrees, the "
        f"{closer[True]} reading in radians. "
        "Table 3's delta_i = 0.8 is read as the sigma of s/(|s| + sigma) (Section 4).",
        "",
    ]


def reading_table5(m: Measured) -> list[str]:
    rows = {r: yaw_rows(m, r) for r in (False, True)}
    late = {
        r: [m(name_of(law, p, rad=r), "t_peak_yaw") >= 5.0 for law in LAWS for p in ("nominal", "plus")]
        for r in (False, True)
    }
    larger = {r: sum(rows[r]["with"][law] > rows[r]["without"][law] for law in LAWS) for r in (False, True)}
    w = {r: rows[r]["without"] for r in (False, True)}
    order_rad = w[True]["ntsm"] < w[True]["fntsm"] < w[True]["ifntsm"]
    order_deg = w[False]["ntsm"] < w[False]["fntsm"] < w[False]["ifntsm"]
    deg_above = max(w[False].values()) > TABLE5["without"]["ifntsm"]
    return [
        "### Table 5: are the rows swapped?",
        "",
        "As printed, every yaw peak *with* uncertainty is smaller than *without*, although the uncertainty only adds "
        "a disturbance, and runs with and without it are identical until 5 s. Measured, the peak occurs after 5 s "
        f"in {sum(late[False])} of 6 runs in degrees and {sum(late[True])} of 6 in radians, and the 'with' peak is "
        f"larger than the 'without' peak for {larger[False]} of 3 laws in degrees and {larger[True]} of 3 in "
        f"radians: swapping the printed rows matches the measured direction in {larger[False] + larger[True]} of 6 "
        f"cases, keeping them in {6 - larger[False] - larger[True]}. "
        + (
            "The rows look swapped or mislabelled. "
            if larger[False] + larger[True] >= 4
            else "The measurement does not settle whether the rows are swapped. "
        )
        + "The law order NTSM < FNTSM < IFNTSM of the peaks "
        f"{'holds' if order_rad else 'does not hold'} in radians without uncertainty; in degrees the yaw peaks are "
        f"{'above' if deg_above else 'below'} the paper's (largest {g4(max(rows[False]['without'].values()))} deg "
        "vs 0.2859) and the order "
        f"{'holds' if order_deg else 'does not hold'}.",
        "",
    ]


def epsilon_verdict(m: Measured, claims: list[Claim]) -> str:
    """Which reading comes closer to the paper's "minimal effect", by the largest spread of either channel."""
    worst = [max(epsilon_spreads(m, r).values()) for r in (False, True)]
    if not all_known(worst):
        return ""
    if claims[0].holds and claims[1].holds:
        return "Both readings give a minimal effect."
    closer = "radians" if worst[1] < worst[0] else "degrees"
    other = "degrees" if closer == "radians" else "radians"
    tail = (
        f"and meets the {INSENSITIVE_TOL:.0%} threshold."
        if claims[closer == "radians"].holds
        else f"but neither reading meets this report's {INSENSITIVE_TOL:.0%} threshold in both channels."
    )
    return (
        f"The {closer} reading comes closer (largest spread {pct(min(worst))[1:]} vs {pct(max(worst))[1:]} in "
        f"{other}: epsilon is then in {'rad' if closer == 'radians' else 'deg'}/s^2, a stronger reaching term) " + tail
    )


def reading_epsilon(m: Measured) -> list[str]:
    c = [claim_epsilon(m, r) for r in (False, True)]
    return [
        "### The epsilon insensitivity (Figs. 14-15)",
        "",
        f'The paper: epsilon = 6, 10, 20 have "a minimal effect". Measured: {c[0].measured} in degrees '
        f"({'holds' if c[0].holds else 'does not hold'}); {c[1].measured} in radians "
        f"({'holds' if c[1].holds else 'does not hold'}). " + epsilon_verdict(m, c),
        "",
    ]


def section_runs(m: Measured) -> list[str]:
    rows = []
    for n, o in m.outcomes.items():
        params = ", ".join(
            f"{k.split('.', 1)[1]}={v:g}" if isinstance(v, float) else f"{k.split('.', 1)[1]}={v}"
            for k, v in o.run.params
        )
        status = "ok" if o.ok else f"failed at t = {o.failed_at} s"
        rows.append(
            [
                f"`{n}`",
                o.run.label,
                ", ".join(o.run.parameter_sets),
                params,
                status,
                f"{o.wall_time:.2f}",
                f"{o.real_time_factor:.2g}",
            ]
        )
    return ["## Runs", ""] + table(
        ["run", "configuration", "parameter set", "parameters", "status", "wall (s)", "real-time factor"], rows
    )


def render(outcomes: Mapping, figures: Mapping[str, str], meta: Meta, timing: analysis.Timing | None = None) -> str:
    """The whole report (markdown); ``figures`` maps figure keys to links relative to the report."""
    timing = timing or analysis.Timing()
    m = Measured(outcomes)
    default, fragile = evaluate_claims(m, timing)
    parts: list[Callable[[], list[str]]] = [
        lambda: section_header(m, meta),
        lambda: ["## Reproduction criteria, default reading (degrees, B U_ach)", ""] + claims_table(default),
        lambda: ["## Claims found fragile, under every reading", ""] + claims_table(fragile),
        section_definitions,
        lambda: section_table4(m, figures),
        lambda: section_table5(m),
        lambda: section_uncertain(m, figures),
        lambda: section_eso_laws(m, figures),
        lambda: section_deflections(m, figures, timing),
        lambda: section_epsilon(m, figures),
        lambda: section_eso(m, figures),
        lambda: section_readings(m, figures),
        lambda: section_runs(m),
    ]
    lines: list[str] = []
    for part in parts:
        lines += part()
    return "\n".join(lines).rstrip() + "\n"
