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


def test_robustness_help_states_the_laws_sizes_and_run_counts(capsys):
    from orchestrator.cli import build_parser
    from studies.robustness_report import Sizes, planned_runs

    args = build_parser().parse_args(["robustness"])
    assert (args.samples, args.evaluations, args.iterations, args.stop_time) == (100, 2000, 6, 10.0)
    assert Sizes(args.samples, args.evaluations, args.iterations, None, args.stop_time) == Sizes()
    assert main(["robustness", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse's line breaks do not matter
    assert "IFNTSM, FNTSM and NTSM, each with and without the observer" in text
    n = planned_runs(Sizes())  # the defaults the parser gives
    assert f"make {n['box']} box runs (6 variants" in text and "x (32 corners + 100 interior samples)" in text
    assert f"{n['search']} evaluations of the worst-case search" in text
    assert f"at most {n['single']} single runs" in text and f"about {round(sum(n.values()), -3)} runs" in text
    tiny = planned_runs(Sizes(samples=4, evaluations=20, iterations=2))
    assert "--samples 4 --evaluations 20 --iterations 2" in text and f"# at most {sum(tiny.values())} runs" in text
