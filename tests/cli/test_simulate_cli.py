"""``cosim simulate``: one FMU from the command line; results, defaults, inputs, exit codes, interrupts."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import read_results
from orchestrator.cli import main

pytestmark = pytest.mark.usefixtures("private_tmp")
REPO = Path(__file__).resolve().parents[2]
SUMMARY = re.compile(
    r"^ok: (\d+) steps of ([0-9.e-]+) s, ([0-9.e-]+) s simulated in [0-9.e-]+ s wall "
    r"\(real-time factor [0-9.e+inf]+\); (\d+) rows in (.+)$"
)


def test_writes_the_csv_and_a_summary(test_fmus, tmp_path, capsys):
    out = tmp_path / "res" / "gain.csv"
    args = ["simulate", test_fmus["gain"], "--param", "k=2", "--input", "u=3", "--stop-time", "0.5", "-o", out]
    assert main(list(map(str, args)) + ["--step", "0.1"]) == 0
    m = SUMMARY.match(capsys.readouterr().out.strip())
    assert m and m.groups() == ("5", "0.1", "0.5", "6", str(out))
    r = read_results(out)
    assert r.dtype.names == ("time", "y", "n_out", "positive")
    np.testing.assert_array_equal(r["time"], np.arange(6) * 0.1)
    np.testing.assert_array_equal(r["y"], 6.0)  # k u with direct feedthrough, from t0 on


def test_defaults_are_1_s_at_1_ms_and_the_fmu_name(test_fmus, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", str(test_fmus["mass"]), "-q"]) == 0
    assert capsys.readouterr().out == ""  # --quiet: no summary
    r = read_results(tmp_path / "Mass.csv")
    assert len(r) == 1001 and r["time"][-1] == 1000 * 1e-3
    np.testing.assert_allclose(r["x"], 1.0, rtol=0)  # x0 = 1 m, no force


def _with_default_experiment(fmu: Path, dest: Path, **attrs: str) -> Path:
    """A copy of ``fmu`` whose modelDescription has a DefaultExperiment (placed where the schema wants it)."""
    element = "<DefaultExperiment " + " ".join(f'{k}="{v}"' for k, v in attrs.items()) + " />\n  "
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<ModelVariables>", element.encode() + b"<ModelVariables>", 1)
            out.writestr(info, data)
    return dest


def test_default_experiment_of_the_fmu_is_used(test_fmus, tmp_path):
    fmu = _with_default_experiment(
        test_fmus["signal"], tmp_path / "Signal.fmu", startTime="0.5", stopTime="1.5", stepSize="0.25"
    )
    assert main(["simulate", str(fmu), "-o", str(tmp_path / "a.csv"), "-q"]) == 0
    np.testing.assert_array_equal(read_results(tmp_path / "a.csv")["time"], 0.5 + np.arange(5) * 0.25)
    assert main(["simulate", str(fmu), "-o", str(tmp_path / "b.csv"), "-q", "--stop-time", "1", "--step", "0.1"]) == 0
    np.testing.assert_array_equal(read_results(tmp_path / "b.csv")["time"], 0.5 + np.arange(6) * 0.1)


def test_input_table_with_linear_interpolation_and_variables(test_fmus, tmp_path):
    table = tmp_path / "signals.csv"
    table.write_text("time,u,enable\n0,0,true\n1,10,true\n")
    out = tmp_path / "o.csv"
    args = ["simulate", test_fmus["gain"], "--input", table, "--input", "n=4", "--interpolation", "linear"]
    assert main([*map(str, args), "--step", "0.25", "-o", str(out), "--variables", "y", "n*", "-q"]) == 0
    r = read_results(out)
    assert r.dtype.names == ("time", "y", "n", "n_out")
    np.testing.assert_allclose(r["y"], [0.0, 2.5, 5.0, 7.5, 10.0], rtol=1e-15)
    np.testing.assert_array_equal(r["n_out"], 4)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--param", "kk=2"], "error: Gain.fmu: no variable 'kk' (did you mean 'k'?)"),
        (["--param", "k=fast"], "error: Gain.fmu: parameter k: 'fast' is not a valid Real value"),
        (["--param", "k"], "error: --param 'k': expected NAME=VALUE"),
        (["--input", "missing.csv"], "error: --input 'missing.csv': no such file; give a CSV table or NAME=VALUE"),
        (["--input", "enable=maybe"], "error: Gain.fmu: input enable: 'maybe' is not a valid Boolean value"),
        (["--step", "0"], "error: Gain.fmu: step 0 s must be a finite number > 0"),
        (["--variables", "zz"], "error: Gain.fmu: 'zz' matches no numeric or String variable"),
    ],
)
def test_user_errors_are_one_line_and_exit_1(test_fmus, tmp_path, capsys, extra, message):
    assert main(["simulate", str(test_fmus["gain"]), "-o", str(tmp_path / "x.csv"), *extra]) == 1
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count("\n") == 1, err


def test_missing_fmu_and_usage_errors(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.fmu")]) == 1
    assert capsys.readouterr().err == "error: nope.fmu: file not found\n"
    assert main(["simulate"]) == 2
    assert main(["simulate", "x.fmu", "--interpolation", "cubic"]) == 2
    assert "invalid choice: 'cubic'" in capsys.readouterr().err


def test_a_failing_step_exits_1_and_keeps_the_rows(test_fmus, tmp_path, capsys):
    out = tmp_path / "f.csv"
    args = ["simulate", str(test_fmus["faulty"]), "--param", "mode=2", "--param", "t_fault=0.5", "--step", "0.1"]
    assert main([*args, "-o", str(out)]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert lines[-1].startswith("error: Faulty: fmi2DoStep returned fatal at t=0.5 s: RuntimeError('deliberate")
    assert lines[-1].endswith(f"(results up to the failure in {out})")
    np.testing.assert_allclose(read_results(out, partial=True)["time"], np.arange(6) * 0.1, rtol=1e-15)


def test_help_has_an_example():
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator", "simulate", "--help"],
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0 and "cosim simulate IfntsmController.fmu --param law=0" in proc.stdout


def test_interrupt_flushes_the_rows_and_cleans_up(test_fmus, tmp_path, private_tmp):
    csv = tmp_path / "slow.csv"
    args = ["simulate", test_fmus["faulty"], "--param", "delay=0.005", "--stop-time", "20", "--step", "0.01"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator", *map(str, args), "-o", str(csv)],
        env=dict(os.environ, PYTHONPATH=str(REPO), TMPDIR=str(private_tmp)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (not csv.exists() or csv.stat().st_size < 2000):
        time.sleep(0.05)  # rows are flushed every 100: wait until some reached the disk
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted: interrupted by SIGINT at t=" in err and f"results so far in {csv}" in err
    r = read_results(csv, partial=True)  # an interrupted run's rows: read on request
    assert 100 <= len(r) < 2001
    np.testing.assert_allclose(np.diff(r["time"]), 0.01, rtol=1e-9)
