"""IfntsmController.fmu driven by fmpy alone: same outputs as the core, sample-and-hold, parameter errors."""

from __future__ import annotations

import gc
import shutil
from ctypes import byref

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from fmus.controller.law import compute_control, law_constants
from fmus.controller.params import ControllerParams

AXES = ("phi", "theta", "psi")
INPUTS = (
    list(AXES)
    + [f"{a}_dot" for a in AXES]
    + ["p", "q", "r"]
    + [f"{a}_ref" for a in AXES]
    + [f"{a}_ref_dot" for a in AXES]
    + [f"{a}_ref_ddot" for a in AXES]
    + [f"D_hat_{a}" for a in AXES]
    + ["L_ach", "M_ach", "N_ach"]
)
OUTPUTS = ["L_cmd", "M_cmd", "N_cmd"] + [f"a_{a}" for a in AXES] + [f"s_{a}" for a in AXES] + [f"e_{a}" for a in AXES]


class Instance:
    """One FMU instance through fmpy's FMU2Slave with a logger that keeps the messages."""

    def __init__(self, path, params: dict, start_time: float = 0.0):
        import fmpy
        from fmpy.logging import addLoggerProxy

        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.messages: list[str] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: self.messages.append(msg.decode()))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb  # must outlive the instance
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="test",
        )
        self.fmu.instantiate(loggingOn=True, callbacks=cb)
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            self.set(name, value)

    def set(self, name, value):
        v = self.vars[name]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}[v.type](
            [v.valueReference], [value]
        )

    def set_reals(self, names, values):
        self.fmu.setReal([self.vars[n].valueReference for n in names], list(values))

    def get_reals(self, names):
        return np.array(self.fmu.getReal([self.vars[n].valueReference for n in names]))

    def close(self, terminate: bool = True):
        try:
            if terminate:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="module")
def controller_fmu(build_fmu):
    return build_fmu("controller")


def core_outputs(c, u):
    g = dict(zip(INPUTS, u, strict=True))

    def vec(names):
        return tuple(g[n] for n in names)

    out = compute_control(
        vec(AXES),
        vec([f"{a}_dot" for a in AXES]),
        vec(["p", "q", "r"]),
        vec([f"{a}_ref" for a in AXES]),
        vec([f"{a}_ref_dot" for a in AXES]),
        vec([f"{a}_ref_ddot" for a in AXES]),
        vec([f"D_hat_{a}" for a in AXES]),
        vec(["L_ach", "M_ach", "N_ach"]),
        c,
    )
    return np.array(out.U_cmd + out.a + out.s + out.e)


def random_inputs(rng):
    u = rng.uniform(-0.3, 0.3, len(INPUTS))
    u[-3:] = rng.normal(0.0, 1e5, 3)  # achieved moments, N m
    return u


@pytest.mark.parametrize(
    "params",
    [
        {},
        {
            "law": 0,
            "use_eso": True,
            "eso_input_measured": False,
            "error_scale": 1.0,
            "sigma": 0.1,
            "epsilon_theta": 6.0,
            "Ixz": 0.0,
        },
    ],
)
def test_fmu_outputs_equal_the_core(controller_fmu, params):
    rng = np.random.default_rng(11)
    c = law_constants(ControllerParams(**params))
    inst = Instance(controller_fmu, params)
    try:
        u0 = random_inputs(rng)
        inst.set_reals(INPUTS, u0)
        inst.fmu.exitInitializationMode()
        # outputs at t0 are already those of the initial inputs
        np.testing.assert_allclose(inst.get_reals(OUTPUTS), core_outputs(c, u0), rtol=1e-15, atol=0)
        for k in range(50):
            u = random_inputs(rng)
            inst.set_reals(INPUTS, u)
            held = inst.get_reals(OUTPUTS)
            np.testing.assert_array_equal(held, inst.get_reals(OUTPUTS))  # setting inputs does not recompute
            inst.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            # sample and hold: the step used the inputs present at its start; float64 through the C API is
            # exact
            np.testing.assert_allclose(inst.get_reals(OUTPUTS), core_outputs(c, u), rtol=1e-15, atol=0)
    finally:
        inst.close()


def test_bad_parameters_fail_initialization_with_their_names(controller_fmu):
    """fmi2Fatal with every bad parameter named in the log; freeing the instance afterwards must not crash.

    Regression: pythonfmu 0.7.0 double-released the slave after an exception (fmi_support.pin_before_raise).
    """
    inst = Instance(controller_fmu, {"h": 12, "beta": 0.0, "epsilon_psi": -1.0})
    try:
        with pytest.raises(FMICallException):
            inst.fmu.exitInitializationMode()
        log = "\n".join(inst.messages)
        assert "h = 12 must be a positive odd integer" in log
        assert "beta = 0 is not allowed" in log and "epsilon_psi = -1.0" in log
    finally:
        inst.close(terminate=False)
    gc.collect()  # where the double release used to segfault


def test_non_finite_input_discards_the_step_and_names_the_input(controller_fmu):
    inst = Instance(controller_fmu, {})
    try:
        inst.fmu.exitInitializationMode()
        inst.set_reals(["theta_ref"], [0.1])
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        good = inst.get_reals(OUTPUTS)
        inst.set_reals(["q"], [float("nan")])
        with pytest.raises(FMICallException, match="discard"):
            inst.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
        assert any("input q = nan is not finite" in m for m in inst.messages), inst.messages
        np.testing.assert_array_equal(inst.get_reals(OUTPUTS), good)  # nothing half-written
        inst.set_reals(["q"], [0.0])
        inst.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)  # usable again
    finally:
        inst.close()


def test_model_description_declares_units_and_tight_dependencies(controller_fmu):
    md = read_model_description(str(controller_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["L_cmd"].unit == "N.m" and by_name["a_theta"].unit == "rad/s2" and by_name["Ix"].unit == "kg.m2"
    assert all(v.description for v in md.modelVariables)
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert "L_ach" not in deps["M_cmd"] and "theta_ref_ddot" in deps["M_cmd"]
    assert deps["e_phi"] == {"phi", "theta", "psi", "phi_ref", "theta_ref", "psi_ref"}
    assert "L_ach" in deps["a_phi"]
