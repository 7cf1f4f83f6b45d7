"""BwbAircraft.fmu built and driven standalone through fmpy: interface contract, same trajectory as the core,
clear errors, FMU state save/restore."""

from __future__ import annotations

import math
import shutil

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Discard,
)
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from fmus.plant.model import OUTPUT_NAMES, build_model, simulate
from fmus.plant.params import AircraftParams

CONTRACT = {
    # name: (causality, unit), from the interface list
    **{n: ("input", "N.m") for n in ("L_cmd", "M_cmd", "N_cmd")},
    **{f"delta_{s}_cmd": ("input", "rad") for s in ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")},
    **{n: ("output", "rad") for n in ("phi", "theta", "psi", "alpha", "beta")},
    **{n: ("output", "rad/s") for n in ("p", "q", "r", "phi_dot", "theta_dot", "psi_dot")},
    **{n: ("output", "m/s") for n in ("u", "v", "w", "V")},
    "h": ("output", "m"),
    **{f"delta_{s}": ("output", "rad") for s in ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")},
    **{n: ("output", "N.m") for n in ("L_ctrl", "M_ctrl", "N_ctrl", "L_ach", "M_ach", "N_ach")},
    **{n: ("output", "rad/s2") for n in ("D_phi", "D_theta", "D_psi")},
    **{n: ("parameter", "") for n in ("k_I", "k_C", "allocation")},
    **{n: ("parameter", "m") for n in ("dx_cg", "dy_cg", "dz_cg")},
    "t_uncertainty": ("parameter", "s"),
    "max_substep": ("parameter", "s"),
    "m": ("parameter", "kg"),
    "I_xz": ("parameter", "kg.m2"),
}


@pytest.fixture(scope="module")
def fmu(build_fmu):
    return build_fmu("plant")


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(str(fmu))


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    d = extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("plant_fmu")))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def test_fmpy_validate_finds_no_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_interface_contract(md):
    by_name = {v.name: v for v in md.modelVariables}
    for name, (causality, unit) in CONTRACT.items():
        assert name in by_name, name
        v = by_name[name]
        assert v.causality == causality, name
        assert (v.unit or "") == unit, name
        assert v.description, name
    # every Table 1 / derivative / actuator parameter of the core is an FMU parameter
    from dataclasses import fields

    params = {f.name for f in fields(AircraftParams)}
    assert params == {v.name for v in md.modelVariables if v.causality == "parameter"}
    # state outputs do not feed through from the inputs within a step
    assert all(u.dependencies == [] for u in md.outputs)


class _Log:
    """fmpy callbacks that collect the FMU's log messages (fmi-notes.md recipe)."""

    def __init__(self):
        self.messages: list[str] = []
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)

    def _log(self, env, instance, status, category, message):
        self.messages.append(message.decode())

    def text(self) -> str:
        return "\n".join(self.messages)


def _slave(md, unzipped, log=None, parameters=None, t0=0.0):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="plant")  # fmt: skip
    if log is None:
        s.instantiate()
    else:
        s.instantiate(loggingOn=True, callbacks=log.callbacks)
    s.setupExperiment(startTime=t0)
    s.enterInitializationMode()
    for name, value in (parameters or {}).items():
        if isinstance(value, bool):
            s.setBoolean([vr[name]], [value])
        else:
            s.setReal([vr[name]], [value])
    return s, vr


def test_simulate_fmu_gives_the_core_trajectory(fmu):
    """fmpy.simulate_fmu, constant moment commands (start values of the inputs) vs the core, 2 s at 1 ms."""
    cmd = {"L_cmd": 2e5, "M_cmd": -3e5, "N_cmd": 5e4}
    res = simulate_fmu(
        str(fmu),
        stop_time=2.0,
        step_size=1e-3,
        output_interval=1e-3,
        start_values=cmd,
        output=list(OUTPUT_NAMES),
    )
    model = build_model(AircraftParams())
    times, rows = simulate(model, 2.0, 1e-3, lambda t, out: (2e5, -3e5, 5e4))
    core = np.array(rows)
    assert len(res) == len(times)
    assert_allclose(res["time"], times, rtol=0, atol=1e-12)
    for j, name in enumerate(OUTPUT_NAMES):
        # same code, same operations; fmpy's step sizes (n+1)h - nh differ from h by rounding only
        scale = max(1.0, np.max(np.abs(core[:, j])))
        assert_allclose(res[name], core[:, j], rtol=0, atol=1e-9 * scale, err_msg=name)
    assert np.ptp(res["phi"]) > 0.01  # the commands really moved the aircraft


def _doublet(t):
    """A pitch/roll doublet the manual loop and the core both see at the communication points."""
    L = 3e5 if 0.2 <= t < 0.6 else (-3e5 if 0.6 <= t < 1.0 else 0.0)
    M = -4e5 if 0.3 <= t < 0.8 else 0.0
    return (L, M, 2e4 * math.sin(3 * t))


