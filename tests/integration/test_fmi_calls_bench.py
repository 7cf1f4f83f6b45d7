"""``benchmarks/fmi_calls.py`` (the per-call figures of docs/performance.md's FMI 3.0 section) keeps running."""

from __future__ import annotations

import math

from benchmarks.fmi_calls import PER_FMU, measure, measure_all


def test_fmi_calls_measures_the_three_ways(build_fmu, build_fmu3):
    res = measure(build_fmu("command"), build_fmu3("command"), calls=200, repeats=1)
    assert list(res) == ["fmi2", "fmi3 via table", "fmi3 direct"]
    for way, (read_us, step_us) in res.items():
        assert 0 < read_us < 1e4 and 0 < step_us < 1e4 and math.isfinite(read_us + step_us), (way, res)


def test_fmi_calls_all_measures_every_fmu_per_call(build_fmu):
    folder = build_fmu("command").parent  # the session's FMI 2.0 FMUs (at least the command generator)
    res = measure_all(folder, calls=50, repeats=1)
    assert "AttitudeCommand" in res and set(res) == {p.stem for p in folder.glob("*.fmu")}
    for ways in res.values():
        assert list(ways) == list(PER_FMU)
        assert all(0 < us < 1e4 and math.isfinite(us) for us, _ in ways.values()), ways
    assert res["AttitudeCommand"]["read outputs"][1] == 9 and res["AttitudeCommand"]["write inputs"][1] == 0
