"""SensorSuite.fmu driven alone by the project's harness: the identity by default, the core's values bit for bit
with every stage on, its FMU state (delay line, lag, noise counter), feedthrough and parameter errors.

Also the plant's variants through BwbAircraft.fmu: second-order actuators and delayed commands give the core's
states, and survive an FMU state round trip.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.plant.model import OUTPUT_NAMES, advance, build_model, initial_state, outputs
from fmus.plant.params import AircraftParams
from fmus.sensors.params import SIGNALS, SensorParams
from fmus.sensors.suite import NoiseSource, make_constants, measure, sample
from fmus.sensors.suite import initial_state as sensor_initial_state
from orchestrator.errors import SimulationError
from orchestrator.testing import FmuHarness

H = 1e-3
OUTPUTS = [f"{s}_meas" for s in SIGNALS]
EVERYTHING = {  # every stage on, fractional delays, noise by std and by PSD
    "angle_tau": 0.01, "angle_delay": 0.0035, "angle_noise_std": 1e-3, "angle_quantum": 1e-4,
    "angle_rate_delay": 0.002, "angle_rate_noise_psd": 1e-8, "body_rate_tau": 0.005, "body_rate_quantum": 1e-5,
    "theta_bias": 0.002, "q_bias": -0.001, "seed": 11,
}  # fmt: skip


def inputs_at(t: float) -> list[float]:
    return [0.1 * math.sin((1.0 + 0.3 * i) * 2 * math.pi * t + i) for i in range(9)]


@pytest.fixture(scope="module")
def sensors_fmu(build_fmu):
    return build_fmu("sensors")


def core_run(params: SensorParams, n: int) -> np.ndarray:
    noise = NoiseSource(params.seed)
    c0 = make_constants(params, math.inf)
    state = sensor_initial_state(inputs_at(0.0), c0)
    rows = [measure(state, c0, noise)]
    c = make_constants(params, H)
    for k in range(n):
        state = sample(state, inputs_at((k + 1) * H), c)
        rows.append(measure(state, c, noise))
    return np.array(rows)


def fmu_run(fmu: FmuHarness, n: int, k0: int = 0) -> np.ndarray:
    rows = [fmu.get(*OUTPUTS)] if k0 == 0 else []
    for k in range(k0, n):
        fmu.set(dict(zip(SIGNALS, inputs_at((k + 1) * H), strict=True)))  # the sample of t + h (feedthrough)
        fmu.step(H)
        rows.append(fmu.get(*OUTPUTS))
    return np.array(rows)


@pytest.mark.parametrize("params", [{}, EVERYTHING], ids=["defaults", "everything"])
def test_fmu_measures_what_the_core_measures(sensors_fmu, params):
    with FmuHarness(sensors_fmu, params) as fmu:
        fmu.initialize(inputs=dict(zip(SIGNALS, inputs_at(0.0), strict=True)))
        got = fmu_run(fmu, 300)
    want = core_run(SensorParams(**params), 300)
    np.testing.assert_array_equal(got, want)
    if not params:  # the identity: the inputs themselves
        np.testing.assert_array_equal(got, np.array([inputs_at(k * H) for k in range(301)]))
    else:
        assert np.abs(got - np.array([inputs_at(k * H) for k in range(301)])).max() > 1e-3


def test_saved_state_continues_the_run_exactly(sensors_fmu):
    """Delay line, lag states and the noise counter are in the FMU state: a fresh instance continues exactly."""
    with FmuHarness(sensors_fmu, EVERYTHING, name="saved") as a, FmuHarness(sensors_fmu, EVERYTHING, name="b") as b:
        a.initialize(inputs=dict(zip(SIGNALS, inputs_at(0.0), strict=True)))
        fmu_run(a, 1500)  # across the first noise block (1024 samples)
        data = a.serialize_state(state := a.get_state())
        a.free_state(state)
        first = fmu_run(a, 2500, k0=1500)
        b.initialize()
        restored = b.deserialize_state(data)
        b.set_state(restored, time=1500 * H)
        b.free_state(restored)
        again = fmu_run(b, 2500, k0=1500)
    np.testing.assert_array_equal(again, first)


def test_outputs_depend_directly_on_their_own_input(sensors_fmu):
    md = read_model_description(str(sensors_fmu))
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    by_name = {u.variable.name: u for u in md.outputs}
    for s in SIGNALS:
        assert [d.name for d in by_name[f"{s}_meas"].dependencies] == [s]
    units = {v.name: v.unit for v in md.modelVariables}
    assert units["theta_meas"] == "rad" and units["q_meas"] == "rad/s" and units["angle_noise_psd"] == "rad2.s"
    assert index  # every variable has an index


def test_initialization_outputs_follow_the_inputs(sensors_fmu):
    with FmuHarness(sensors_fmu, {"phi_bias": 0.5}) as fmu:
        fmu.initialize(inputs={"phi": 0.25, "q": -0.125})
        assert fmu.get("phi_meas", "q_meas", "r_meas") == (0.75, -0.125, 0.0)


def test_non_finite_input_discards_the_step(sensors_fmu):
    with FmuHarness(sensors_fmu) as fmu:
        fmu.initialize()
        fmu.set(theta_dot=float("nan"))
        with pytest.raises(SimulationError, match="discard"):
            fmu.step(H)
        assert any("input theta_dot = nan" in m for m in fmu.messages), fmu.messages


def test_bad_parameters_fail_initialization_with_their_names(sensors_fmu):
    with FmuHarness(sensors_fmu, {"angle_tau": -1.0, "body_rate_quantum": -0.1}) as fmu:
        with pytest.raises(SimulationError) as info:
            fmu.initialize()
        assert info.value.call == "fmi2ExitInitializationMode"
        log = fmu.log_text()
        assert "angle_tau = -1" in log and "body_rate_quantum = -0.1" in log


# ------------------------------------------------------------------------------ plant variants in the FMU

VARIANT = {"actuator_order": 2, "omega_act": 30.0, "zeta_act": 0.6, "delay_act": 0.0075,
           "k_C": -0.3, "k_I": 0.3, "dx_cg": -0.5, "t_uncertainty": 0.1, "t_uncertainty_ramp": 0.2}  # fmt: skip


def moment_at(t: float) -> tuple[float, float, float]:
    return (2e4 * math.sin(7 * t), 1e5 * math.sin(5 * t), -1e4 * math.cos(3 * t))


def test_plant_variants_run_the_core_and_restore_exactly(build_fmu):
    model = build_model(AircraftParams(**VARIANT))
    state = initial_state(model)
    want = []
    for k in range(400):
        state = advance(model, state, k * H, H, moment_at(k * H))
        want.append(outputs(model, state, k * H + H))  # the slave writes outputs at current_time + step_size
    names = list(OUTPUT_NAMES)
    with FmuHarness(build_fmu("plant"), VARIANT) as fmu:
        fmu.initialize()
        got, saved = [], None
        for k in range(400):
            if k == 200:
                saved = fmu.get_state()
            fmu.set(dict(zip(("L_cmd", "M_cmd", "N_cmd"), moment_at(k * H), strict=True)))
            fmu.step(H)
            got.append(fmu.get(*names))
        fmu.set_state(saved, time=200 * H)
        again = []
        for k in range(200, 400):
            fmu.set(dict(zip(("L_cmd", "M_cmd", "N_cmd"), moment_at(k * H), strict=True)))
            fmu.step(H)
            again.append(fmu.get(*names))
        fmu.free_state(saved)
    np.testing.assert_array_equal(np.array(got), np.array(want))
    np.testing.assert_array_equal(np.array(again), np.array(got[200:]))