def test_manual_fmu2slave_loop_gives_the_core_trajectory(md, unzipped):
    params = {"k_I": 0.3, "k_C": -0.3, "dx_cg": 0.78, "dy_cg": 0.156, "dz_cg": 0.156, "t_uncertainty": 0.5}
    s, vr = _slave(md, unzipped, parameters=params)
    s.exitInitializationMode()
    out_refs = [vr[n] for n in OUTPUT_NAMES]
    in_refs = [vr[n] for n in ("L_cmd", "M_cmd", "N_cmd")]
    dt, n = 2e-3, 750
    fmu_rows = [s.getReal(out_refs)]
    for k in range(n):
        t = k * dt
        s.setReal(in_refs, list(_doublet(t)))
        s.doStep(t, dt)
        fmu_rows.append(s.getReal(out_refs))
    s.terminate()
    s.freeInstance()
    model = build_model(AircraftParams(**params))
    _, rows = simulate(model, n * dt, dt, lambda t, out: _doublet(t))
    core, got = np.array(rows), np.array(fmu_rows)
    # identical time points (k dt) and operations: equal to the last bit
    assert np.array_equal(got, core)
    assert np.ptp(got[:, OUTPUT_NAMES.index("D_theta")]) > 0.1  # the uncertainty acted


def test_bare_airframe_inputs_drive_the_surfaces(md, unzipped):
    s, vr = _slave(md, unzipped, parameters={"allocation": False})
    s.exitInitializationMode()
    trim = s.getReal([vr["delta_e_trim"]])[0]
    names = ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")
    cmd = [trim, trim, trim + 0.05, trim - 0.05, 0.0, 0.1]
    s.setReal([vr[f"delta_{n}_cmd"] for n in names], cmd)
    s.setReal([vr["M_cmd"]], [1e9])  # ignored without allocation
    for k in range(1000):
        s.doStep(k * 1e-3, 1e-3)
    got = s.getReal([vr[f"delta_{n}"] for n in names])
    s.terminate()
    s.freeInstance()
    assert_allclose(got, cmd, atol=1e-9)  # 1 s = 20 actuator time constants


def test_outputs_before_the_first_step_are_the_trim(md, unzipped):
    s, vr = _slave(md, unzipped)
    s.exitInitializationMode()
    theta, alpha, q, thrust = s.getReal([vr[n] for n in ("theta", "alpha", "q", "thrust")])
    s.terminate()
    s.freeInstance()
    assert theta == alpha and math.degrees(theta) == pytest.approx(3.85, abs=0.005) and q == 0.0
    assert thrust == pytest.approx(33700, abs=50)


def test_bad_parameters_fail_initialization_naming_them(md, unzipped):
    log = _Log()
    s, _ = _slave(md, unzipped, log=log, parameters={"m": -1.0, "tau_act": 0.0})
    with pytest.raises(FMICallException):
        s.exitInitializationMode()
    s.freeInstance()
    assert "plant: parameter m = -1 must be > 0 kg" in log.text()
    assert "tau_act = 0 must be > 0 s" in log.text()


def test_theta_at_90_deg_fails_do_step_with_a_message(md, unzipped):
    log = _Log()
    params = {"aero_on": False, "gravity_on": False, "thrust_on": False, "q_0": 1.0}
    s, _ = _slave(md, unzipped, log=log, parameters=params)
    s.exitInitializationMode()
    with pytest.raises(FMICallException) as info:
        for k in range(300):
            s.doStep(k * 0.01, 0.01)
    assert info.value.status == fmi2Discard
    s.terminate()
    s.freeInstance()
    assert "plant: theta reached 89.9" in log.text() and "at t = 1.502 s" in log.text()


def test_non_finite_input_is_refused(md, unzipped):
    log = _Log()
    s, vr = _slave(md, unzipped, log=log)
    s.exitInitializationMode()
    s.setReal([vr["M_cmd"]], [float("nan")])
    with pytest.raises(FMICallException):
        s.doStep(0.0, 1e-3)
    s.freeInstance()
    assert "plant: input M_cmd = nan at t = 0 s is not finite" in log.text()


def test_fmu_state_get_set_and_serialize_restore_the_hidden_state(md, unzipped):
    s, vr = _slave(md, unzipped, parameters={"dx_cg": 0.78, "k_C": 0.3, "t_uncertainty": 0.3})
    s.exitInitializationMode()
    refs = [vr[n] for n in OUTPUT_NAMES]
    for k in range(200):
        s.setReal([vr["L_cmd"]], [1e5])
        s.doStep(k * 1e-3, 1e-3)
    saved = s.getFMUstate()
    blob = s.serializeFMUstate(saved)

    def run_on(slave):
        for k in range(200, 400):
            slave.setReal([vr["L_cmd"]], [-2e5])
            slave.doStep(k * 1e-3, 1e-3)
        return slave.getReal(refs)

    first = run_on(s)
    s.setFMUstate(saved)
    assert s.getReal(refs) != first  # really went back
    again = run_on(s)
    restored = s.deSerializeFMUstate(blob)
    s.setFMUstate(restored)
    third = run_on(s)
    s.freeFMUstate(saved)
    s.freeFMUstate(restored)
    s.terminate()
    s.freeInstance()
    assert first == again == third
    # a fresh instance, never initialized, restored from the bytes (parameters included) continues identically
    fresh, _ = _slave(md, unzipped)
    state = fresh.deSerializeFMUstate(blob)
    fresh.setFMUstate(state)
    fourth = run_on(fresh)
    fresh.freeFMUstate(state)
    fresh.freeInstance()
    assert fourth == first
