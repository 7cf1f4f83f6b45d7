"""NonlinearEso.fmu driven by fmpy alone: same states as the core, initialization, parameter errors."""

from __future__ import annotations

import gc
import math
import shutil

import fmpy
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

from fmus.eso.observer import eso_gains, initial_state, step_observer
from fmus.eso.params import EsoParams

AXES = ("phi", "theta", "psi")
INPUTS = list(AXES) + [f"a_{a}" for a in AXES]
OUTPUTS = [f"{a}_hat" for a in AXES] + [f"{a}_dot_hat" for a in AXES] + [f"D_hat_{a}" for a in AXES]


class Instance:
    """One FMU instance through fmpy's FMU2Slave, FMU log messages kept in ``messages``."""

    def __init__(self, path, params: dict):
        md = read_model_description(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.dir = extract(str(path))
        self.messages: list[str] = []
        self._cb = fmi2CallbackFunctions()  # must outlive the instance
        self._cb.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, msg: self.messages.append(msg.decode()))
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="test",
        )
        self.fmu.instantiate(loggingOn=True, callbacks=self._cb)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            self.fmu.setReal([self.vars[name].valueReference], [value])

    def set_reals(self, names, values):
        self.fmu.setReal([self.vars[n].valueReference for n in names], list(values))

    def get_reals(self, names):
        return np.array(self.fmu.getReal([self.vars[n].valueReference for n in names]))

    def close(self, terminate=True):
        try:
            if terminate:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


def inputs_at(t: float) -> list[float]:
    """Angles [rad] and control accelerations [rad/s^2] that move all three channels."""
    return [
        0.05 * math.sin(3.0 * t),
        0.07 + 0.04 * math.sin(2.0 * t + 1.0),
        0.02 * math.cos(1.5 * t),
        0.8 * math.sin(5.0 * t),
        -0.3,
        0.5 * math.cos(4.0 * t),
    ]


@pytest.fixture(scope="module")
def eso_fmu(build_fmu):
    return build_fmu("eso")


@pytest.mark.parametrize("params", [{}, {"beta1": 90.0, "delta2": 0.003, "alpha3": 0.5, "max_substep": 2.5e-4}])
def test_fmu_states_equal_the_core(eso_fmu, params):
    g = eso_gains(EsoParams(**params))
    inst = Instance(eso_fmu, params)
    try:
        u = inputs_at(0.0)
        inst.set_reals(INPUTS, u)
        inst.fmu.exitInitializationMode()
        z = initial_state(tuple(u[:3]))
        np.testing.assert_array_equal(inst.get_reals(OUTPUTS), np.array(z).T.ravel())  # z1 = y, z2 = z3 = 0
        # a variable communication step is allowed: 1 ms to 0.3 s, 2.5 ms (3 sub-steps) to 0.4 s, 1 ms to 0.46
        # s
        steps = (
            [(k * 1e-3, 1e-3) for k in range(300)]
            + [(0.3 + k * 2.5e-3, 2.5e-3) for k in range(40)]
            + [(0.4 + k * 1e-3, 1e-3) for k in range(60)]
        )
        for t, h in steps:
            u = inputs_at(t)
            inst.set_reals(INPUTS, u)
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            z = step_observer(z, tuple(u[:3]), tuple(u[3:]), h, g)
            # same code, same float64 inputs through the C API: bit-identical
            np.testing.assert_array_equal(inst.get_reals(OUTPUTS), np.array(z).T.ravel())
    finally:
        inst.close()


def test_bad_parameters_fail_initialization_with_their_names(eso_fmu):
    inst = Instance(eso_fmu, {"beta1": 0.0, "alpha2": 1.5, "delta3": -1.0})
    try:
        with pytest.raises(FMICallException):
            inst.fmu.exitInitializationMode()
        log = "\n".join(inst.messages)
        assert "beta1 = 0.0 must be > 0" in log and "alpha2 = 1.5" in log and "delta3 = -1.0" in log
    finally:
        inst.close(terminate=False)
    # pythonfmu 0.7.0 used to double-release a failed instance here (fmi_support.pin_before_raise)
    gc.collect()


def test_non_finite_input_discards_the_step_and_keeps_the_state(eso_fmu):
    inst = Instance(eso_fmu, {})
    try:
        inst.fmu.exitInitializationMode()
        inst.set_reals(INPUTS, inputs_at(0.0))
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
        good = inst.get_reals(OUTPUTS)
        inst.set_reals(["a_theta"], [float("inf")])
        with pytest.raises(FMICallException, match="discard"):
            inst.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
        assert any("input a_theta = inf is not finite" in m for m in inst.messages), inst.messages
        np.testing.assert_array_equal(inst.get_reals(OUTPUTS), good)
    finally:
        inst.close()


def test_outputs_are_states_without_feedthrough(eso_fmu):
    md = read_model_description(str(eso_fmu))
    assert all(u.dependencies == [] for u in md.outputs)
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["D_hat_theta"] == "rad/s2" and units["phi_dot_hat"] == "rad/s" and units["delta2"] == "rad"
