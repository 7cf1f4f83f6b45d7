"""Margins of each law, by bisection (``cosim robustness``): the time-delay margin on ``plant.delay_act`` (the
surface commands' transport delay) and gain margins by scaling the controller's inertia model
(``controller.Ix, Iy, Iz, Ixz`` times g, below and above 1), all at the paper's +30 % corner.

Criterion (stated once): a run **fails** when it does not complete (an FMU error, NaN, the plant reaching a
vertical attitude) or its peak attitude error after the uncertainty (over ``[t_uncertainty, t_off)``) exceeds
:data:`BOUND_DEG`, the size of the larger command (a loop whose error is as large as its command has lost it). Bisection
keeps a passing and a failing value and halves the interval ``iterations`` times; the margin is the last passing
value (its resolution is the final interval). Every law's bisection runs its candidates in one batch on the
campaign executor.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from campaigns.run import make_executor, prepare_spec
from campaigns.spec import CampaignSpec, GridAxis, Variant
from campaigns.worker import RunTask, WorkerConfig

from .robustness_metrics import PLUGIN_NAME

BOUND_DEG = 5.0  # deg, peak attitude error after the uncertainty that counts as losing the loop (the roll command)
CORNER = (
    ("plant.k_I", "0.3"),
    ("plant.k_C", "0.3"),
    ("plant.dx_cg", "0.78"),
    ("plant.dy_cg", "0.156"),
    ("plant.dz_cg", "0.156"),
)
INERTIA = {
    "controller.Ix": 2007535.0,
    "controller.Iy": 2183303.0,
    "controller.Iz": 1128960.0,
    "controller.Ixz": -71383.0,
}


def passes(out: dict) -> bool:
    """The criterion of the module docstring on one worker result."""
    if out["status"] != "ok":
        return False
    peak = out["metrics"].get("peak_err_unc_deg", math.nan)
    return math.isfinite(peak) and peak <= BOUND_DEG


@dataclass(frozen=True)
class Margin:
    """One bisection's result: ``passing`` (the margin), ``failing`` (the first failing value found, ``None``
    if even the far end passed), with the parameter's unit."""

    variant: str
    quantity: str
    passing: float | None
    failing: float | None
    unit: str


class Runs:
    """Batches of single runs of the SSP on the campaign executor (plug-in: the robustness metrics)."""

    def __init__(self, ssp: str | Path, stop_time: float, jobs: int | None, params: tuple = ()):
        probe = CampaignSpec(
            "sweep",
            grid=(GridAxis("plant.delay_act", (0.0,)),),
            params=tuple(params),
            stop_time=stop_time,
            metrics=PLUGIN_NAME,
        )
        spec = prepare_spec(ssp, probe)
        self.config = WorkerConfig(
            ssp=str(Path(ssp).resolve()),
            digest=spec.ssp_sha256,
            fixed=spec.params,
            stop_time=stop_time,
            envelope_interval=None,
            metrics=spec.metrics,
        )
        self.executor = make_executor(None, jobs)
        self.count = 0  # runs made
        self.cpu_time = 0.0  # s, their CPU time summed (each worker's process time per run)

    def run(self, params: Sequence[dict]) -> list[dict]:
        tasks = [RunTask(i, p) for i, p in enumerate(params)]
        outs = {o["run_id"]: o for o in self.executor.map(self.config, tasks)}
        self.count += len(tasks)
        self.cpu_time += sum(float(o.get("cpu_time") or 0.0) for o in outs.values())
        return [outs[i] for i in range(len(tasks))]


def bisect(
    runs: Runs,
    variants: Sequence[Variant],
    make: Callable[[float], dict],
    good: float,
    bad: float,
    iterations: int,
    geometric: bool = False,
) -> list[tuple[float | None, float | None]]:
    """Per variant ``(last passing, first failing)`` between ``good`` (checked: ``None`` passing if it fails) and
    ``bad`` (``None`` failing, and ``bad`` passing, when even it passes)."""
    base = [dict(v.params) for v in variants]
    ends = runs.run([{**b, **make(x)} for b in base for x in (good, bad)])
    lo = [good if passes(ends[2 * i]) else None for i in range(len(variants))]
    hi = [None if passes(ends[2 * i + 1]) else bad for i in range(len(variants))]
    for _ in range(iterations):
        live = [i for i in range(len(variants)) if lo[i] is not None and hi[i] is not None]
        if not live:
            break
        mids = {i: math.sqrt(lo[i] * hi[i]) if geometric else 0.5 * (lo[i] + hi[i]) for i in live}
        outs = runs.run([{**base[i], **make(mids[i])} for i in live])
        for i, o in zip(live, outs, strict=True):
            if passes(o):
                lo[i] = mids[i]
            else:
                hi[i] = mids[i]
    return [(bad if h is None and p is not None else p, h) for p, h in zip(lo, hi, strict=True)]


def delay(d: float) -> dict:
    return {"plant.delay_act": d}


def inertia_scale(g: float) -> dict:
    return {k: v * g for k, v in INERTIA.items()}


def margins(runs: Runs, variants: Sequence[Variant], iterations: int, max_delay: float = 0.2) -> list[Margin]:
    """Delay margin [s] and lower/upper inertia-model gain margins [-] per variant."""
    out = []
    for (p, f), v in zip(bisect(runs, variants, delay, 0.0, max_delay, iterations), variants, strict=True):
        out.append(Margin(v.label, "delay margin (plant.delay_act)", p, f, "s"))
    for (p, f), v in zip(bisect(runs, variants, inertia_scale, 1.0, 0.05, iterations, True), variants, strict=True):
        out.append(Margin(v.label, "inertia model scale, lower", p, f, "-"))
    for (p, f), v in zip(bisect(runs, variants, inertia_scale, 1.0, 20.0, iterations, True), variants, strict=True):
        out.append(Margin(v.label, "inertia model scale, upper", p, f, "-"))
    return out


NOISE_LEVELS = (0.0, 1e-4, 1e-3)  # rad (angles) and rad/s (rates): the std per sample of the sensors' noise


def noise_runs(runs: Runs, variants: Sequence[Variant], levels: Sequence[float] = NOISE_LEVELS) -> list[dict]:
    """Per variant and noise level one run at the +30 % corner with white noise of std ``level`` on every
    sensor channel (angles [rad], angle and body rates [rad/s]); rows of metrics."""
    cases = [(v, s) for v in variants for s in levels]
    params = [
        {
            **dict(v.params),
            "sensors.angle_noise_std": s,
            "sensors.angle_rate_noise_std": s,
            "sensors.body_rate_noise_std": s,
            "sensors.seed": 1,
        }
        for v, s in cases
    ]
    rows = []
    for (v, s), o in zip(cases, runs.run(params), strict=True):
        rows.append({"variant": v.label, "noise_std": s, "status": o["status"], **(o.get("metrics") or {})})
    return rows
