"""Each FMU declares min/max on the parameters its model limits, in both FMI editions, and hosts use them.

The declared values are the params classes' ``LIMITS`` (``tests/unit/test_param_limits.py`` holds them to the
cores' checks); here the built modelDescriptions carry them (fmpy validates the FMUs, start values inside) and
``cosim check --param`` refuses a value outside them before any FMU runs.
"""

from __future__ import annotations

import pytest
from fmpy.validation import validate_fmu
from testkit import sspkit as k

from fmus.build import FMUS
from fmus.command.params import CommandParams
from fmus.controller.params import ControllerParams
from fmus.eso.params import EsoParams
from fmus.plant.params import AircraftParams
from fmus.sensors.params import SensorParams
from orchestrator.cli import main
from orchestrator.fmi3 import open_fmu

PARAMS = {
    "plant": AircraftParams,
    "controller": ControllerParams,
    "eso": EsoParams,
    "command": CommandParams,
    "sensors": SensorParams,
}


@pytest.mark.parametrize("edition", ["2.0", "3.0"])
@pytest.mark.parametrize("name", sorted(FMUS))
def test_built_fmu_declares_the_limits(build_fmu, build_fmu3, name, edition):
    fmu = build_fmu(name) if edition == "2.0" else build_fmu3(name)
    model = open_fmu(fmu, edition)
    limits = PARAMS[name].LIMITS
    for var in model.variables.values():
        lo, hi = limits.get(var.name, (None, None)) if var.causality == "parameter" else (None, None)
        assert (var.min, var.max) == (lo, hi), (var.name, var.min, var.max)
    if edition == "3.0":  # the 2.0 editions are validated by fmus.build itself; 3.0 here, min/max included
        assert validate_fmu(str(fmu)) == []


def test_cosim_check_refuses_a_parameter_outside_the_declared_range(build_fmu, tmp_path, capsys):
    comp = k.component("controller", "IfntsmController.fmu", [k.connector("L_cmd", "output", unit="N.m")])
    folder = k.write_ssp_dir(tmp_path / "ssp", k.ssd(k.system("root", [comp])), {"controller": build_fmu("controller")})
    assert main(["check", str(folder), "--param", "controller.law=2"]) == 0
    capsys.readouterr()
    assert main(["check", str(folder), "--param", "controller.law=3", "--param", "controller.h=0"]) == 1
    err = capsys.readouterr().err
    assert "parameter 'controller.law' = 3 (from --param) is above the FMU's declared maximum 2" in err
    assert "parameter 'controller.h' = 0 (from --param) is below the FMU's declared minimum 1" in err
    assert "Traceback" not in err
