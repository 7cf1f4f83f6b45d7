"""NonlinearEso.fmu driven alone by the project's harness (``orchestrator.testing``): same
states as the core, initialization, parameter errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.eso.observer import eso_gains, initial_state, step_observer
from fmus.eso.params import EsoParams
from orchestrator.errors import SimulationError
from orchestrator.testing import FmuHarness

AXES = ("phi", "theta", "psi")
INPUTS = list(AXES) + [f"a_{a}" for a in AXES]
OUTPUTS = [f"{a}_hat" for a in AXES] + [f"{a}_dot_hat" for a in AXES] + [f"D_hat_{a}" for a in AXES]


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
    with FmuHarness(eso_fmu, params) as eso:
        u = inputs_at(0.0)
        eso.initialize(inputs=dict(zip(INPUTS, u, strict=True)))
        z = initial_state(tuple(u[:3]))
        np.testing.assert_array_equal(eso.get(*OUTPUTS), np.array(z).T.ravel())  # z1 = y, z2 = z3 = 0
        # a variable communication step is allowed: 1 ms to 0.3 s, 2.5 ms (3 sub-steps) to 0.4 s, 1 ms to 0.46
        # s
        steps = (
            [(k * 1e-3, 1e-3) for k in range(300)]
            + [(0.3 + k * 2.5e-3, 2.5e-3) for k in range(40)]
            + [(0.4 + k * 1e-3, 1e-3) for k in range(60)]
        )
        for t, h in steps:
            assert eso.time == pytest.approx(t, abs=1e-12)  # the harness's clock: t0 + k h for each step size
            u = inputs_at(t)
            eso.set(dict(zip(INPUTS, u, strict=True)))
            eso.step(h)
            z = step_observer(z, tuple(u[:3]), tuple(u[3:]), h, g)
            # same code, same float64 inputs through the C API: bit-identical
            np.testing.assert_array_equal(eso.get(*OUTPUTS), np.array(z).T.ravel())


def test_bad_parameters_fail_initialization_with_their_names(eso_fmu):
    # freeing the failed instance without a crash (fmi_support.pin_before_raise): test_fatal_release.py
    with FmuHarness(eso_fmu, {"beta1": 0.0, "alpha2": 1.5, "delta3": -1.0}) as eso:
        with pytest.raises(SimulationError) as info:
            eso.initialize()
        assert info.value.call == "fmi2ExitInitializationMode"
        log = eso.log_text()
        assert "beta1 = 0.0 must be > 0" in log and "alpha2 = 1.5" in log and "delta3 = -1.0" in log


def test_non_finite_input_discards_the_step_and_keeps_the_state(eso_fmu):
    with FmuHarness(eso_fmu) as eso:
        eso.initialize()
        eso.set(dict(zip(INPUTS, inputs_at(0.0), strict=True)))
        eso.step(1e-3)
        good = eso.get(*OUTPUTS)
        eso.set(a_theta=float("inf"))
        with pytest.raises(SimulationError, match="discard"):
            eso.step(1e-3)
        assert any("input a_theta = inf is not finite" in m for m in eso.messages), eso.messages
        np.testing.assert_array_equal(eso.get(*OUTPUTS), good)


def test_outputs_are_states_without_feedthrough(eso_fmu):
    md = read_model_description(str(eso_fmu))
    assert all(u.dependencies == [] for u in md.outputs)
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["D_hat_theta"] == "rad/s2" and units["phi_dot_hat"] == "rad/s" and units["delta2"] == "rad"
