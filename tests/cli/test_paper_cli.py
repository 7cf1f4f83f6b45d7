"""``cosim scenario``, ``cosim reproduce`` and ``cosim build`` (studies.paper_cli) through the cosim CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fmus.build import FMUS, pack_ssp
from orchestrator import read_results
from orchestrator.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def models_ssp(build_fmu, tmp_path_factory) -> Path:
    built = {name: build_fmu(name) for name in FMUS}
    return pack_ssp(built, tmp_path_factory.mktemp("ssp") / "models.ssp")


def test_scenario_writes_results_and_prints_the_table(models_ssp, tmp_path, private_tmp):
    out = tmp_path / "results"
    cmd = [sys.executable, "-m", "orchestrator", "scenario", str(models_ssp), "--stop-time", "3"]
    proc = subprocess.run(
        [*cmd, "--scenario", "ifntsm-eso-plus", "--output-dir", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for suffix in (".csv", "_attitude.png", "_deflections.png", "_disturbance.png", "_metrics.csv"):
        assert (out / f"ifntsm-eso-plus{suffix}").stat().st_size > 0, suffix
    # the label comes from the values the loaded system runs with
    assert "scenario ifntsm-eso-plus: IFNTSM-ESO, e in degrees, +30 % uncertainty and CG offset from 5 s" in proc.stdout
    assert "settling time from the step (s)" in proc.stdout
    # its window (7-8 s) is past the 3 s run: n/a, and why
    assert "steady-state error (deg)                 n/a       n/a       n/a" in proc.stdout
    assert "n/a: steady-state error: judged up to the step back at 8 s: needs the run to reach 8 s" in proc.stdout
    assert "peak yaw" in proc.stdout and "peak deflection" in proc.stdout and "peak rate" in proc.stdout
    assert "real-time factor" in proc.stdout
    r = read_results(out / "ifntsm-eso-plus.csv")
    assert r["time"][-1] == pytest.approx(3.0, abs=1e-12)  # 3000 steps of 1 ms on t0 + k h
    assert "plant.theta" in r.dtype.names and "eso.D_hat_theta" in r.dtype.names


def test_scenario_parameters_reach_the_run(models_ssp, tmp_path, capsys):
    """--param comes after the scenario's values: here the pitch pulse starts at 0.2 s with 0.1 rad."""
    out = tmp_path / "r"
    argv = ["scenario", str(models_ssp), "--scenario", "ntsm-nominal", "--stop-time", "0.5", "--output-dir", str(out)]
    assert main([*argv, "--param", "command.theta_t_on=0.2", "--param", "command.theta_amplitude=0.1"]) == 0
    assert "scenario ntsm-nominal" in capsys.readouterr().out
    r = read_results(out / "ntsm-nominal.csv")
    # a raw pulse: exactly base before t_on, base + amplitude after (the command FMU's outputs are exact)
    assert r["command.theta_ref"][-1] - r["command.theta_ref"][0] == pytest.approx(0.1, abs=1e-15)


def test_scenario_list(capsys):
    assert main(["scenario", "--list"]) == 0
    text = capsys.readouterr().out
    for name in ("default", "ntsm-nominal", "ifntsm-eso-plus", "ifntsm-eso-plus-eps6"):
        assert f"  {name} " in text


@pytest.mark.parametrize(
    "argv",
    [
        ["scenario", "--scenario", "pid-nominal"],
        ["scenario", "--scenario", "ifntsm-eso-plus-rad-rad"],
        ["scenario", "--param", "no_equals_sign"],
        ["scenario", "--stop-time", "-1"],
        ["reproduce", "--jobs", "0"],
        ["reproduce", "--no-such-option"],
    ],
)
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "usage:" in capsys.readouterr().err


def test_missing_ssp_is_a_user_error(tmp_path, capsys):
    assert main(["scenario", str(tmp_path / "none.ssp")]) == 1
    assert "none.ssp: no such file; build it with `make build`" in capsys.readouterr().err
    assert main(["reproduce", str(tmp_path / "none.ssp")]) == 1


def test_unknown_parameter_is_a_user_error(models_ssp, tmp_path, capsys):
    argv = ["scenario", str(models_ssp), "--param", "controller.no_such=1", "--output-dir", str(tmp_path)]
    assert main(argv) == 1
    assert "no_such" in capsys.readouterr().err


def test_build_one_fmu(tmp_path, capsys):
    assert main(["build", "--dest", str(tmp_path), "command"]) == 0
    assert (tmp_path / "AttitudeCommand.fmu").is_file()
    assert "not packing" in capsys.readouterr().out  # one FMU is not a system
    assert main(["build", "--dest", str(tmp_path), "no_such_fmu"]) == 1
