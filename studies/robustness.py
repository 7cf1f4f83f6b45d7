"""The paper's robustness study (``cosim reproduce --robustness``): a Monte Carlo over the uncertainty box of
Section 4 comparing IFNTSM-ESO, IFNTSM and NTSM-ESO, built on the campaigns package's public API and the paper's
metrics plug-in (:mod:`studies.paper_metrics`).
"""

from __future__ import annotations

from pathlib import Path

from campaigns.errors import CampaignError
from campaigns.run import CampaignOptions, Progress, run_campaign
from campaigns.spec import CampaignSpec, Distribution, Requirement, Variant

ROBUSTNESS_VARIANTS = (
    Variant("IFNTSM-ESO", (("controller.law", "2"), ("controller.use_eso", "true"))),
    Variant("IFNTSM", (("controller.law", "2"), ("controller.use_eso", "false"))),
    Variant("NTSM-ESO", (("controller.law", "0"), ("controller.use_eso", "true"))),
)
C_A = 7.8  # m, mean aerodynamic chord (aircraft.ssv)
PAPER_BOX = (
    Distribution("plant.k_I", "uniform", -0.3, 0.3),
    Distribution("plant.k_C", "uniform", -0.3, 0.3),
    Distribution("plant.dx_cg", "uniform", 0.0, 0.10 * C_A),
    Distribution("plant.dy_cg", "uniform", 0.0, 0.02 * C_A),
    Distribution("plant.dz_cg", "uniform", 0.0, 0.02 * C_A),
)


def robustness_spec(
    samples: int = 500, seed: int = 1, stop_time: float | None = 10.0, params: tuple[tuple[str, str], ...] = ()
) -> CampaignSpec:
    """The paper's uncertainty box (Section 4: k_I, k_C within +-30 %, CG offset up to [10, 2, 2] % c_A),
    Latin hypercube, crossed with IFNTSM-ESO, IFNTSM and NTSM-ESO.

    10 s (default) covers the command pulse (2-8 s) with the uncertainty from 5 s and the first 2 s after the
    pulse, where the peak deflections and rates of the step back occur; ``None`` runs the SSP's 15 s.
    ``params`` are set in every run (e.g. a shorter command for a quick look).
    """
    return CampaignSpec(
        "montecarlo",
        distributions=PAPER_BOX,
        samples=samples,
        seed=seed,
        method="lhs",
        variants=ROBUSTNESS_VARIANTS,
        params=tuple(params),
        stop_time=stop_time,
        metrics="paper",  # the entry point of studies.paper_metrics.PAPER
    )


def run_robustness(
    ssp: str | Path,
    output_dir: str | Path,
    samples: int = 500,
    jobs: int | None = None,
    *,
    stop_time: float | None = 10.0,
    seed: int = 1,
    scheduler: str | None = None,
    requires: tuple[Requirement, ...] = (),
    params: tuple[tuple[str, str], ...] = (),
    progress: Progress | None = None,
) -> tuple[Path, str, list[Path]]:
    """Monte Carlo over the paper's box for IFNTSM-ESO vs IFNTSM vs NTSM-ESO (``cosim reproduce --robustness``).

    Continues the campaign already in ``output_dir`` when it has the same spec (an interrupted study picks up
    where it stopped). ``progress``: e.g. ``campaigns.cli.ProgressBar(quiet=False)`` (a bar on a terminal,
    a line per 10 % otherwise). Returns ``(runs.csv path, summary.md text, figure paths)``.
    """
    spec = robustness_spec(samples, seed, stop_time, params)
    resume = (Path(output_dir) / "spec.json").is_file()
    options = CampaignOptions(
        jobs=jobs,
        scheduler=scheduler,
        resume=resume,
        requires=requires,
        worst_by="peak_err_unc_theta_deg",
        focus=("peak_err_unc_theta_deg", "settling_theta", "peak_deflection_deg"),
        progress=progress,
    )
    res = run_campaign(ssp, spec, output_dir, options)
    if res.summary is None:  # only when runs are missing, which run_campaign does not leave without raising
        raise CampaignError(f"{output_dir}: the robustness campaign did not finish; run it again to continue")
    return res.table, res.summary.text, res.summary.figures
