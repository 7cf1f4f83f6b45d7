"""What ``cosim`` prints around a command: global options in either place, one line per failure, quiet pipes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from testkit import sspkit as k
from testkit.fixtures import signal_gain_ssd, write

from orchestrator.cli import build_parser, main, parse_args

pytestmark = pytest.mark.usefixtures("private_tmp")


@pytest.fixture
def ssp(tmp_path, test_fmus) -> Path:
    return write(tmp_path, signal_gain_ssd(stop=1.0, step=0.1), test_fmus)


@pytest.mark.parametrize(
    ("argv", "debug", "quiet", "verbose"),
    [
        (["-v", "check", "x.ssp"], False, False, 1),
        (["check", "x.ssp", "-v"], False, False, 1),
        (["-v", "check", "x.ssp", "-v"], False, False, 2),
        (["-q", "run", "x.ssp"], False, True, 0),
        (["--debug", "info", "x.ssp"], True, False, 0),
        (["info", "x.ssp"], False, False, 0),
    ],
)
def test_global_options_work_before_and_after_the_subcommand(argv, debug, quiet, verbose):
    args = parse_args(build_parser(), argv)
    assert (args.debug, args.quiet, args.verbose) == (debug, quiet, verbose)


def test_quiet_before_the_subcommand_silences_it(ssp, tmp_path, capsys):
    assert main(["-q", "run", str(ssp), "-o", str(tmp_path / "r.csv")]) == 0
    assert capsys.readouterr().out == ""


def test_debug_before_the_subcommand_shows_the_traceback(ssp):
    with pytest.raises(Exception, match="matches no variable"):
        main(["--debug", "run", str(ssp), "--param", "gain.nosuch=1"])


def test_a_misspelt_name_gets_suggestions(ssp, capsys):
    assert main(["run", str(ssp), "--param", "gian.k=2"]) == 1
    assert "parameter 'gian.k' (from --param) matches no variable (did you mean 'gain.k'" in capsys.readouterr().err
    assert main(["run", str(ssp), "--variables", "gain.yy"]) == 1
    assert "--variables 'gain.yy' matches no variable (did you mean 'gain.y'" in capsys.readouterr().err
    assert main(["run", str(ssp), "--scenario", "pluss"]) == 1
    assert "parameter set 'pluss' not found in the SSP" in capsys.readouterr().err


def test_a_configuration_name_given_to_run_names_cosim_scenario(ssp, capsys):
    assert main(["run", str(ssp), "--scenario", "ifntsm-eso-plus"]) == 1
    err = capsys.readouterr().err
    assert "run it with `cosim scenario --scenario ifntsm-eso-plus`" in err and err.count("\n") == 1


def test_a_failure_at_t0_is_one_line_and_names_no_empty_results(tmp_path, test_fmus, capsys):
    """The FMU's own reason, once; pythonfmu's generic line left out; no results file named: it has no row."""
    faulty = k.component("f", "Faulty.fmu", [k.connector("y", "output")], [k.inline_values({"mode": ("Integer", 5)})])
    ssp = write(tmp_path, k.ssd(k.system("root", [faulty], []), stop=1.0, step=0.1), test_fmus)
    out = tmp_path / "e.csv"
    code = main(["run", str(ssp), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith("error: f: ") and err.count("\n") == 1, err
    assert "Fatal py exception" not in err and "results up to the failure" not in err
    assert err.rstrip().endswith("at t=0 s: RuntimeError('deliberate failure in exit_initialization_mode')"), err


def test_a_closed_pipe_ends_quietly(tmp_path):
    """`cosim ... | head`: the reader goes away; no BrokenPipeError traceback, exit 141 (128 + SIGPIPE)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator", "scenario", "--list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    proc.stdout.close()  # before the child writes anything: its first write fails with EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141, err
    assert "Traceback" not in err and "BrokenPipeError" not in err


def test_fmpy_spellings_are_accepted(ssp, tmp_path):
    out = tmp_path / "f.csv"
    argv = ["run", str(ssp), "--step-size", "0.05", "--output-file", str(out), "--output-variables", "gain.y", "-q"]
    assert main(argv) == 0
    assert out.read_text().splitlines()[0] == "time,gain.y" and len(out.read_text().splitlines()) == 22  # t0 + 20 steps


def test_fmpy_output_interval_is_refused_with_advice(ssp, capsys):
    assert main(["run", str(ssp), "--output-interval", "0.01"]) == 2
    assert "give --step 0.01 instead" in capsys.readouterr().err
