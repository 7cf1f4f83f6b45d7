"""The min/max each FMU declares for its parameters (the params classes' ``LIMITS``) agree with the cores' checks.

Inside the declared closed range the defaults sit; beyond either end the core's ``check_params`` refuses the
value and names the parameter, so a host that range-checks against the modelDescription never refuses what the
FMU would accept.
"""

from __future__ import annotations

import dataclasses
import re

import pytest

from fmus.command.params import CommandParams
from fmus.command.params import check_params as check_command
from fmus.controller.params import ControllerParams
from fmus.controller.params import check_params as check_controller
from fmus.eso.params import EsoParams
from fmus.eso.params import check_params as check_eso
from fmus.fmi_support import parameter_vars
from fmus.plant.params import AircraftParams
from fmus.plant.params import check_params as check_plant
from fmus.sensors.params import SensorParams
from fmus.sensors.params import check_params as check_sensors
from fmus.slave_common import Var

CLASSES = {
    "plant": (AircraftParams, check_plant),
    "controller": (ControllerParams, check_controller),
    "eso": (EsoParams, check_eso),
    "command": (CommandParams, check_command),
    "sensors": (SensorParams, check_sensors),
}
CASES = [(fmu, name) for fmu, (cls, _) in CLASSES.items() for name in cls.LIMITS]


def _beyond(bound, kind, direction: int):
    """A value just outside ``bound`` (direction -1: below a min, +1: above a max)."""
    if kind is int:
        return int(bound) + direction
    return float(bound) + direction * max(1e-6, 1e-6 * abs(bound))


def test_the_paper_parameters_carry_the_limits_the_task_names():
    assert ControllerParams.LIMITS["law"] == (0, 2)
    assert AircraftParams.LIMITS["actuator_order"] == (1, 2)
    assert AircraftParams.LIMITS["k_I"][0] == AircraftParams.LIMITS["k_C"][0] == -1.0
    assert AircraftParams.LIMITS["tau_act"] == (0.0, None)


@pytest.mark.parametrize(("fmu", "name"), CASES)
def test_defaults_inside_and_values_beyond_each_bound_refused_by_the_core(fmu, name):
    cls, check = CLASSES[fmu]
    default = cls()
    kind = type(getattr(default, name))
    lo, hi = cls.LIMITS[name]
    assert lo is not None or hi is not None
    value = getattr(default, name)
    assert (lo is None or value >= lo) and (hi is None or value <= hi), (name, value)
    for bound, direction in ((lo, -1), (hi, +1)):
        if bound is None:
            continue
        assert isinstance(bound, int if kind is int else float), f"{name}: bound {bound!r} of type {kind}"
        problems = check(dataclasses.replace(default, **{name: _beyond(bound, kind, direction)}))
        assert any(re.match(rf"{name} = ", p) for p in problems), (name, bound, problems)


@pytest.mark.parametrize("fmu", sorted(CLASSES))
def test_parameter_vars_carry_the_limits(fmu):
    cls, _ = CLASSES[fmu]
    by_name = {v.name: v for v in parameter_vars(cls)}
    for name, (lo, hi) in cls.LIMITS.items():
        assert (by_name[name].min, by_name[name].max) == (lo, hi)
    free = [v for v in by_name.values() if v.name not in cls.LIMITS]
    assert all(v.min is None and v.max is None and not v.limit_attributes() for v in free)


def test_limit_attributes_are_written_as_fmi_numbers():
    assert Var("x", "parameter", "s", "d", min=0.0, max=0.1).limit_attributes() == {"min": "0.0", "max": "0.1"}
    assert Var("n", "parameter", "", "d", kind=int, min=1).limit_attributes() == {"min": "1"}


def test_a_limit_on_no_parameter_is_a_build_error():
    @dataclasses.dataclass(frozen=True)
    class P:
        a: float = dataclasses.field(default=1.0, metadata={"unit": "", "description": "a"})
        LIMITS = {"b": (0.0, None)}  # noqa: RUF012 - a plain class attribute is enough here

    with pytest.raises(ValueError, match="P.LIMITS names no parameter: b"):
        parameter_vars(P)
