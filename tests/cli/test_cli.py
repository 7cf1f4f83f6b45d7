"""``cosim`` / ``python -m orchestrator``: subcommands, exit codes, messages, interrupts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from testkit import sspkit as k
from testkit.fixtures import msd_ssd, signal_gain_ssd, write

from orchestrator import read_results
from orchestrator.cli import main

pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def ssp(tmp_path, test_fmus) -> Path:
    files = {"resources/plus.ssv": k.parameter_set({"gain.k": ("Real", 4.0)})}
    return write(tmp_path, signal_gain_ssd(stop=1.0, step=0.1), test_fmus, files=files)


def test_run_writes_results_and_a_summary(ssp, tmp_path, capsys):
    out = tmp_path / "res" / "run.csv"
    assert main(["run", str(ssp), "--output", str(out), "--param", "gain.k=2"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("ok: 10 steps of 0.1 s (gauss-seidel), 1 s simulated in ")
    assert "real-time factor" in captured.out and f"11 rows in {out}" in captured.out
    assert "input 'n' is not connected" not in captured.err  # not an SSD connector: a note, not a warning
    assert "it/s" not in captured.err  # no progress bar when stderr is not a terminal
    r = read_results(out)
    np.testing.assert_allclose(r["gain.y"], 2.0 * r["signal.y"], rtol=1e-15)


def test_run_options(ssp, tmp_path, capsys):
    out = tmp_path / "o.csv"
    assert (
        main(
            [
                "run",
                str(ssp),
                "-o",
                str(out),
                "--stop-time",
                "2",
                "--step",
                "0.05",
                "--record-interval",
                "0.5",
                "--algorithm",
                "jacobi",
                "--variables",
                "gain.*",
                "--scenario",
                "plus",
                "-q",
            ]
        )
        == 0
    )
    assert capsys.readouterr().out == ""
    r = read_results(out)
    np.testing.assert_allclose(r["time"], [0, 0.5, 1.0, 1.5, 2.0], atol=1e-12)
    assert r.dtype.names[:3] == ("time", "gain.k", "gain.u")
    assert np.all(r["gain.k"] == 4.0)  # from resources/plus.ssv via --scenario


def test_parameter_set_by_path_or_name(ssp, tmp_path):
    other = tmp_path / "mine.ssv"
    other.write_text(k.parameter_set({"gain.k": ("Real", 6.0)}))
    for ref, expected in ((str(other), 6.0), ("plus", 4.0), ("resources/plus.ssv", 4.0)):
        out = tmp_path / f"p{expected}.csv"
        assert main(["run", str(ssp), "-o", str(out), "--parameter-set", ref, "--variables", "gain.k", "-q"]) == 0
        assert read_results(out)["gain.k"][0] == expected


def test_run_plot_writes_pngs_next_to_the_csv(ssp, tmp_path, capsys):
    out = tmp_path / "results" / "run.csv"
    assert main(["run", str(ssp), "-o", str(out), "--plot"]) == 0
    assert sorted(p.name for p in out.parent.glob("*.png")) == ["run.gain.png", "run.signal.png"]
    assert "plots: " in capsys.readouterr().out


def test_plot_command(ssp, tmp_path):
    out = tmp_path / "r.csv"
    assert main(["run", str(ssp), "-o", str(out), "-q"]) == 0
    assert main(["plot", str(out), "--variables", "gain.y", "signal.y", "-o", str(tmp_path / "fig.png"), "-q"]) == 0
    assert (tmp_path / "fig.png").stat().st_size > 1000
    assert main(["plot", str(out), "-q"]) == 0 and (tmp_path / "r.png").exists()
    assert main(["plot", str(tmp_path / "missing.csv")]) == 1


def test_check_and_info(ssp, capsys):
    assert main(["check", str(ssp)]) == 0
    assert "ok: " in capsys.readouterr().out
    assert main(["info", str(ssp), "--scenario", "plus"]) == 0
    out = capsys.readouterr().out
    for text in (
        "system 'root'",
        "experiment: start 0 s, stop 1 s, step 0.1 s (com.opensimulationplatform",
        "signal: resources/Signal.fmu",
        "input    u : Real",
        "signal.y -> gain.u",
        "gain.k = 4.0  (resources/plus.ssv)",
        "gauss-seidel order: signal, gain",
    ):
        assert text in out, text


def test_check_lists_every_problem_and_exits_1(tmp_path, test_fmus, capsys):
    text = signal_gain_ssd().replace('name="u"', 'name="uu"').replace('endConnector="u"', 'endConnector="uu"')
    text = text.replace('source="resources/Signal.fmu"', 'source="resources/Missing.fmu"')
    assert main(["check", str(write(tmp_path, text, test_fmus))]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "2 problems:" in err
    assert "component 'signal': FMU 'resources/Missing.fmu' not found in the SSP" in err
    assert "component 'gain', connector 'uu': no variable 'uu' in resources/Gain.fmu" in err
    assert "Traceback" not in err


def test_error_is_one_line_and_exit_1(ssp, capsys):
    assert main(["run", str(ssp), "--record-interval", "0.25"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "error: output interval 0.25 s is not a multiple of the step 0.1 s"


def test_debug_shows_the_traceback(ssp):
    from orchestrator import CosimError

    with pytest.raises(CosimError):
        main(["run", str(ssp), "--record-interval", "0.25", "--debug"])


@pytest.mark.parametrize(
    "argv",
    [["run"], ["run", "x.ssp", "--algorithm", "rk4"], ["frobnicate"], ["run", "x.ssp", "--step", "fast"], []],
)
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "usage:" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "check", "info", "plot"])
def test_every_help_has_an_example(command, capsys):
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"cosim {command} " in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("cosim 0.")


# ------------------------------------------------------------------------------------ real processes


def _cosim(*args, env=None, **kw) -> subprocess.Popen:
    env = dict(os.environ if env is None else env, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator", *map(str, args)],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_python_dash_m_orchestrator(tmp_path, test_fmus):
    ssp = k.zip_dir(write(tmp_path, msd_ssd(stop=0.5), test_fmus, ["mass", "spring"]), tmp_path / "msd.ssp")
    proc = _cosim("run", ssp, "-o", tmp_path / "msd.csv")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert out.startswith("ok: 50 steps")
    assert len(read_results(tmp_path / "msd.csv")) == 51


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_flushes_results_and_cleans_up(tmp_path, test_fmus, private_tmp, sig, code):
    root = k.system(
        "root",
        [
            k.component(
                "slow",
                "Faulty.fmu",
                [k.connector("y", "output")],
                [k.inline_values({"delay": ("Real", 0.005)})],
            )
        ],
    )
    ssp = k.zip_dir(write(tmp_path, k.ssd(root, stop=20.0, step=0.01), test_fmus, ["faulty"]), tmp_path / "s.ssp")
    csv = tmp_path / "slow.csv"
    proc = _cosim("run", ssp, "-o", csv)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (not csv.exists() or csv.stat().st_size < 2000):
        time.sleep(0.05)  # rows are flushed every 100: wait until some reached the disk
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    assert f"interrupted: interrupted by {signal.Signals(sig).name} at t=" in err
    assert f"results so far in {csv}" in err
    r = read_results(csv, partial=True)  # an interrupted run's rows: read on request
    assert 100 <= len(r) < 2001
    np.testing.assert_allclose(np.diff(r["time"]), 0.01, rtol=1e-9)
    assert list(private_tmp.iterdir()) == []  # the unpacked SSP and FMU are gone


def test_fmu_failure_is_one_line_and_the_partial_results_stay(tmp_path, test_fmus, capsys):
    root = k.system(
        "root",
        [
            k.component(
                "faulty",
                "Faulty.fmu",
                [k.connector("y", "output")],
                [k.inline_values({"mode": ("Integer", 2), "t_fault": ("Real", 0.5)})],
            )
        ],
    )
    ssp = write(tmp_path, k.ssd(root, stop=1.0, step=0.1), test_fmus, ["faulty"])
    out = tmp_path / "f.csv"
    assert main(["run", str(ssp), "-o", str(out)]) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1 and err[0].startswith("error: faulty: fmi2DoStep returned fatal at t=0.5 s: ")
    assert "RuntimeError('deliberate exception at t=0.5')" in err[0]
    assert err[0].endswith(f"(results up to the failure in {out})")
    assert len(read_results(out, partial=True)) == 6
