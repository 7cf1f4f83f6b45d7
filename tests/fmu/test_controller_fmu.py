"""IfntsmController.fmu driven alone by the project's harness (``orchestrator.testing``): same outputs as the
core, sample-and-hold, parameter errors."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.controller.law import compute_control, law_constants
from fmus.controller.params import ControllerParams
from orchestrator.errors import SimulationError
from orchestrator.testing import FmuHarness

AXES = ("phi", "theta", "psi")
INPUTS = (
    list(AXES)
    + [f"{a}_dot" for a in AXES]
    + ["p", "q", "r"]
    + [f"{a}_ref" for a in AXES]
    + [f"{a}_ref_dot" for a in AXES]
    + [f"{a}_ref_ddot" for a in AXES]
    + [f"D_hat_{a}" for a in AXES]
    + ["L_ach", "M_ach", "N_ach"]
)
OUTPUTS = ["L_cmd", "M_cmd", "N_cmd"] + [f"a_{a}" for a in AXES] + [f"s_{a}" for a in AXES] + [f"e_{a}" for a in AXES]


@pytest.fixture(scope="module")
def controller_fmu(build_fmu):
    return build_fmu("controller")


def core_outputs(c, u):
    g = dict(zip(INPUTS, u, strict=True))

    def vec(names):
        return tuple(g[n] for n in names)

    out = compute_control(
        vec(AXES),
        vec([f"{a}_dot" for a in AXES]),
        vec(["p", "q", "r"]),
        vec([f"{a}_ref" for a in AXES]),
        vec([f"{a}_ref_dot" for a in AXES]),
        vec([f"{a}_ref_ddot" for a in AXES]),
        vec([f"D_hat_{a}" for a in AXES]),
        vec(["L_ach", "M_ach", "N_ach"]),
        c,
    )
    return np.array(out.U_cmd + out.a + out.s + out.e)


def random_inputs(rng):
    u = rng.uniform(-0.3, 0.3, len(INPUTS))
    u[-3:] = rng.normal(0.0, 1e5, 3)  # achieved moments, N m
    return u


@pytest.mark.parametrize(
    "params",
    [
        {},
        {
            "law": 0,
            "use_eso": True,
            "eso_input_measured": False,
            "error_scale": 1.0,
            "sigma": 0.1,
            "epsilon_theta": 6.0,
            "Ixz": 0.0,
        },
    ],
)
def test_fmu_outputs_equal_the_core(controller_fmu, params):
    rng = np.random.default_rng(11)
    c = law_constants(ControllerParams(**params))
    with FmuHarness(controller_fmu, params) as ctl:
        u0 = random_inputs(rng)
        ctl.initialize(inputs=dict(zip(INPUTS, u0, strict=True)))
        # outputs at t0 are already those of the initial inputs
        np.testing.assert_allclose(ctl.get(*OUTPUTS), core_outputs(c, u0), rtol=1e-15, atol=0)
        for _ in range(50):
            u = random_inputs(rng)
            ctl.set(dict(zip(INPUTS, u, strict=True)))
            held = ctl.get(*OUTPUTS)
            np.testing.assert_array_equal(held, ctl.get(*OUTPUTS))  # setting inputs does not recompute
            ctl.step(1e-3)  # fmi2DoStep(k * 1e-3, 1e-3)
            # sample and hold: the step used the inputs present at its start; float64 through the C API is
            # exact
            np.testing.assert_allclose(ctl.get(*OUTPUTS), core_outputs(c, u), rtol=1e-15, atol=0)


def test_bad_parameters_fail_initialization_with_their_names(controller_fmu):
    """fmi2Fatal with every bad parameter named in the log.

    That freeing such an instance does not crash (pythonfmu 0.7.0 double-released the slave after an exception,
    fmi_support.pin_before_raise) is pinned by test_fatal_release.py: the harness, as FMI 2.0 requires, never
    frees an instance after fmi2Fatal.
    """
    with FmuHarness(controller_fmu, {"h": 12, "beta": 0.0, "epsilon_psi": -1.0}) as ctl:
        with pytest.raises(SimulationError) as info:
            ctl.initialize()
        assert info.value.call == "fmi2ExitInitializationMode" and info.value.status == "fatal"
        log = ctl.log_text()
        assert "h = 12 must be a positive odd integer" in log
        assert "beta = 0 is not allowed" in log and "epsilon_psi = -1.0" in log


def test_non_finite_input_discards_the_step_and_names_the_input(controller_fmu):
    with FmuHarness(controller_fmu) as ctl:
        ctl.initialize()
        ctl.set(theta_ref=0.1)
        ctl.step(1e-3)
        good = ctl.get(*OUTPUTS)
        ctl.set(q=float("nan"))
        with pytest.raises(SimulationError, match="discard"):
            ctl.step(1e-3)
        assert any("input q = nan is not finite" in m for m in ctl.messages), ctl.messages
        np.testing.assert_array_equal(ctl.get(*OUTPUTS), good)  # nothing half-written
        ctl.set(q=0.0)
        ctl.step(1e-3)  # usable again (FMI 2.0 would only allow fmi2Terminate; the FMU copes anyway)


def test_model_description_declares_units_and_tight_dependencies(controller_fmu):
    md = read_model_description(str(controller_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["L_cmd"].unit == "N.m" and by_name["a_theta"].unit == "rad/s2" and by_name["Ix"].unit == "kg.m2"
    assert all(v.description for v in md.modelVariables)
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert "L_ach" not in deps["M_cmd"] and "theta_ref_ddot" in deps["M_cmd"]
    assert deps["e_phi"] == {"phi", "theta", "psi", "phi_ref", "theta_ref", "psi_ref"}
    assert "L_ach" in deps["a_phi"]
