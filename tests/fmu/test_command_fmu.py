"""AttitudeCommand.fmu driven by fmpy alone: same references as the core, paper defaults, parameter errors."""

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

from fmus.command.generator import advance_states, command_channels, initial_states, references
from fmus.command.params import CommandParams

OUTPUTS = [f"{a}{s}" for a in ("phi", "theta", "psi") for s in ("_ref", "_ref_dot", "_ref_ddot")]


class Instance:
    """One FMU instance through fmpy's FMU2Slave, FMU log messages kept in ``messages``."""

    def __init__(self, path, params: dict, start_time: float = 0.0):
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
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            setter = self.fmu.setInteger if self.vars[name].type == "Integer" else self.fmu.setReal
            setter([self.vars[name].valueReference], [value])

    def get_reals(self, names):
        return np.array(self.fmu.getReal([self.vars[n].valueReference for n in names]))

    def close(self, terminate=True):
        try:
            if terminate:
                self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="module")
def command_fmu(build_fmu):
    return build_fmu("command")


FILTERED = {
    "phi_wn": 3.0,
    "phi_zeta": 0.7,
    "theta_shape": 2,
    "theta_wn": 5.0,
    "psi_shape": 3,
    "psi_amplitude": 0.05,
    "psi_frequency": 0.4,
    "psi_wn": 8.0,
    "psi_t_on": 1.0,
}


@pytest.mark.parametrize(
    "params, h, t0",
    [({}, 1e-3, 0.0), (FILTERED, 7e-3, 0.0), (FILTERED, 1e-3, 0.5)],
    ids=["paper-defaults", "filtered-7ms", "filtered-start-0.5s"],
)
def test_fmu_references_equal_the_core(command_fmu, params, h, t0):
    chans = command_channels(CommandParams(**params))
    inst = Instance(command_fmu, params, start_time=t0)
    try:
        inst.fmu.exitInitializationMode()
        states = initial_states(chans, t0)
        np.testing.assert_array_equal(inst.get_reals(OUTPUTS), np.ravel(references(states, chans, t0)))
        n = int(round((10.0 - t0) / h))
        for k in range(n):
            t = t0 + k * h  # t0 + k h on the integer counter, as the dev guide asks of masters
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            states = advance_states(states, chans, t, h)
            # same code, same float64 times through the C API: bit-identical
            np.testing.assert_array_equal(inst.get_reals(OUTPUTS), np.ravel(references(states, chans, t + h)))
    finally:
        inst.close()


def test_default_commands_are_the_papers_pulses(command_fmu):
    inst = Instance(command_fmu, {})
    try:
        inst.fmu.exitInitializationMode()
        seen = {}
        for k in range(9000):
            inst.fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
            if k + 1 in (1999, 2000, 5000, 7999, 8000):
                seen[k + 1] = inst.get_reals(["phi_ref", "theta_ref", "psi_ref"])
    finally:
        inst.close()
    deg = math.radians
    np.testing.assert_allclose(seen[1999], [0.0, deg(3.85), 0.0], atol=1e-15)
    np.testing.assert_allclose(seen[2000], [deg(5.0), deg(3.85) + deg(4.0), 0.0], atol=1e-15)  # on at 2 s
    np.testing.assert_allclose(seen[7999], seen[5000], atol=1e-15)
    np.testing.assert_allclose(seen[8000], seen[1999], atol=1e-15)  # off at 8 s


def test_bad_parameters_fail_initialization_with_their_names(command_fmu):
    inst = Instance(command_fmu, {"phi_shape": 7, "theta_t_off": 1.0, "psi_wn": -2.0})
    try:
        with pytest.raises(FMICallException):
            inst.fmu.exitInitializationMode()
        log = "\n".join(inst.messages)
        assert "phi_shape = 7" in log and "theta_t_off = 1.0" in log and "psi_wn = -2.0" in log
    finally:
        inst.close(terminate=False)
    # pythonfmu 0.7.0 used to double-release a failed instance here (fmi_support.pin_before_raise)
    gc.collect()


def test_outputs_depend_on_nothing(command_fmu):
    md = read_model_description(str(command_fmu))
    assert all(u.dependencies == [] for u in md.outputs)
    assert {v.name: v.unit for v in md.modelVariables}["theta_ref_ddot"] == "rad/s2"
