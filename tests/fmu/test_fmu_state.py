"""FMU state: fmi2GetFMUstate / fmi2SetFMUstate and serialization, including each FMU's hidden state.

A master with rollback (step rejection, iterative co-simulation) saves an FMU's state, runs, restores and runs
again; it gets the same trajectory only if the saved state holds everything the FMU remembers between steps:
the plant's integrator and actuator states, the observer's z, the command prefilters, not just the FMI
variables (pythonfmu's default). Each FMU runs 3 s at 1 ms with a non-trivial input pattern, saves its state,
runs to 6 s, restores and reruns to 6 s with the same inputs. Same instance, same code, same inputs: the
rerun must be bit-identical, so ``assert_array_equal`` is the right comparison. The serialized state must also
restore a fresh instance of the FMU.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

H = 1e-3  # communication step, s
K_SAVE = 3000  # save at t = 3 s
K_END = 6000  # run to t = 6 s

# Input amplitudes by unit. The plant gets moment commands that make it move (1e5 N.m, a strong pitch moment
# for the BWB, still inside the envelope over 6 s); the controller a varying attitude, rate and reference; the
# observer a sine angle and acceleration.
AMPLITUDE = {"N.m": 1e5, "rad": 0.05, "rad/s": 0.1, "rad/s2": 0.5}
WEIGHTS = (1.0, -0.7, 0.5, -0.3)

FMUS = ["plant", "controller", "eso", "command"]

# The command FMU has no inputs: its commands switch around the 3 s save point, through the prefilters.
PARAMS = {
    "command": {
        "phi_t_on": 2.5,
        "phi_t_off": 4.0,
        "phi_wn": 3.0,
        "theta_t_on": 2.0,
        "theta_t_off": 5.0,
        "theta_wn": 2.0,
        "theta_zeta": 0.7,
        "psi_amplitude": 0.1,
        "psi_t_on": 3.5,
        "psi_t_off": 4.5,
        "psi_wn": 4.0,
    },
}


class Instance:
    """An fmpy FMU2Slave with logging into a list (FMU messages end up in assertion messages)."""

    def __init__(self, folder: str, md, name: str):
        self.messages: list[str] = []

        def log(_env, _instance, status, _category, message):
            self.messages.append(f"[{status}] {message.decode(errors='replace')}")

        self._callbacks = fmi2CallbackFunctions()  # referenced for the instance's lifetime (fmi-notes.md)
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(loggingOn=True, callbacks=self._callbacks)

    def close(self) -> None:
        """Free the instance, only after successful calls: after fmi2Fatal FMI 2.0 forbids fmi2FreeInstance,
        and pythonfmu 0.7.0 would release the slave's Python objects twice."""
        self.slave.terminate()
        self.slave.freeInstance()

    def log_text(self) -> str:
        return "\n".join(self.messages[-20:]) or "(no FMU messages)"


def input_pattern(md) -> tuple[list[int], Callable[[float], list[float]]]:
    """Real input value references and u(t): start + A sin(2 pi f t + phase), a different f per input."""
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    vrs = [v.valueReference for v in inputs]
    start = [float(v.start or 0.0) for v in inputs]
    amp = [AMPLITUDE.get(v.unit or "", 0.1) * WEIGHTS[i % len(WEIGHTS)] for i, v in enumerate(inputs)]
    freq = [0.4 + 0.15 * i for i in range(len(inputs))]  # Hz: a few periods in 6 s, none commensurate at 3 s

    def u(t: float) -> list[float]:
        return [
            s + a * math.sin(2 * math.pi * f * t + 0.3 * i)
            for i, (s, a, f) in enumerate(zip(start, amp, freq, strict=True))
        ]

    return vrs, u


def output_refs(md) -> dict[str, list[int]]:
    """Output value references by FMI type (every output is compared, not only the Reals)."""
    out: dict[str, list[int]] = {"Real": [], "Integer": [], "Boolean": []}
    for v in md.modelVariables:
        if v.causality == "output" and v.type in out:
            out[v.type].append(v.valueReference)
    return out


def read_outputs(slave: FMU2Slave, refs: dict[str, list[int]]) -> list[float]:
    values = list(slave.getReal(refs["Real"])) if refs["Real"] else []
    values += [float(x) for x in slave.getInteger(refs["Integer"])] if refs["Integer"] else []
    values += [float(x) for x in slave.getBoolean(refs["Boolean"])] if refs["Boolean"] else []
    return values


