"""Metrics plug-ins of campaigns: the generic plug-in, the registry (built in, entry point, module:attribute),
``auto``, the paper plug-in's focus rule, and the plug-in recorded in the spec. Pure Python, no FMI."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from campaigns.errors import CampaignError
from campaigns.metrics import AUTO, GENERIC, MetricsPlugin, choose_plugin, generic_metrics, known_names, load_plugin
from campaigns.spec import CampaignSpec, GridAxis, Requirement
from campaigns.stats import focus_metrics
from studies.paper_metrics import NEEDS, PAPER, paper_focus


def _result(t: np.ndarray, **columns: np.ndarray) -> np.ndarray:
    dtype = [("time", float), *((name.replace("__", "."), float) for name in columns)]
    data = np.zeros(t.size, dtype=dtype)
    data["time"] = t
    for name, y in columns.items():
        data[name.replace("__", ".")] = y
    return data


def test_generic_metrics_of_a_ramp_match_the_closed_form():
    t = np.linspace(0.0, 1.0, 11)
    out = generic_metrics(_result(t, gain__y=2.0 * t - 0.5), {})
    assert list(out) == ["gain_y_final", "gain_y_min", "gain_y_max", "gain_y_rms"]
    # y = 2t - 0.5 on t_k = k/10: sum y_k^2 = 4 sum t_k^2 - 2 sum t_k + 11/4 = 15.4 - 11 + 2.75
    rms = math.sqrt((4 * 3.85 - 2 * 5.5 + 11 * 0.25) / 11)
    assert_allclose(list(out.values()), [1.5, -0.5, 1.5, rms], rtol=1e-15, atol=1e-15)  # a few roundings


@given(arrays(float, st.integers(1, 50), elements=st.floats(-1e6, 1e6)))
def test_generic_metrics_are_ordered_and_bounded(y):
    out = generic_metrics(_result(np.arange(y.size, dtype=float), x=y), {})
    assert out["x_min"] <= out["x_final"] <= out["x_max"]
    # rms is a mean of squares: never above the largest magnitude (1 ulp-level slack for the sqrt and the mean)
    assert out["x_rms"] <= max(abs(out["x_min"]), abs(out["x_max"])) * (1 + 1e-12)


def test_generic_metrics_refuse_an_empty_result():
    with pytest.raises(ValueError, match="no samples"):
        generic_metrics(_result(np.array([]), x=np.array([])), {})


def test_plugins_are_found_built_in_by_entry_point_and_as_module_attribute():
    assert load_plugin("generic") is GENERIC
    assert load_plugin("paper") is PAPER  # the cosim.metrics entry point of pyproject.toml
    assert load_plugin("studies.paper_metrics:PAPER") is PAPER
    assert known_names()[:3] == [AUTO, "generic", "paper"]


@pytest.mark.parametrize(
    "name, message",
    [
        ("nope", "unknown metrics plug-in 'nope' (known: auto, generic, paper"),
        ("no_such_module:X", "cannot be loaded"),
        ("campaigns.metrics:NOPE", "cannot be loaded"),
        ("campaigns.metrics:AUTO", "is a str, not a campaigns.metrics.MetricsPlugin"),
    ],
)
def test_a_bad_plugin_name_says_what_is_known(name, message):
    with pytest.raises(CampaignError, match=message.replace("(", r"\(")):
        load_plugin(name)


def test_auto_takes_the_paper_plugin_for_the_aircraft_and_generic_otherwise():
    assert choose_plugin(AUTO, {*NEEDS, "eso.D_hat_theta"}) == "paper"
    assert choose_plugin(AUTO, {"gain.y", "signal.y"}) == "generic"
    assert choose_plugin(AUTO, set(NEEDS[:-1])) == "generic"  # one surface missing: not the aircraft
    assert choose_plugin("generic", set(NEEDS)) == "generic"  # an explicit choice stands


def test_the_paper_focus_keeps_the_rule_of_the_summary_before_plugins():
    every = ["peak_err_unc_deg", "peak_err_unc_theta_deg", "settling_theta", "peak_deflection_deg", "eso_rms_theta"]
    assert paper_focus(every) == ["peak_err_unc_deg", "settling_theta"]
    assert paper_focus(every[1:]) == ["peak_err_unc_theta_deg", "settling_theta", "peak_deflection_deg"]
    assert PAPER.default_focus(["x", *every]) == ["peak_err_unc_deg", "settling_theta"]


def test_focus_is_chosen_then_required_then_the_plugins_then_the_first_two():
    names = ["a", "b", "c", "d"]
    plugin = MetricsPlugin("p", generic_metrics, focus=("d", "zz", "c"))
    assert focus_metrics(names, (), ("b",), plugin.default_focus) == ["b"]
    assert focus_metrics(names, (Requirement("c", "<", 1.0),), (), plugin.default_focus) == ["c"]
    assert focus_metrics(names, (), (), plugin.default_focus) == ["d", "c"]
    assert focus_metrics(names, (), (), GENERIC.default_focus) == ["a", "b"]


def test_the_spec_records_the_plugin_and_older_specs_had_the_papers():
    spec = CampaignSpec("sweep", grid=(GridAxis("p.a", (1.0,)),), metrics="generic")
    assert CampaignSpec.from_json(spec.to_json()) == spec
    legacy = spec.to_json().replace('  "metrics": "generic",\n', "")
    assert '"metrics"' not in legacy and CampaignSpec.from_json(legacy).metrics == "paper"
    assert spec.differences(CampaignSpec.from_json(legacy)) == ["--metrics"]
