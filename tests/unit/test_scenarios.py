"""Names and parameter dictionaries of the paper's configurations (studies.scenarios)."""

from __future__ import annotations

import math

import pytest

from studies.reproduce import claim_runs, paper_runs
from studies.scenarios import DEFAULT_RUN, Scenario, ScenarioError, named_scenarios, parse_scenario, run_for


@pytest.mark.parametrize(
    "scenario",
    [
        *named_scenarios(),
        *(
            Scenario(**kw)
            for kw in (
                {"law": "fntsm_mn", "eso": False, "plant": "nominal", "radians": True},
                {"law": "ifntsm", "plant": "minus", "radians": True, "eso_input_command": True, "epsilon": 2.5},
            )
        ),
    ],
)
def test_names_parse_back_to_the_same_configuration(scenario):
    assert parse_scenario(scenario.name) == scenario


def test_parameters_of_the_readings():
    p = Scenario("ntsm", eso=True, plant="minus", radians=True, eso_input_command=True, epsilon=6.0).params()
    assert p["controller.law"] == 0 and p["controller.use_eso"] is True
    assert p["controller.error_scale"] == 1.0 and p["controller.eso_input_measured"] is False
    assert {p[f"controller.epsilon_{c}"] for c in ("phi", "theta", "psi")} == {6.0}
    d = Scenario("ifntsm", eso=False, plant="nominal").params()
    assert d["controller.error_scale"] == pytest.approx(180.0 / math.pi, rel=1e-15)
    assert "controller.epsilon_phi" not in d  # Table 3's 20 comes from the SSP
    assert Scenario("fntsm_mn").params()["controller.alpha"] == 0.0
    assert Scenario(plant="minus").parameter_sets() == ("uncertain_minus",)


def test_default_and_aliases():
    assert run_for("default") is DEFAULT_RUN and DEFAULT_RUN.params == () and DEFAULT_RUN.parameter_sets == ()
    assert run_for("uncertain_plus").name == "ifntsm-eso-plus"
    assert run_for("nominal").parameter_sets == ("nominal",)


@pytest.mark.parametrize(
    "name",
    [
        "",
        "pid-nominal",
        "ifntsm",
        "ifntsm-eso",
        "ifntsm-up",
        "ifntsm-plus-rad-rad",
        "ifntsm-plus-epsx",
        "ifntsm-plus-eps-1",
        "ifntsm-plus-eps0",
        "ifntsm-plus-epsnan",
    ],
)
def test_bad_names_are_refused_with_the_grammar(name):
    with pytest.raises(ScenarioError, match="expected|epsilon|eps<number>"):
        parse_scenario(name)


def test_run_lists_are_unique_and_cover_the_claims():
    names = [r.name for r in paper_runs()]
    assert len(names) == len(set(names)) == 36
    assert {r.name for r in claim_runs()} <= set(names)
