"""Plant parameters: paper values, metadata the FMU builder needs, and one clear problem per bad value."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import pytest

from fmus.build import UNITS
from fmus.plant.params import AircraftParams, check_params


def test_defaults_are_the_paper_values_and_valid():
    p = AircraftParams()
    assert check_params(p) == []
    # Table 1
    assert (p.m, p.S, p.b, p.c_A) == (109260.0, 407.0, 72.9, 7.8)
    assert (p.I_x, p.I_y, p.I_z, p.I_xz) == (2007535.0, 2183303.0, 1128960.0, -71383.0)
    assert (p.h_0, p.Ma_0, p.C_L0, p.C_Lalpha) == (12000.0, 0.6, 0.1752, 5.36)
    assert math.degrees(p.alpha_0) == pytest.approx(3.85)
    # Table 2
    for name in ("delta_max_ie", "delta_max_oe", "delta_max_dr"):
        assert math.degrees(getattr(p, name)) == pytest.approx(20.0)
    for name in ("rate_max_ie", "rate_max_oe", "rate_max_dr"):
        assert math.degrees(getattr(p, name)) == pytest.approx(100.0)
    # Section 4: uncertainty from the fifth second, none by default
    assert (p.t_uncertainty, p.k_I, p.k_C, p.dx_cg) == (5.0, 0.0, 0.0, 0.0)


def test_every_field_has_a_known_unit_and_a_description():
    for f in fields(AircraftParams):
        assert f.metadata["unit"] == "" or f.metadata["unit"] in UNITS, f.name
        assert len(f.metadata["description"]) > 10, f.name


@pytest.mark.parametrize(
    "change, words",
    [
        ({"m": -1.0}, "m = -1 must be > 0 kg"),
        ({"tau_act": 0.0}, "tau_act = 0 must be > 0 s"),
        ({"delta_max_oe": 0.0}, "delta_max_oe = 0 must be > 0 rad"),
        ({"rate_max_dr": -1.0}, "rate_max_dr = -1 must be > 0 rad/s"),
        ({"max_substep": 0.0}, "max_substep = 0 must be > 0 s"),
        ({"k_I": -1.0}, "k_I = -1 must be > -1"),
        ({"k_C": -2.0}, "k_C = -2 must be > -1"),
        ({"h_0": 40000.0}, "h_0 = 40000 m is outside"),
        ({"Ma_0": 1.2}, "Ma_0 = 1.2"),
        ({"I_xz": -3e6}, "not positive definite"),
        ({"dx_cg": 50.0}, "CG offset (50, 0, 0) m is too large"),
        ({"I_y": float("nan")}, "I_y = nan must be a finite number"),
    ],
)
def test_bad_values_are_named(change, words):
    problems = check_params(replace(AircraftParams(), **change))
    assert any(words in msg for msg in problems), problems


def test_all_problems_are_collected():
    problems = check_params(replace(AircraftParams(), m=-1.0, S=0.0, tau_act=-0.1))
    assert len(problems) == 3
    assert [msg.split(" ")[0] for msg in problems] == ["m", "S", "tau_act"]
