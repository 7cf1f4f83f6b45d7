"""``cosim worstcase`` on the tiny signal -> gain SSP: exit codes and what it prints; ``cosim robustness`` usage."""

from __future__ import annotations

import pytest
from testkit.fixtures import signal_gain_ssd, write

from orchestrator.cli import main


@pytest.fixture(scope="module")
def ssp(test_fmus, tmp_path_factory):
    return write(tmp_path_factory.mktemp("worstcli"), signal_gain_ssd(), test_fmus, names=("signal", "gain"))


def args(ssp, out, *extra):
    return [
        "worstcase",
        str(ssp),
        "--maximize",
        "bowl",
        "--metrics",
        "testkit.worstkit:BOWL",
        "--over",
        "signal.a=-1,1",
        "--over",
        "gain.k=-2,2",
        "--jobs",
        "1",
        "-o",
        str(out),
        *extra,
    ]


def test_worstcase_prints_the_worst_point_and_resumes(ssp, tmp_path, capsys):
    assert main(args(ssp, tmp_path / "w", "--evaluations", "20", "--corners")) == 0
    first = capsys.readouterr().out
    assert "worst bowl found:" in first and "worst box corner: -0.2 at" in first
    assert main(args(ssp, tmp_path / "w", "--evaluations", "20", "--corners", "--resume")) == 0
    again = capsys.readouterr().out
    assert "0 run now" in again and again.splitlines()[0].split(" (")[0] == first.splitlines()[0].split(" (")[0]


def test_worstcase_errors(ssp, tmp_path, capsys):
    assert main(args(ssp, tmp_path / "a", "--over", "gain.k=1")) == 2
    assert main(args(ssp, tmp_path / "a", "--over", "gain.k=1,1")) == 2
    assert "lo < hi" in capsys.readouterr().err
    assert main(args(ssp, tmp_path / "b", "--over", "gain.nosuch=0,1")) == 1
    assert "nosuch" in capsys.readouterr().err
    assert main(["robustness", "--samples", "0"]) == 2
