"""BwbAircraft.fmu built and driven standalone (fmpy's simulate_fmu and the project's harness,
``orchestrator.testing``): interface contract, same trajectory as the core, clear errors, FMU state save/restore."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmus.plant.model import OUTPUT_NAMES, build_model, simulate
from fmus.plant.params import AircraftParams
from orchestrator.errors import SimulationError
from orchestrator.testing import FmuHarness, assert_results_close

CONTRACT = {
    # name: (causality, unit), the plant's specified interface (docs/plant.md)
    **{n: ("input", "N.m") for n in ("L_cmd", "M_cmd", "N_cmd")},
    **{f"delta_{s}_cmd": ("input", "rad") for s in ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")},
    **{n: ("output", "rad") for n in ("phi", "theta", "psi", "alpha", "beta")},
    **{n: ("output", "rad/s") for n in ("p", "q", "r", "phi_dot", "theta_dot", "psi_dot")},
    **{n: ("output", "m/s") for n in ("u", "v", "w", "V")},
    "h": ("output", "m"),
    **{f"delta_{s}": ("output", "rad") for s in ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")},
    **{n: ("output", "N.m") for n in ("L_ctrl", "M_ctrl", "N_ctrl", "L_ach", "M_ach", "N_ach")},
    **{n: ("output", "rad/s2") for n in ("D_phi", "D_theta", "D_psi")},
    **{n: ("parameter", "") for n in ("k_I", "k_C", "allocation")},
    **{n: ("parameter", "m") for n in ("dx_cg", "dy_cg", "dz_cg")},
    "t_uncertainty": ("parameter", "s"),
    "max_substep": ("parameter", "s"),
    "m": ("parameter", "kg"),
    "I_xz": ("parameter", "kg.m2"),
}


@pytest.fixture(scope="module")
def fmu(build_fmu):
    return build_fmu("plant")


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(str(fmu))


def test_fmpy_validate_finds_no_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_interface_contract(md):
    by_name = {v.name: v for v in md.modelVariables}
    for name, (causality, unit) in CONTRACT.items():
        assert name in by_name, name
        v = by_name[name]
        assert v.causality == causality, name
        assert (v.unit or "") == unit, name
        assert v.description, name
    # every Table 1 / derivative / actuator parameter of the core is an FMU parameter
    from dataclasses import fields

    params = {f.name for f in fields(AircraftParams)}
    assert params == {v.name for v in md.modelVariables if v.causality == "parameter"}
    # state outputs do not feed through from the inputs within a step
    assert all(u.dependencies == [] for u in md.outputs)


def test_simulate_fmu_gives_the_core_trajectory(fmu):
    """fmpy.simulate_fmu, constant moment commands (start values of the inputs) vs the core, 2 s at 1 ms."""
    cmd = {"L_cmd": 2e5, "M_cmd": -3e5, "N_cmd": 5e4}
    res = simulate_fmu(
        str(fmu),
        stop_time=2.0,
        step_size=1e-3,
        output_interval=1e-3,
        start_values=cmd,
        output=list(OUTPUT_NAMES),
    )
    model = build_model(AircraftParams())
    times, rows = simulate(model, 2.0, 1e-3, lambda t, out: (2e5, -3e5, 5e4))
    core = dict(zip(OUTPUT_NAMES, np.array(rows).T, strict=True))
    # same code, same operations; fmpy's step sizes (n+1)h - nh differ from h by rounding only
    atol = {name: 1e-9 * max(1.0, np.max(np.abs(v))) for name, v in core.items()}
    assert_results_close(res, {"time": times, **core}, rtol=0.0, atol=atol, time_atol=1e-12)
    assert np.ptp(res["phi"]) > 0.01  # the commands really moved the aircraft


def _doublet(t):
    """A pitch/roll doublet the harness and the core both see at the communication points."""
    L = 3e5 if 0.2 <= t < 0.6 else (-3e5 if 0.6 <= t < 1.0 else 0.0)
    M = -4e5 if 0.3 <= t < 0.8 else 0.0
    return (L, M, 2e4 * math.sin(3 * t))


def test_harness_run_gives_the_core_trajectory(fmu):
    params = {"k_I": 0.3, "k_C": -0.3, "dx_cg": 0.78, "dy_cg": 0.156, "dz_cg": 0.156, "t_uncertainty": 0.5}
    dt, n = 2e-3, 750
    inputs = {name: (lambda t, i=i: _doublet(t)[i]) for i, name in enumerate(("L_cmd", "M_cmd", "N_cmd"))}
    with FmuHarness(fmu, params, name="plant") as plant:
        res = plant.simulate(stop_time=n * dt, step=dt, inputs=inputs, outputs=list(OUTPUT_NAMES))
    model = build_model(AircraftParams(**params))
    times, rows = simulate(model, n * dt, dt, lambda t, out: _doublet(t))
    core, got = np.array(rows), np.column_stack([res[name] for name in OUTPUT_NAMES])
    # identical time points (k dt) and operations: equal to the last bit
    assert np.array_equal(res["time"], times)
    assert np.array_equal(got, core)
    assert np.ptp(got[:, OUTPUT_NAMES.index("D_theta")]) > 0.1  # the uncertainty acted


def test_bare_airframe_inputs_drive_the_surfaces(fmu):
    names = ("ie_l", "ie_r", "oe_l", "oe_r", "dr_l", "dr_r")
    with FmuHarness(fmu, {"allocation": False}, name="plant") as plant:
        plant.initialize()
        trim = plant.get("delta_e_trim")
        cmd = [trim, trim, trim + 0.05, trim - 0.05, 0.0, 0.1]
        plant.set({f"delta_{n}_cmd": c for n, c in zip(names, cmd, strict=True)})
        plant.set(M_cmd=1e9)  # ignored without allocation
        plant.run(stop_time=1.0, step=1e-3)
        got = plant.get(*[f"delta_{n}" for n in names])
    np.testing.assert_allclose(got, cmd, atol=1e-9)  # 1 s = 20 actuator time constants


def test_outputs_before_the_first_step_are_the_trim(fmu_harness, fmu):
    with fmu_harness(fmu, name="plant") as plant:
        plant.initialize()
        theta, alpha, q, thrust = plant.get("theta", "alpha", "q", "thrust")
    assert theta == alpha and math.degrees(theta) == pytest.approx(3.85, abs=0.005) and q == 0.0
    assert thrust == pytest.approx(33700, abs=50)


def test_bad_parameters_fail_initialization_naming_them(fmu):
    with FmuHarness(fmu, {"m": -1.0, "tau_act": 0.0}, name="plant") as plant:
        with pytest.raises(SimulationError) as info:
            plant.initialize()
        assert info.value.call == "fmi2ExitInitializationMode"
        assert "plant: parameter m = -1 must be > 0 kg" in plant.log_text()
        assert "tau_act = 0 must be > 0 s" in plant.log_text()
    # freeing a failed instance (as hosts that ignore FMI's "no call after fatal" do): test_fatal_release.py


def test_theta_at_90_deg_fails_do_step_with_a_message(fmu):
    params = {"aero_on": False, "gravity_on": False, "thrust_on": False, "q_0": 1.0}
    with FmuHarness(fmu, params, name="plant") as plant:
        with pytest.raises(SimulationError) as info:
            plant.simulate(stop_time=3.0, step=0.01)
        assert info.value.status == "discard" and info.value.call == "fmi2DoStep"
        assert info.value.time == pytest.approx(1.50, abs=1e-12)  # the step from 1.50 s to 1.51 s
        assert len(info.value.results) == 151  # rows 0 .. 1.50 s, before the failed step
        assert "plant: theta reached 89.9" in plant.log_text() and "at t = 1.502 s" in plant.log_text()
    # leaving the block terminates the instance (FMI 2.0 allows fmi2Terminate after a discard) and frees it


def test_non_finite_input_is_refused(fmu):
    with FmuHarness(fmu, name="plant") as plant:
        plant.initialize()
        plant.set(M_cmd=float("nan"))
        with pytest.raises(SimulationError):
            plant.step(1e-3)
        assert "plant: input M_cmd = nan at t = 0 s is not finite" in plant.log_text()


def test_fmu_state_get_set_and_serialize_restore_the_hidden_state(fmu):
    params = {"dx_cg": 0.78, "k_C": 0.3, "t_uncertainty": 0.3}
    with FmuHarness(fmu, params, name="plant") as plant, FmuHarness(fmu, name="plant") as fresh:
        plant.initialize()
        plant.run(stop_time=0.2, step=1e-3, inputs={"L_cmd": 1e5})
        saved = plant.get_state()
        blob = plant.serialize_state(saved)

        def run_on(h):
            return h.run(stop_time=0.4, step=1e-3, inputs={"L_cmd": -2e5}, outputs=list(OUTPUT_NAMES))[-1]

        first = run_on(plant)
        plant.set_state(saved)
        assert plant.time == 0.2 and plant.get(*OUTPUT_NAMES) != tuple(first)[1:]  # really went back
        again = run_on(plant)
        restored = plant.deserialize_state(blob)
        plant.set_state(restored, time=0.2)
        third = run_on(plant)
        plant.free_state(saved)
        plant.free_state(restored)
        assert first == again == third
        # a fresh instance, never initialized, restored from the bytes (parameters included) continues identically
        fresh.set_state(fresh.deserialize_state(blob), time=0.2)
        fourth = run_on(fresh)
    assert fourth == first
