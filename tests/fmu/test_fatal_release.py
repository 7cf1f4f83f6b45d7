"""Regression: a host that frees an FMU instance after fmi2Fatal must not crash (pythonfmu 0.7.0 double release).

FMI 2.0 allows no call at all after fmi2Fatal, and the project's own harness and master never free such an
instance (``orchestrator.fmi.FmuInstance.free``). Other hosts do (fmpy's FMU2Slave users, many tools), and
pythonfmu 0.7.0 then released the slave's Python objects twice: a later garbage collection segfaulted the host.
The slaves pin themselves before raising (``fmus.fmi_support.pin_before_raise``); this test is the host that
frees, so it drives fmpy's FMU2Slave directly. Each FMU fails initialization on bad parameters (the messages are
checked in its own test file), is freed, and the interpreter must survive a full garbage collection.
"""

from __future__ import annotations

import gc
import shutil

import fmpy
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Fatal,
)

BAD_PARAMETERS = {
    "plant": {"m": -1.0, "tau_act": 0.0},
    "controller": {"h": 12, "beta": 0.0, "epsilon_psi": -1.0},
    "eso": {"beta1": 0.0, "alpha2": 1.5, "delta3": -1.0},
    "command": {"phi_shape": 7, "theta_t_off": 1.0, "psi_wn": -2.0},
}


@pytest.mark.parametrize("name", sorted(BAD_PARAMETERS))
def test_freeing_an_instance_after_fatal_does_not_crash(name, build_fmu):
    path = build_fmu(name)
    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    folder = extract(str(path))
    messages: list[str] = []
    callbacks = fmi2CallbackFunctions()  # referenced for the instance's lifetime (docs/fmi-notes.md)
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, msg: messages.append(msg.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    slave = FMU2Slave(
        guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
    )
    slave.instantiate(loggingOn=True, callbacks=callbacks)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for param, value in BAD_PARAMETERS[name].items():
            v = variables[param]
            setter = {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean}[v.type]
            setter([v.valueReference], [value])
        with pytest.raises(FMICallException) as info:
            slave.exitInitializationMode()
        assert info.value.status == fmi2Fatal, messages
        assert any("parameter" in m for m in messages), messages  # each file checks its FMU's exact messages
    finally:
        slave.freeInstance()  # what FMI 2.0 forbids after fmi2Fatal, and hosts do anyway
        shutil.rmtree(folder, ignore_errors=True)
    gc.collect()  # where the double release used to segfault
