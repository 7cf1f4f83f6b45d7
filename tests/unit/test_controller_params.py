"""Controller parameter checks: every parameter rule rejected with a message naming the parameter."""

from __future__ import annotations

import dataclasses

import pytest

from fmus.controller.params import ControllerParams, check_params
from fmus.fmi_support import parameter_vars


def test_table3_defaults_are_valid():
    p = ControllerParams()
    assert check_params(p) == []
    assert (p.law, p.h, p.g, p.m, p.n, p.alpha, p.beta, p.gamma, p.sigma) == (
        2,
        13,
        11,
        11,
        9,
        1.0,
        1.0,
        1.0,
        0.8,
    )
    assert (p.epsilon_phi, p.epsilon_theta, p.epsilon_psi) == (20.0, 20.0, 20.0)


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"h": 12}, "h = 12 must be a positive odd integer"),
        ({"g": 10}, "g = 10 must be a positive odd integer"),
        ({"m": 10}, "m = 10 must be a positive odd integer"),
        ({"n": 8}, "n = 8 must be a positive odd integer"),
        ({"h": 23, "g": 11}, "h/g = 23/11 must satisfy 2 > h/g > 1"),
        ({"h": 11, "g": 13}, "h/g = 11/13 must satisfy 2 > h/g > 1"),
        ({"h": 11, "g": 11}, "h/g = 11/11"),
        ({"m": 9, "n": 9}, "m = 9 must be greater than n = 9"),
        ({"alpha": -1.0}, "alpha = -1.0 must be >= 0"),
        ({"beta": -1.0}, "beta = -1.0 must be >= 0"),
        ({"gamma": -0.5}, "gamma = -0.5 must be >= 0"),
        ({"beta": 0.0}, "beta = 0 is not allowed"),
        ({"epsilon_phi": -1.0}, "epsilon_phi = -1.0 must be >= 0"),
        ({"epsilon_theta": -1.0}, "epsilon_theta"),
        ({"epsilon_psi": -1.0}, "epsilon_psi"),
        ({"sigma": -0.1}, "sigma = -0.1 must be >= 0"),
        ({"law": 3}, "law = 3 must be 0 (NTSM), 1 (FNTSM) or 2 (IFNTSM)"),
        ({"error_scale": 0.0}, "error_scale = 0.0 must be > 0"),
        ({"Iy": 0.0}, "Iy = 0.0 must be > 0"),
        ({"Ixz": 2.0e6}, "Ixz = 2000000.0 makes the inertia singular"),
        ({"alpha": float("nan")}, "alpha = nan is not finite"),
    ],
)
def test_bad_parameter_is_named(changes, needle):
    problems = check_params(dataclasses.replace(ControllerParams(), **changes))
    assert any(needle in msg for msg in problems), problems


def test_all_problems_are_reported_together():
    problems = check_params(ControllerParams(h=12, beta=0.0, epsilon_psi=-2.0))
    assert len(problems) >= 3


def test_every_parameter_has_a_description_and_a_known_unit():
    from fmus.build import UNITS

    for v in parameter_vars(ControllerParams):
        assert v.description and (v.unit == "" or v.unit in UNITS)
