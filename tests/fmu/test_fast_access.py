"""The self-loading shim's fast path for real values (``fmus/shim/selfload.c``, ``slave_common.offer_fast_access``).

The shim answers fmi2GetReal/fmi2SetReal (FMI 3.0: fmi3GetFloat64/fmi3SetFloat64) from the slave's instance dict
in C. That it does so is shown from the outside: with the slave class's own ``get_real``/``set_real`` replaced by
functions that raise (an exception there would make the call fmi2Fatal), every plain call still succeeds, with
the values the instance holds. Each case the fast path must leave to pythonfmu is checked the same way: a
slave's instance-level override (the initialization-mode reads), a value that is not a float, a reset (a new
Python instance behind the same FMI instance). The observer FMU has inputs,
outputs and an initialization-mode override, so it serves for all of them; each edition is built once.
"""

from __future__ import annotations

import gc
import itertools
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


def _raise(*_args):
    raise AssertionError("pythonfmu called the slave's get/set: the shim did not answer")


def _python_slave(class_name: str, instance_name: str, old=None):
    """The Python slave object behind an FMI instance (found among the live objects by its instance name; ``old``,
    the one before a reset, which the test still holds, left out)."""
    hits = [
        o
        for o in gc.get_objects()
        if type(o).__name__ == class_name and o.instance_name == instance_name and o is not old
    ]
    assert len(hits) == 1, f"{len(hits)} live {class_name} named {instance_name}"
    return hits[0]


class _Driven:
    """One instance of the observer FMU of either edition through fmpy, initialized, with its Python slave."""

    def __init__(self, path, edition: int, name: str):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        ident = md.coSimulation.modelIdentifier
        cls = FMU2Slave if edition == 2 else FMU3Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=ident, instanceName=name)
        self.edition, self.name, self.slave = edition, name, None
        self.fmu.instantiate()
        self.initialize()

    def initialize(self):
        if self.edition == 2:
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.slave = _python_slave("NonlinearEso", self.name, self.slave)

    def get(self, names):
        vrs = [self.vr[n] for n in names]
        return list(self.fmu.getReal(vrs) if self.edition == 2 else self.fmu.getFloat64(vrs))

    def set(self, names, values):
        vrs = [self.vr[n] for n in names]
        (self.fmu.setReal if self.edition == 2 else self.fmu.setFloat64)(vrs, list(values))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


_NAMES = itertools.count()  # a new instance name per test: freed instances may live on until a collection
OUTS = ["phi_hat", "theta_dot_hat", "D_hat_psi"]
INS = ["phi", "theta", "psi", "a_theta"]


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def eso(request, build_fmu, build_fmu3, monkeypatch):
    path = build_fmu("eso") if request.param == 2 else build_fmu3("eso")
    driven = _Driven(path, request.param, f"fast_{request.param}_{next(_NAMES)}")
    yield driven
    monkeypatch.undo()  # the class's own methods back before the instance is freed
    driven.close()


def _block_python(monkeypatch, slave) -> None:
    for name in (*slave._FMI_GET_HOOKS, *slave._FMI_SET_HOOKS):
        monkeypatch.setattr(type(slave), name, _raise)


def test_gets_and_sets_are_answered_from_the_instance_dict(eso, monkeypatch):
    _block_python(monkeypatch, eso.slave)
    values = [0.25, -0.5, 1.0e-3, 3.0]
    eso.set(INS, values)
    assert [eso.slave.__dict__[n] for n in INS] == values
    assert all(type(eso.slave.__dict__[n]) is float for n in INS)
    assert eso.get(INS + OUTS) == [eso.slave.__dict__[n] for n in INS + OUTS]
    assert eso.get([]) == []
    eso.set(["phi", "phi"], [1.0, 2.0])  # repeated reference: the last value wins, as in a dict update
    assert eso.slave.phi == 2.0


def test_a_step_sees_the_values_the_shim_set(eso, monkeypatch):
    _block_python(monkeypatch, eso.slave)
    eso.set(INS, [0.1, 0.0, 0.0, 0.0])
    eso.fmu.doStep(0.0, 1e-3)
    z = eso.slave._z
    assert eso.get(["phi_hat", "phi_dot_hat", "D_hat_phi"]) == list(z[0])
    assert math.isfinite(z[0][0]) and z[0][0] != 0.0, "the observer moved towards the measured angle"


def test_an_instance_override_goes_to_python(eso, monkeypatch):
    monkeypatch.setattr(eso.slave, eso.slave._FMI_GET_HOOKS[-1], lambda vrs: [42.0] * len(vrs), raising=False)
    assert eso.get(OUTS) == [42.0, 42.0, 42.0]
    monkeypatch.delattr(eso.slave, eso.slave._FMI_GET_HOOKS[-1])
    assert eso.get(OUTS) == [eso.slave.__dict__[n] for n in OUTS]


def test_values_that_are_not_floats(eso, monkeypatch):
    eso.slave.phi_hat = 3  # an int: pythonfmu's conversion (forwarded), 3.0
    eso.slave.theta_dot_hat = np.float64(0.5)  # a float subclass: read as it is
    assert eso.get(["phi_hat", "theta_dot_hat"]) == [3.0, 0.5]
    _block_python(monkeypatch, eso.slave)
    assert eso.get(["theta_dot_hat"]) == [0.5], "a float subclass needs no Python"


def test_the_fast_path_follows_a_reset(eso, monkeypatch):
    old = eso.slave
    eso.fmu.reset()
    eso.initialize()
    assert eso.slave is not old
    _block_python(monkeypatch, eso.slave)
    eso.set(["phi"], [0.75])
    assert eso.slave.phi == 0.75 and old.phi != 0.75
    assert eso.get(["phi", "phi_hat"]) == [0.75, eso.slave.phi_hat]
