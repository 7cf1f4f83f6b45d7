"""The benchmark's pieces run and compare like with like (``make bench`` itself takes minutes: not run here).

Each configuration of ``benchmarks/bench.py`` is called in-process on a 50-step run of the project's models.ssp:
the minimal fmpy loop must end where the orchestrator's Gauss-Seidel run ends (same semantics, so its timing is
a fair limit), and the hand-off floor must be measured on every FMU.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from benchmarks import bench, fmpy_loop
from fmus.build import pack_ssp
from orchestrator import simulate_ssp

REPO = Path(__file__).resolve().parents[2]

FMUS = ("plant", "controller", "eso", "command", "sensors")
STOP, STEP = 0.05, 1e-3


@pytest.fixture(scope="module")
def ssp(build_fmu, tmp_path_factory) -> Path:
    return pack_ssp({name: build_fmu(name) for name in FMUS}, tmp_path_factory.mktemp("bench") / "models.ssp")


def test_fmpy_loop_ends_where_the_orchestrator_ends(ssp):
    expected = simulate_ssp(ssp, stop_time=STOP, step=STEP)[-1]
    for flavour in ("raw", "api"):
        walls, _, final = fmpy_loop.run(ssp, STOP, STEP, flavour, timed=flavour == "raw", runs=1)
        assert len(walls) == 1 and walls[0] > 0.0
        compared = 0
        for comp, values in final.items():
            for var, x in values.items():
                ref = float(expected[f"{comp}.{var}"])
                assert math.isclose(x, ref, rel_tol=1e-12, abs_tol=1e-12), f"{flavour}: {comp}.{var} {x} != {ref}"
                compared += 1
        assert compared >= 39  # every value the loop exchanges between the five FMUs


def test_cosim_child_writes_every_row(ssp):
    out = bench.child_cosim({"ssp": str(ssp), "stop": STOP, "step": STEP, "runs": 2})
    assert len(out["walls"]) == 2 and out["rows"] == round(STOP / STEP) + 1
    assert out["csv_bytes"] > 1000


def test_floor_child_measures_every_fmu_and_counts_the_calls(ssp):
    out = bench.child_floor({"ssp": str(ssp), "step": STEP})
    assert sorted(out["per_call"]) == sorted(FMUS)
    assert all(0.0 < t < 1e-3 for t in out["per_call"].values())
    assert out["calls_per_step"] == 14  # 5 doStep, 5 getReal, 4 setReal (the command has no inputs)


def test_report_aligns_columns(capsys):
    rep = bench.Report()
    rep.table(["configuration", "wall [s]"], [["a", "1.000"], ["longer name", "12.345"]])
    lines = capsys.readouterr().out.splitlines()
    assert len({len(line) for line in lines}) == 1 and lines[2].endswith("12.345")
