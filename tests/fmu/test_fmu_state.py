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

import numpy as np
import pytest
from numpy.lib.recfunctions import structured_to_unstructured

from orchestrator.testing import FmuHarness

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


def input_pattern(fmu: FmuHarness) -> dict[str, Callable[[float], float]]:
    """u(t) = start + A sin(2 pi f t + phase) for every Real input, a different f per input."""
    inputs = [fmu.variables[n] for n in fmu.names("input") if fmu.variables[n].type == "Real"]
    pattern = {}
    for i, v in enumerate(inputs):
        start, amp = float(v.start or 0.0), AMPLITUDE.get(v.unit or "", 0.1) * WEIGHTS[i % len(WEIGHTS)]
        freq = 0.4 + 0.15 * i  # Hz: a few periods in 6 s, none commensurate at 3 s
        pattern[v.name] = lambda t, s=start, a=amp, f=freq, i=i: s + a * math.sin(2 * math.pi * f * t + 0.3 * i)
    return pattern


def initialize(fmu: FmuHarness, name: str) -> dict[str, Callable[[float], float]]:
    """Parameters, setupExperiment to 6 s, the inputs at t = 0 in initialization mode; returns the inputs."""
    u = input_pattern(fmu)
    fmu.initialize(stop_time=K_END * H, params=PARAMS.get(name, {}), inputs={n: f(0.0) for n, f in u.items()})
    return u


def run(fmu: FmuHarness, u, k_to: int) -> np.ndarray:
    """From the current time to k_to h (t = k h on the integer counter); rows: outputs now, then after each step.

    Every output is compared, not only the Reals (Integers and Booleans as floats).
    """
    res = fmu.run(stop_time=k_to * H, step=H, inputs=u)
    return structured_to_unstructured(res[list(res.dtype.names[1:])], dtype=float)


def assert_moves(first: np.ndarray, name: str) -> None:
    """The 3..6 s stretch is not constant: otherwise a lost hidden state could go unnoticed."""
    assert np.all(np.isfinite(first)), f"{name}: non-finite outputs between 3 s and 6 s"
    assert np.ptp(first, axis=0).max() > 0, f"{name}: outputs constant from 3 s to 6 s; the test would be vacuous"


@pytest.mark.parametrize("name", FMUS)
def test_restored_state_reproduces_the_run(name, build_fmu):
    with FmuHarness(build_fmu(name), name=f"{name}_rollback") as fmu:  # the FMU log is attached to a failure
        u = initialize(fmu, name)
        run(fmu, u, K_SAVE)
        state = fmu.get_state()
        first = run(fmu, u, K_END)
        fmu.set_state(state)
        assert fmu.time == K_SAVE * H  # the harness's clock went back with the state
        again = run(fmu, u, K_END)
        fmu.free_state(state)
    assert_moves(first, name)
    np.testing.assert_array_equal(again[0], first[0], err_msg=f"{name}: outputs right after fmi2SetFMUstate")
    np.testing.assert_array_equal(again, first, err_msg=f"{name}: rerun from the restored 3 s state differs")


@pytest.mark.parametrize("name", FMUS)
def test_serialized_state_restores_a_fresh_instance(name, build_fmu):
    """Serialize at 3 s, free the state, deserialize into a new, initialized instance: same 3..6 s run."""
    path = build_fmu(name)
    with FmuHarness(path, name=f"{name}_saved") as original, FmuHarness(path, name=f"{name}_fresh") as fresh:
        u = initialize(original, name)
        run(original, u, K_SAVE)
        state = original.get_state()
        data = original.serialize_state(state)
        original.free_state(state)
        first = run(original, u, K_END)
        initialize(fresh, name)
        restored = fresh.deserialize_state(data)
        fresh.set_state(restored, time=K_SAVE * H)
        fresh.free_state(restored)
        again = run(fresh, u, K_END)
    assert len(data) > 0
    assert_moves(first, name)
    np.testing.assert_array_equal(again, first, err_msg=f"{name}: fresh instance from the serialized state differs")
