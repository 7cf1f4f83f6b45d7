"""Campaigns and the worst-case search from shared-prefix checkpoints (``campaigns.checkpoint``): the same table
and the same evaluations as without, the checkpoint derived from the plant's declaration, a resumed campaign
finishing to the same table, and one-line refusals where no checkpoint can serve.

3 s runs with the uncertainty from 1.5 s (the checkpoint at 1.499 s), a few runs each.
"""

from __future__ import annotations

import pytest

from campaigns.checkpoint import CheckpointChoice
from campaigns.errors import CampaignError
from campaigns.run import CampaignOptions, run_campaign
from campaigns.spec import CampaignSpec, Distribution, Variant
from fmus.build import FMUS, pack_ssp
from orchestrator.cli import main
from studies.worstcase import Bound, SearchOptions, SearchSpec, run_worstcase

SHORT = (
    ("command.phi_t_on", "0.5"),
    ("command.phi_t_off", "2.5"),
    ("command.theta_t_on", "0.5"),
    ("command.theta_t_off", "2.5"),
    ("plant.t_uncertainty", "1.5"),
)
OFF = CheckpointChoice(enabled=False)


@pytest.fixture(scope="module")
def ssp(build_fmu, tmp_path_factory):
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("ckc") / "models.ssp")


def spec(*dists: Distribution, samples: int = 3) -> CampaignSpec:
    dists = dists or (Distribution("plant.k_I", "uniform", -0.3, 0.3), Distribution("plant.dx_cg", "uniform", 0, 0.78))
    return CampaignSpec(
        "montecarlo",
        distributions=dists,
        samples=samples,
        seed=7,
        variants=(Variant("IFNTSM-ESO", (("controller.law", "2"),)), Variant("NTSM-ESO", (("controller.law", "0"),))),
        params=SHORT,
        stop_time=3.0,
    )


@pytest.fixture(scope="module")
def without(ssp, tmp_path_factory):
    out = tmp_path_factory.mktemp("without")
    res = run_campaign(ssp, spec(), out, CampaignOptions(jobs=2, plots=False, checkpoint=OFF))
    assert res.counts["ok"] == 6 and res.checkpoint == "no checkpoint (--no-checkpoint)"
    return res.table.read_bytes()


def test_a_checkpointed_campaign_gives_the_same_table(ssp, without, tmp_path):
    res = run_campaign(ssp, spec(), tmp_path, CampaignOptions(jobs=2, plots=False))
    assert res.checkpoint.startswith("checkpoint at 1.499 s of 3 s (2 prefixes; plant.k_I, plant.dx_cg set after")
    assert res.counts["ok"] == 6
    assert res.table.read_bytes() == without


def test_a_resumed_checkpointed_campaign_finishes_to_the_same_table(ssp, without, tmp_path):
    first = run_campaign(ssp, spec(), tmp_path, CampaignOptions(jobs=1, plots=False))
    journal = (tmp_path / "journal.jsonl").read_bytes().splitlines(keepends=True)
    (tmp_path / "journal.jsonl").write_bytes(b"".join(journal[:2]) + journal[2][:15])  # cut mid-line
    res = run_campaign(ssp, spec(), tmp_path, CampaignOptions(jobs=2, plots=False, resume=True))
    assert first.counts["ok"] == 6 and res.ran == 4 and res.checkpoint.startswith("checkpoint at 1.499 s")
    assert res.table.read_bytes() == without


def test_a_parameter_acting_from_the_start_gets_no_checkpoint(ssp, tmp_path):
    sigma = Distribution("controller.sigma", "uniform", 0.5, 1.0)
    with pytest.raises(CampaignError, match=r"^--checkpoint-time 1: controller\.sigma varies and is not tunable"):
        run_campaign(ssp, spec(sigma), tmp_path / "a", CampaignOptions(checkpoint=CheckpointChoice(time=1.0)))
    assert not (tmp_path / "a").exists()  # refused before the folder is made
    res = run_campaign(ssp, spec(sigma, samples=1), tmp_path / "b", CampaignOptions(jobs=2, plots=False))
    assert res.checkpoint.startswith("no checkpoint: controller.sigma varies and is not tunable (fixed)")
    assert res.counts["ok"] == 2


def test_a_checkpoint_time_after_t_uncertainty_is_refused(ssp, tmp_path, capsys):
    with pytest.raises(
        CampaignError, match=r"--checkpoint-time 2 s is not before 1.5 s, from when plant\.k_I acts \(plant\.t_unc"
    ):
        run_campaign(ssp, spec(), tmp_path / "c", CampaignOptions(checkpoint=CheckpointChoice(time=2.0)))
    argv = ["montecarlo", str(ssp), "--samples", "1", "--uniform", "plant.k_I=0,0.3", "-o", str(tmp_path / "d")]
    assert main([*argv, "--checkpoint-time", "1", "--no-checkpoint"]) == 2
    assert "--checkpoint-time and --no-checkpoint exclude each other" in capsys.readouterr().err


def test_the_worst_case_search_finds_the_same_values_from_the_checkpoint(ssp, tmp_path):
    search = SearchSpec(
        "peak_err_unc_deg",
        (Bound("plant.k_I", -0.3, 0.3), Bound("plant.k_C", -0.3, 0.3)),
        evaluations=6,
        params=SHORT,
        stop_time=3.0,
        metrics="paper",
    )
    res = {}
    for on in (True, False):
        choice = CheckpointChoice(enabled=on)
        res[on] = run_worstcase(ssp, search, tmp_path / str(on), SearchOptions(jobs=2, checkpoint=choice))
    assert res[True].checkpoint.startswith("checkpoint at 1.499 s") and res[False].checkpoint.startswith("no ")
    assert res[True].evaluations == res[False].evaluations >= 6 and res[True].failed == 0
    assert (res[True].worst_x, res[True].worst_value) == (res[False].worst_x, res[False].worst_value)
    tables = [(tmp_path / str(on) / "evaluations.csv").read_text().splitlines() for on in (True, False)]
    # every column but the wall time is the same, bit for bit (repr of the floats)
    assert [r.rsplit(",", 1)[0] for r in tables[0]] == [r.rsplit(",", 1)[0] for r in tables[1]]