def initialize(inst: Instance, md, params: dict[str, float]) -> None:
    vrs, u = input_pattern(md)
    by_name = {
        v.name: v.valueReference for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"
    }
    if params:
        inst.slave.setReal([by_name[n] for n in params], list(params.values()))
    inst.slave.setupExperiment(startTime=0.0, stopTime=K_END * H)
    inst.slave.enterInitializationMode()
    if vrs:
        inst.slave.setReal(vrs, u(0.0))
    inst.slave.exitInitializationMode()


def run(inst: Instance, md, k_from: int, k_to: int) -> np.ndarray:
    """Steps k_from..k_to-1 (t = k h on the integer counter); rows: outputs now, then after each step."""
    vrs, u = input_pattern(md)
    refs = output_refs(md)
    rows = [read_outputs(inst.slave, refs)]
    for k in range(k_from, k_to):
        t = k * H
        if vrs:
            inst.slave.setReal(vrs, u(t))
        inst.slave.doStep(currentCommunicationPoint=t, communicationStepSize=(k + 1) * H - t)
        rows.append(read_outputs(inst.slave, refs))
    return np.array(rows)


@pytest.fixture(scope="module")
def fmu_folder(build_fmu, tmp_path_factory):
    """``fmu_folder(name) -> (extracted folder, model description)``."""
    cache = {}

    def _get(name: str):
        if name not in cache:
            fmu = build_fmu(name)
            cache[name] = (
                extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp(f"{name}_state"))),
                read_model_description(str(fmu)),
            )
        return cache[name]

    return _get


def assert_moves(first: np.ndarray, name: str) -> None:
    """The 3..6 s stretch is not constant: otherwise a lost hidden state could go unnoticed."""
    assert np.all(np.isfinite(first)), f"{name}: non-finite outputs between 3 s and 6 s"
    assert np.ptp(first, axis=0).max() > 0, (
        f"{name}: outputs constant from 3 s to 6 s; the test would be vacuous"
    )


@pytest.mark.parametrize("name", FMUS)
def test_restored_state_reproduces_the_run(name, fmu_folder):
    folder, md = fmu_folder(name)
    inst = Instance(folder, md, f"{name}_rollback")
    try:
        initialize(inst, md, PARAMS.get(name, {}))
        run(inst, md, 0, K_SAVE)
        state = inst.slave.getFMUstate()
        first = run(inst, md, K_SAVE, K_END)
        inst.slave.setFMUstate(state)
        again = run(inst, md, K_SAVE, K_END)
        inst.slave.freeFMUstate(state)
    except Exception as exc:  # the failed instance stays allocated: see Instance.close
        raise AssertionError(f"{name}: {exc}\nFMU log:\n{inst.log_text()}") from exc
    inst.close()
    assert_moves(first, name)
    np.testing.assert_array_equal(again[0], first[0], err_msg=f"{name}: outputs right after fmi2SetFMUstate")
    np.testing.assert_array_equal(again, first, err_msg=f"{name}: rerun from the restored 3 s state differs")


@pytest.mark.parametrize("name", FMUS)
def test_serialized_state_restores_a_fresh_instance(name, fmu_folder):
    """Serialize at 3 s, free the state, deserialize into a new, initialized instance: same 3..6 s run."""
    folder, md = fmu_folder(name)
    original, fresh = Instance(folder, md, f"{name}_saved"), Instance(folder, md, f"{name}_fresh")
    try:
        initialize(original, md, PARAMS.get(name, {}))
        run(original, md, 0, K_SAVE)
        state = original.slave.getFMUstate()
        data = original.slave.serializeFMUstate(state)
        original.slave.freeFMUstate(state)
        first = run(original, md, K_SAVE, K_END)
        initialize(fresh, md, PARAMS.get(name, {}))
        restored = fresh.slave.deSerializeFMUstate(data)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        again = run(fresh, md, K_SAVE, K_END)
    except Exception as exc:  # the failed instances stay allocated: see Instance.close
        raise AssertionError(
            f"{name}: {exc}\nFMU log (saved):\n{original.log_text()}\nFMU log (fresh):\n{fresh.log_text()}"
        ) from exc
    original.close()
    fresh.close()
    assert len(data) > 0
    assert_moves(first, name)
    np.testing.assert_array_equal(
        again, first, err_msg=f"{name}: fresh instance from the serialized state differs"
    )
