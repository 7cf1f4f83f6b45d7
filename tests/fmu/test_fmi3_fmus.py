"""The FMI 3.0 editions (``fmus.build3``): valid, the same interface as the FMI 2.0 editions, FMU state as in 2.0.

Each edition is built once per session (``build_fmu3``) and driven through fmpy by the project's harness
(``orchestrator.testing``), which takes either edition.
"""

from __future__ import annotations

import zipfile

import fmpy
import pytest
from fmpy.validation import validate_fmu

from fmus.build import FMUS
from orchestrator import SimulationError
from orchestrator.fmi3 import Fmi3Model, open_fmu
from orchestrator.testing import FmuHarness

NAMES = sorted(FMUS)


def _interface(model) -> dict:
    """Everything a host sees of a variable but its value reference and the type's spelling."""
    return {
        n: (v.type, v.causality, v.variability, v.unit, v.description, v.start)
        for n, v in model.variables.items()
        if v.causality != "independent"
    }


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_edition_is_valid_and_declares_what_the_fmi2_edition_declares(build_fmu, build_fmu3, name):
    fmu3 = build_fmu3(name)
    assert validate_fmu(str(fmu3)) == [], "fmpy validate finds problems"
    assert fmpy.read_model_description(str(fmu3)).fmiVersion == "3.0"
    m2, m3 = open_fmu(build_fmu(name), "2.0"), open_fmu(fmu3, "3.0")
    assert isinstance(m3, Fmi3Model) and not isinstance(m2, Fmi3Model)
    assert _interface(m3) == _interface(m2)
    assert m3.dependencies == m2.dependencies  # <ModelStructure> outputs and their dependencies, by name
    assert m3.model_identifier == m2.model_identifier == FMUS[name].model_identifier
    assert [v.name for v in m3.variables.values() if v.causality == "independent"] == ["time"]
    md3 = fmpy.read_model_description(str(fmu3))
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
    assert sorted(u.variable.name for u in md3.initialUnknowns) == sorted(m2.output_names())


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_edition_carries_the_same_cores_in_its_own_package(build_fmu, build_fmu3, name):
    """Same core bytes as the 2.0 edition, under ``<package>_fmi3`` (both editions can share a process)."""
    pkg = FMUS[name].package
    with zipfile.ZipFile(build_fmu(name)) as z2, zipfile.ZipFile(build_fmu3(name)) as z3:
        core2 = {n.split("/", 2)[2]: z2.read(n) for n in z2.namelist() if n.startswith(f"resources/{pkg}/")}
        core3 = {n.split("/", 2)[2]: z3.read(n) for n in z3.namelist() if n.startswith(f"resources/{pkg}_fmi3/")}
        assert not [n for n in z3.namelist() if n.startswith(("sources/", f"resources/{pkg}/"))]
    assert set(core3) == set(core2) | {"slave.py"}
    for module in {m for m in core2 if m.endswith(".py")} - {"fmi_support.py"}:
        assert core3[module] == core2[module], module  # extensions differ: each compiled under its package's name
    assert b"Fmi3Slave" in core3["fmi_support.py"] and f"{pkg}_fmi3.".encode() in core3["slave.py"]


def _plant_run(path, serialized: bool):
    with FmuHarness(path, {"allocation": True}) as h:
        h.initialize(start_time=0.0)
        h.set(M_cmd=1.0e4)
        for _ in range(10):
            h.step(0.001)
        saved = h.get_state()
        data = h.serialize_state(saved)
        for _ in range(10):
            h.step(0.001)
        straight = h.get("theta", "q", "delta_ie_l")
        state = h.deserialize_state(data) if serialized else saved
        h.set_state(state, time=0.01)
        for _ in range(10):
            h.step(0.001)
        again = h.get("theta", "q", "delta_ie_l")
        return straight, again, h.time


@pytest.mark.parametrize("serialized", [False, True], ids=["get-set", "serialize"])
def test_fmu_state_of_the_fmi3_plant_replays_the_steps_as_in_fmi2(build_fmu, build_fmu3, serialized):
    straight3, again3, t3 = _plant_run(build_fmu3("plant"), serialized)
    straight2, _, _ = _plant_run(build_fmu("plant"), serialized)
    assert again3 == straight3  # the restored state replays the same steps exactly (same code, same doubles)
    assert straight3 == straight2  # and the 3.0 edition computes what the 2.0 edition does
    assert t3 == pytest.approx(0.02, abs=1e-15)


def test_fmi3_command_refuses_a_start_time_it_cannot_know(build_fmu3):
    """pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime: a time-dependent slave says so."""
    with FmuHarness(build_fmu3("command")) as h:
        h.initialize(start_time=1.0)
        with pytest.raises(SimulationError, match=r"runs from t = 0 s only .*startTime"):
            h.step(0.001)


def test_fmi3_controller_runs_from_any_start_time(build_fmu3):
    with FmuHarness(build_fmu3("controller")) as h:
        h.initialize(start_time=1.0)
        h.step(0.001)
        assert h.time == pytest.approx(1.001, abs=1e-12)
