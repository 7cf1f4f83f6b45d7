"""The reproduction criteria of Section 4 and their verdicts, as data (rendered by :mod:`studies.report`).

Each ``claim_*`` function measures one statement of the paper on the runs' metrics (:mod:`studies.analysis`, SI
units; degrees only in the text) and returns a :class:`Claim`: the statement with its threshold, the reading it
was measured under, what was measured and whether it holds (``None``: a run it needs is missing or failed).
:func:`evaluate_claims` gives the two lists the report opens with: the reproduction criteria of the default
reading (surface error in degrees, observer fed B U_ach) and the claims found fragile under the other readings.

The thresholds are the criteria themselves: Table 4's steady-state error below 0.01 deg, the ESO reducing the
peak attitude error after the uncertainty at least 5x, the estimate converging within 0.5 s and tracking D within
10 % RMS, no surface past its limits; and this report's own tolerances for "agrees" and "minimal effect".
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from . import analysis
from .scenarios import Scenario

# Section 4 of the paper
TABLE4 = {  # channel -> (command deg, steady-state error deg, settling time s per law)
    "theta": (4.0, 0.0020, {"ntsm": 3.049, "fntsm": 2.116, "ifntsm": 1.828}),
    "phi": (5.0, 0.0025, {"ntsm": 3.267, "fntsm": 2.270, "ifntsm": 1.696}),
}
TABLE5 = {  # row -> peak yaw deg per law
    "with": {"ntsm": 0.027, "fntsm": 0.1498, "ifntsm": 0.2502},
    "without": {"ntsm": 0.0487, "fntsm": 0.1685, "ifntsm": 0.2859},
}
LAWS = ("ntsm", "fntsm", "ifntsm")
LAW_NAMES = {"ntsm": "NTSM", "fntsm": "FNTSM", "ifntsm": "IFNTSM", "fntsm_mn": "FNTSM(m,n)"}
CH_NAMES = {"phi": "roll", "theta": "pitch", "psi": "yaw"}
READINGS = {False: "e in degrees", True: "e in radians"}

SSE_MAX_DEG = 0.01  # deg: Table 4's steady-state errors (0.002-0.0025 deg) are all below it
RATIO_MIN = 5.0  # the ESO makes the peak attitude error over [5, 8) s at least 5x smaller, both signs
ESO_CONV_MAX = 0.5  # s: the estimate of D is within 10 % of D's range this long after the uncertainty starts
ESO_RMS_MAX = 0.10  # RMS of D_hat - D over D's range, from 0.5 s after the uncertainty starts
MAGNITUDE_TOL = 0.25  # a measured magnitude "agrees" with the paper's within 25 %
INSENSITIVE_TOL = 0.20  # epsilon has a "minimal effect" if the settling times spread by at most 20 %
LIMIT_RTOL = 1e-9  # deflection and rate limits hold to rounding


@dataclass(frozen=True)
class Claim:
    """One statement, the reading it was measured under, the measurement and whether it holds (None: no data)."""

    topic: str
    reading: str
    measured: str
    holds: bool | None


def name_of(law: str, plant: str, eso: bool = False, rad: bool = False, **kw) -> str:
    """File name of a configuration (:class:`studies.scenarios.Scenario` naming)."""
    return Scenario(law, eso=eso, plant=plant, radians=rad, **kw).name


class Measured:
    """Metric lookup over the outcomes: ``m(run, key)`` in SI, ``nan`` if the run is missing or failed."""

    def __init__(self, outcomes: Mapping):
        self.outcomes = outcomes

    def __call__(self, run: str, key: str) -> float:
        o = self.outcomes.get(run)
        if o is None or not o.ok:
            return math.nan
        return float(o.metrics.get(key, math.nan))

    def deg(self, run: str, key: str) -> float:
        return math.degrees(self(run, key))

    def failed(self, run: str) -> str | None:
        o = self.outcomes.get(run)
        return None if o is None or o.ok else f"failed at t = {o.failed_at} s: {o.error}"


# ------------------------------------------------------------------------- formatting of the measured text


def f3(x: float) -> str:
    return "n/a" if x is None or math.isnan(x) else ("never" if math.isinf(x) else f"{x:.3f}")


def g4(x: float) -> str:
    return "n/a" if x is None or math.isnan(x) else ("inf" if math.isinf(x) else f"{x:.4g}")


def secs(x: float) -> str:
    return f"{x:.3f} s" if math.isfinite(x) else ("never" if math.isinf(x) else "n/a")


def pct(x: float) -> str:
    return "n/a" if math.isnan(x) or math.isinf(x) else f"{100 * x:+.0f} %"


def spread(values: list[float]) -> float:
    """(max - min) / min of positive values; nan if any is missing."""
    if not values or any(math.isnan(v) for v in values):
        return math.nan
    return (max(values) - min(values)) / min(values) if min(values) > 0 else math.inf


def all_known(values) -> bool:
    return all(not math.isnan(v) for v in values)


# -------------------------------------------------------------------------------------------- claims


def claim_settling_order(m: Measured, rad: bool) -> Claim:
    t = {(law, ch): m(name_of(law, "nominal", rad=rad), f"settling_{ch}") for law in LAWS for ch in ("theta", "phi")}
    ok = all_known(t.values()) and all(t["ifntsm", c] < t["fntsm", c] < t["ntsm", c] for c in ("theta", "phi"))
    text = "; ".join(
        f"{CH_NAMES[c]} " + " / ".join(f3(t[law, c]) for law in reversed(LAWS)) + " s" for c in ("theta", "phi")
    )
    return Claim(
        "settling IFNTSM < FNTSM < NTSM, pitch and roll (Table 4)",
        READINGS[rad],
        f"IFNTSM / FNTSM / NTSM: {text}",
        ok if all_known(t.values()) else None,
    )


def claim_sse(m: Measured, rad: bool) -> Claim:
    v = {(law, ch): m.deg(name_of(law, "nominal", rad=rad), f"sse_{ch}") for law in LAWS for ch in ("theta", "phi")}
    worst = max(v, key=lambda k: v[k]) if all_known(v.values()) else None
    text = "n/a"
    if worst:
        text = f"largest {g4(v[worst])} deg ({LAW_NAMES[worst[0]]} {CH_NAMES[worst[1]]})"
        over = [k for k, x in v.items() if x >= SSE_MAX_DEG]
        if over:
            text += f"; not below {SSE_MAX_DEG:g} deg: " + ", ".join(
                f"{LAW_NAMES[law]} {CH_NAMES[ch]} (error at 8 s "
                f"{g4(m.deg(name_of(law, 'nominal', rad=rad), f'err_end_{ch}'))} deg)"
                for law, ch in over
            )
    return Claim(
        f"steady-state error < {SSE_MAX_DEG} deg, all laws, pitch and roll",
        READINGS[rad],
        text,
        None if worst is None else v[worst] < SSE_MAX_DEG,
    )


def eso_ratio(m: Measured, plant: str, rad: bool, key: str = "peak_err_unc") -> float:
    return m(name_of("ifntsm", plant, rad=rad), key) / m(name_of("ifntsm", plant, eso=True, rad=rad), key)


def claim_eso_ratio(m: Measured, rad: bool) -> Claim:
    r = {p: eso_ratio(m, p, rad) for p in ("plus", "minus")}
    chans = analysis.CHANNELS
    per = "; ".join(
        f"{p}: " + ", ".join(f"{CH_NAMES[c]} {eso_ratio(m, p, rad, f'peak_err_unc_{c}'):.1f}x" for c in chans)
        for p in r
    )
    text = f"peak attitude error ratio +30 %: {r['plus']:.1f}x, -30 %: {r['minus']:.1f}x (per channel {per})"
    return Claim(
        f"IFNTSM-ESO peak attitude error in [5, 8) s >= {RATIO_MIN:g}x smaller than IFNTSM, both signs",
        READINGS[rad],
        text,
        all(x >= RATIO_MIN for x in r.values()) if all_known(r.values()) else None,
    )


def claim_eso_tracking(m: Measured, rad: bool, bucmd: bool = False) -> Claim:
    runs = [name_of("ifntsm", p, eso=True, rad=rad, eso_input_command=bucmd) for p in ("plus", "minus")]
    conv = [m(r, f"eso_conv_{c}") for r in runs for c in analysis.CHANNELS]
    rms = [m(r, f"eso_rms_{c}") for r in runs for c in analysis.CHANNELS]
    hold = [m(r, f"eso_conv_hold_{c}") for r in runs for c in analysis.CHANNELS]
    ok = all_known(conv + rms) and max(conv) <= ESO_CONV_MAX and max(rms) <= ESO_RMS_MAX
    reading = READINGS[rad] + (", ESO fed B U_cmd" if bucmd else "")
    text = (
        f"slowest convergence {secs(max(conv))} ({secs(max(hold))} judged while the pulse is held), worst RMS "
        f"{pct(max(rms))[1:]} of the range of D (both signs)"
    )
    return Claim(
        f"ESO converges within {ESO_CONV_MAX} s and tracks D within {ESO_RMS_MAX:.0%} RMS, every channel",
        reading,
        text if all_known(conv + rms) else "n/a",
        ok if all_known(conv + rms) else None,
    )


def claim_limits(m: Measured, delta_max: float, rate_max: float) -> Claim:
    names = [n for n, o in m.outcomes.items() if o.metrics]
    d = max(m.outcomes[n].metrics["peak_deflection"] for n in names)
    r = max(m.outcomes[n].metrics["peak_rate"] for n in names)
    sat = [n for n in names if m.outcomes[n].metrics["saturation_time"] > 0.0]
    ok = d <= delta_max * (1 + LIMIT_RTOL) and r <= rate_max * (1 + LIMIT_RTOL)
    text = (
        f"largest deflection {math.degrees(d):.2f} deg (limit {math.degrees(delta_max):g}), largest rate "
        f"{math.degrees(r):.2f} deg/s (limit {math.degrees(rate_max):g}); at the deflection limit in "
        + (", ".join(f"{n} ({m.outcomes[n].metrics['saturation_time']:.2f} s)" for n in sat) or "no run")
    )
    return Claim("no surface exceeds its deflection or rate limit (every run)", "all runs", text, ok)


def claim_magnitudes(m: Measured, rad: bool) -> Claim:
    diffs = []
    for ch, (_, _, paper) in TABLE4.items():
        for law in LAWS:
            diffs.append(m(name_of(law, "nominal", rad=rad), f"settling_{ch}") / paper[law] - 1.0)
    ok = all(abs(x) <= MAGNITUDE_TOL for x in diffs) if all_known(diffs) else None
    text = f"settling times differ from Table 4 by {pct(min(diffs))} to {pct(max(diffs))}"
    return Claim(f"Table 4 settling magnitudes (within {MAGNITUDE_TOL:.0%})", READINGS[rad], text, ok)


def epsilon_spreads(m: Measured, rad: bool, plant: str = "nominal") -> dict[str, float]:
    """Spread of the settling times over epsilon = 6, 10, 20 per channel (IFNTSM-ESO)."""
    out = {}
    for ch in ("phi", "theta"):
        vals = [m(name_of("ifntsm", plant, eso=True, rad=rad, epsilon=e), f"settling_{ch}") for e in (6.0, 10.0)]
        vals.append(m(name_of("ifntsm", plant, eso=True, rad=rad), f"settling_{ch}"))
        out[ch] = spread(vals)
    return out


def claim_epsilon(m: Measured, rad: bool) -> Claim:
    s = epsilon_spreads(m, rad)
    ok = all(x <= INSENSITIVE_TOL for x in s.values()) if all_known(s.values()) else None
    text = "settling time spread over epsilon = 6 / 10 / 20, nominal plant: " + ", ".join(
        f"{CH_NAMES[c]} {pct(x)[1:]}" for c, x in s.items()
    )
    return Claim(f"epsilon = 6, 10, 20 has a minimal effect (spread <= {INSENSITIVE_TOL:.0%})", READINGS[rad], text, ok)


def yaw_rows(m: Measured, rad: bool) -> dict[str, dict[str, float]]:
    return {
        "without": {law: m.deg(name_of(law, "nominal", rad=rad), "peak_yaw") for law in LAWS},
        "with": {law: m.deg(name_of(law, "plus", rad=rad), "peak_yaw") for law in LAWS},
    }


def claim_table5(m: Measured, rad: bool) -> Claim:
    rows = yaw_rows(m, rad)
    known = all_known([v for r in rows.values() for v in r.values()])
    order = {k: r["ntsm"] < r["fntsm"] < r["ifntsm"] for k, r in rows.items()}
    smaller = [rows["with"][law] < rows["without"][law] for law in LAWS]
    text = (
        f"NTSM < FNTSM < IFNTSM: without uncertainty {order['without']}, with {order['with']}; "
        f"'with' row below 'without' (as printed) for {sum(smaller)} of 3 laws"
    )
    return Claim(
        "Table 5 pattern: yaw peak grows NTSM < FNTSM < IFNTSM; 'with' row below 'without'",
        READINGS[rad],
        text if known else "n/a",
        (all(order.values()) and all(smaller)) if known else None,
    )


def claim_eso_laws(m: Measured, rad: bool) -> Claim:
    ifn, nt = name_of("ifntsm", "plus", eso=True, rad=rad), name_of("ntsm", "plus", eso=True, rad=rad)
    keys = [f"settling_{c}" for c in ("phi", "theta")] + [f"settling_off_{c}" for c in ("phi", "theta")]
    pairs = [(m(ifn, k), m(nt, k)) for k in keys]
    known = all_known([x for p in pairs for x in p])
    text = ", ".join(
        f"{k.replace('settling_', '')} {f3(a)} vs {f3(b)} s" for k, (a, b) in zip(keys, pairs, strict=True)
    )
    return Claim(
        "IFNTSM-ESO converges faster than NTSM-ESO (Figs. 11-12)",
        READINGS[rad] + ", +30 %",
        text,
        all(a < b for a, b in pairs) if known else None,
    )


def claim_pitch_largest(m: Measured, rad: bool) -> Claim:
    vals = {
        p: {c: m.deg(name_of("ifntsm", p, rad=rad), f"peak_err_unc_{c}") for c in analysis.CHANNELS}
        for p in ("plus", "minus")
    }
    known = all_known([v for d in vals.values() for v in d.values()])
    ok = all(max(d, key=d.get) == "theta" for d in vals.values()) if known else None
    text = "; ".join(
        f"{p}: " + ", ".join(f"{CH_NAMES[c]} {g4(v)}" for c, v in d.items()) + " deg" for p, d in vals.items()
    )
    return Claim("with uncertainty, IFNTSM's largest error is in pitch (Figs. 5-7)", READINGS[rad], text, ok)


def claim_bucmd_loop(m: Measured, rad: bool) -> Claim:
    parts, ok = [], True
    for p in ("plus", "minus"):
        lit = name_of("ifntsm", p, eso=True, rad=rad, eso_input_command=True)
        ach = name_of("ifntsm", p, eso=True, rad=rad)
        fail = m.failed(lit)
        if fail:
            parts.append(f"{p}: {fail}")
            ok = False
            continue
        a, b = m.deg(lit, "peak_err_unc"), m.deg(ach, "peak_err_unc")
        parts.append(
            f"{p}: peak attitude error {g4(a)} deg (B U_ach: {g4(b)} deg), at the deflection limit "
            f"{m(lit, 'saturation_time'):.2f} s"
        )
        ok = ok and a <= 2.0 * b
    return Claim(
        "ESO fed B U_cmd (literal eq. 17) keeps the loop as good as B U_ach (within 2x)",
        READINGS[rad],
        "; ".join(parts),
        ok,
    )


def evaluate_claims(m: Measured, timing: analysis.Timing) -> tuple[list[Claim], list[Claim]]:
    """(the reproduction criteria under the default reading, the fragile claims under every reading)."""
    default = [
        claim_settling_order(m, False),
        claim_sse(m, False),
        claim_eso_ratio(m, False),
        claim_eso_tracking(m, False),
        claim_limits(m, timing.delta_max, timing.rate_max),
    ]
    fragile = []
    for rad in (False, True):
        fragile += [claim_magnitudes(m, rad), claim_epsilon(m, rad), claim_table5(m, rad)]
    for rad in (False, True):
        fragile += [claim_pitch_largest(m, rad), claim_eso_laws(m, rad)]
    fragile += [
        claim_settling_order(m, True),
        claim_sse(m, True),
        claim_eso_ratio(m, True),
        claim_eso_tracking(m, True),
    ]
    for rad in (False, True):
        fragile += [claim_bucmd_loop(m, rad), claim_eso_tracking(m, rad, bucmd=True)]
    return default, fragile
