"""``benchmarks/fmi_calls.py`` (the per-call figures of docs/performance.md's FMI 3.0 section) keeps running."""

from __future__ import annotations

import math

from benchmarks.fmi_calls import measure


def test_fmi_calls_measures_the_three_ways(build_fmu, build_fmu3):
    res = measure(build_fmu("command"), build_fmu3("command"), calls=200, repeats=1)
    assert list(res) == ["fmi2", "fmi3 via table", "fmi3 direct"]
    for way, (read_us, step_us) in res.items():
        assert 0 < read_us < 1e4 and 0 < step_us < 1e4 and math.isfinite(read_us + step_us), (way, res)
