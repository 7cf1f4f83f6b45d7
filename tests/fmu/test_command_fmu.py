"""AttitudeCommand.fmu driven alone by the project's harness (``orchestrator.testing``): same
references as the core, paper defaults, parameter errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.command.generator import advance_states, command_channels, initial_states, references
from fmus.command.params import CommandParams
from orchestrator.errors import SimulationError
from orchestrator.testing import FmuHarness

OUTPUTS = [f"{a}{s}" for a in ("phi", "theta", "psi") for s in ("_ref", "_ref_dot", "_ref_ddot")]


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
    with FmuHarness(command_fmu, params) as cmd:
        cmd.initialize(start_time=t0)
        states = initial_states(chans, t0)
        np.testing.assert_array_equal(cmd.get(*OUTPUTS), np.ravel(references(states, chans, t0)))
        n = int(round((10.0 - t0) / h))
        for k in range(n):
            t = t0 + k * h  # t0 + k h on the integer counter, as the harness does
            assert cmd.time == t  # the same double: the harness computes t0 + k h too, never accumulates
            cmd.step(h)
            states = advance_states(states, chans, t, h)
            # same code, same float64 times through the C API: bit-identical
            np.testing.assert_array_equal(cmd.get(*OUTPUTS), np.ravel(references(states, chans, t + h)))


def test_default_commands_are_the_papers_pulses(fmu_harness, command_fmu):
    with fmu_harness(command_fmu) as cmd:
        res = cmd.simulate(stop_time=9.0, step=1e-3, outputs=["phi_ref", "theta_ref", "psi_ref"])
    seen = {k: np.array(res[k].tolist()[1:]) for k in (1999, 2000, 5000, 7999, 8000)}  # row k: after k steps
    deg = math.radians
    np.testing.assert_allclose(seen[1999], [0.0, deg(3.85), 0.0], atol=1e-15)
    np.testing.assert_allclose(seen[2000], [deg(5.0), deg(3.85) + deg(4.0), 0.0], atol=1e-15)  # on at 2 s
    np.testing.assert_allclose(seen[7999], seen[5000], atol=1e-15)
    np.testing.assert_allclose(seen[8000], seen[1999], atol=1e-15)  # off at 8 s


def test_bad_parameters_fail_initialization_with_their_names(command_fmu):
    # freeing the failed instance without a crash (fmi_support.pin_before_raise): test_fatal_release.py
    with FmuHarness(command_fmu, {"phi_shape": 7, "theta_t_off": 1.0, "psi_wn": -2.0}) as cmd:
        with pytest.raises(SimulationError) as info:
            cmd.initialize()
        assert info.value.call == "fmi2ExitInitializationMode"
        log = cmd.log_text()
        assert "phi_shape = 7" in log and "theta_t_off = 1.0" in log and "psi_wn = -2.0" in log


def test_outputs_depend_on_nothing(command_fmu):
    md = read_model_description(str(command_fmu))
    assert all(u.dependencies == [] for u in md.outputs)
    assert {v.name: v.unit for v in md.modelVariables}["theta_ref_ddot"] == "rad/s2"
