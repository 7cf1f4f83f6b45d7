"""``cosim sweep`` / ``cosim montecarlo``: help, usage errors (exit 2), user errors (exit 1), a small campaign."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator.cli import main

SHORT = [
    "--param=command.phi_t_on=0.5",
    "--param=command.phi_t_off=2.5",
    "--param=command.theta_t_on=0.5",
    "--param=command.theta_t_off=2.5",
    "--param=plant.t_uncertainty=1.5",
    "--stop-time=3",
]


@pytest.fixture(scope="module")
def ssp(build_fmu, tmp_path_factory) -> Path:
    return pack_ssp({n: build_fmu(n) for n in FMUS}, tmp_path_factory.mktemp("campaign_cli") / "models.ssp")


@pytest.mark.parametrize("command", ["sweep", "montecarlo"])
def test_help_shows_an_example(command, capsys):
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"cosim {command} models.ssp" in out and "--variant" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["sweep", "x.ssp"], "give at least one --grid"),
        (["sweep", "x.ssp", "--grid", "plant.k_I=0:1"], "a range is LO:HI:N"),
        (["montecarlo", "x.ssp", "--uniform", "plant.k_I=0,1"], "give --samples N"),
        (["montecarlo", "x.ssp", "--samples", "4"], "give at least one --uniform"),
        (["montecarlo", "x.ssp", "--samples", "0", "--uniform", "a.b=0,1"], "0 must be > 0"),
        (["montecarlo", "x.ssp", "-n", "4", "--normal", "a.b=0,-1"], "STD = -1 must be > 0"),
        (["sweep", "x.ssp", "--grid", "a.b=1,2", "--require", "a=1"], "expected METRIC<VALUE"),
        (["sweep", "x.ssp", "--grid", "a.b=1,2", "--resume", "--overwrite"], "exclude each other"),
        (
            ["sweep", "x.ssp", "--grid", "a.b=1,2", "--metrics", "nope"],
            "--metrics: unknown metrics plug-in 'nope' (known: auto, generic, paper; or give module:attribute)",
        ),
    ],
)
def test_usage_errors_exit_2_with_the_reason(args, message, capsys):
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_an_unknown_parameter_is_one_line_naming_a_near_one(ssp, tmp_path, capsys):
    assert main(["montecarlo", str(ssp), "-n", "2", "--uniform", "plant.kI=0,1", "-o", str(tmp_path / "c")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "error: no settable variable 'plant.kI' in the SSP (did you mean plant.k_I?)"
    assert not (tmp_path / "c").exists()  # nothing written for a campaign that did not start


def test_a_missing_ssp_is_an_error(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.ssp"), "--grid", "plant.k_I=0,1"]) == 1
    assert "nope.ssp: no such SSP file or folder" in capsys.readouterr().err


def test_a_small_sweep_writes_table_summary_and_figures(ssp, tmp_path, capsys, private_tmp):
    out = tmp_path / "sweep"
    args = ["sweep", str(ssp), "--grid", "k_I=-0.3,0.3", "--variant", "NTSM-ESO:law=0", "--variant", "IFNTSM-ESO:law=2"]
    args += ["--require", "peak_err_unc_theta_deg<100", "--require", "saturation_time>1", "-o", str(out), *SHORT]
    assert main([*args, "--jobs", "2"]) == 0
    stdout = capsys.readouterr().out
    assert "ok: 4 runs (4 ok, 0 failed, 0 timeout); 4 made in" in stdout
    # a 20-deg limit is not reached by a 4-deg pitch pulse: nobody saturates for over 1 s
    assert "NTSM-ESO: 0.0 % of 2 runs meet peak_err_unc_theta_deg<100 and saturation_time>1" in stdout
    summary = (out / "summary.md").read_text()
    assert "| NTSM-ESO | 100.0 % (2/2) | 0.0 % (0/2) | 0.0 % (0/2) |" in summary
    assert "## Worst cases by peak_err_unc_theta_deg" in summary
    assert all((out / f).stat().st_size > 1000 for f in ("histograms.png", "scatter.png", "envelope.png"))
    header = (out / "runs.csv").read_text().splitlines()[0]
    assert header.startswith("run_id,sample,variant,plant.k_I,controller.law,status,error,")
    assert len(list((out / "attitude").glob("*.npy"))) == 4


def test_every_run_failing_exits_1_with_the_first_error(ssp, tmp_path, capsys):
    args = ["sweep", str(ssp), "--grid", "controller.h=12", "-o", str(tmp_path / "c"), "--no-plots", *SHORT]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "error: every run failed; first error: controller: fmi2ExitInitializationMode returned fatal" in err
    assert "h = 12 must be a positive odd integer" in err


def test_a_second_campaign_in_the_same_folder_needs_resume_or_overwrite(ssp, tmp_path, capsys):
    args = ["sweep", str(ssp), "--grid", "controller.h=12", "-o", str(tmp_path), "--no-plots", "-q", *SHORT]
    main(args)
    assert main(args) == 1
    assert "already holds a campaign: continue it with --resume, replace it with --overwrite" in capsys.readouterr().err
    assert main([*args, "--overwrite", "--grid", "plant.k_I=0"]) == 1  # runs again (and fails again, by design)
    assert "plant.k_I" in (tmp_path / "runs.csv").read_text().splitlines()[0]


def test_a_resumed_campaign_keeps_the_metrics_plugin_it_started_with(ssp, tmp_path, capsys):
    args = ["sweep", str(ssp), "--grid", "plant.k_I=0", "-o", str(tmp_path), "--no-plots", "--stop-time", "0.2"]
    assert main([*args, "-q", "--metrics", "generic"]) == 0  # auto would take the paper's on the aircraft
    header = (tmp_path / "runs.csv").read_text().splitlines()[0]
    assert "plant_theta_final" in header and "settling_theta" not in header
    assert main([*args, "--resume"]) == 0  # no --metrics: the stored one, not auto's choice
    assert "nothing left to run" in capsys.readouterr().out
    assert main([*args, "--resume", "--metrics", "paper"]) == 1
    assert "holds a campaign with a different --metrics: resume with the same options" in capsys.readouterr().err
