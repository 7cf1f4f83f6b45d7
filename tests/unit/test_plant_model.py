"""The plant core end to end: trim, linear modes, integrator order, substeps, uncertainty timing, domain."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from reference.plant import outputs_dict

from fmus.plant.model import (
    OUTPUT_NAMES,
    DomainError,
    PlantState,
    advance,
    build_model,
    check_domain,
    initial_state,
    simulate,
    step,
)
from fmus.plant.params import AircraftParams
from studies.linear import flight_modes, linearise

COL = {n: i for i, n in enumerate(OUTPUT_NAMES)}


@pytest.fixture(scope="module")
def model():
    return build_model(AircraftParams())


def _column(rows, name):
    return np.array([r[COL[name]] for r in rows])


@pytest.mark.parametrize("allocation", [True, False], ids=["allocated_zero_moment", "bare_trim_deflections"])
def test_trim_holds_for_20_s(allocation):
    """Issue 2: 20 s of zero moment commands keep attitude 0.05 deg, V 0.5 m/s, h 5 m, alpha 0.05 deg."""
    m = build_model(AircraftParams(allocation=allocation))
    times, rows = simulate(m, 20.0, 0.01)  # 10 ms communication steps of 10 RK4 substeps
    assert times[-1] == pytest.approx(20.0)
    first = rows[0]
    for name in ("phi", "theta", "psi"):
        assert np.max(np.abs(_column(rows, name) - first[COL[name]])) < math.radians(0.05), name
    assert np.max(np.abs(_column(rows, "alpha") - first[COL["alpha"]])) < math.radians(0.05)
    assert np.max(np.abs(_column(rows, "V") - first[COL["V"]])) < 0.5
    assert np.max(np.abs(_column(rows, "h") - 12000.0)) < 5.0


def test_outputs_at_t0_are_the_trim(model):
    out = outputs_dict(model, initial_state(model), 0.0)
    assert out["theta"] == out["alpha"] == model.trim.alpha  # level flight: theta = alpha (Section 4)
    assert math.degrees(out["theta"]) == pytest.approx(3.85, abs=0.005)
    assert out["V"] == pytest.approx(0.6 * 295.07, rel=1e-4) and out["h"] == 12000.0
    for name in ("phi", "psi", "p", "q", "r", "beta", "delta_dr_l", "delta_dr_r"):
        assert out[name] == 0.0
    assert out["delta_oe_l"] == out["delta_ie_r"] == model.trim.delta_e
    # achieved nominal moment and disturbance vanish at trim (moments ~1e4 N.m cancel to rounding)
    assert max(abs(out[n]) for n in ("L_ach", "M_ach", "N_ach")) < 1e-6
    assert max(abs(out[n]) for n in ("D_phi", "D_theta", "D_psi")) < 1e-12


def test_linearised_modes_match_aircraft_data(model):
    """Modes of docs/aircraft-data.md: short period 1.18 rad/s, zeta 0.43; phugoid 0.071 rad/s; Dutch roll 1.10
    rad/s, zeta 0.28; roll mode 0.14 s; spiral doubling in 354 s."""
    A, B = linearise(model)
    modes = flight_modes(A)
    rel = 0.10  # the modes criterion: within 10 % of the estimate's modes
    assert modes["short_period"].wn == pytest.approx(1.18, rel=rel)
    assert modes["short_period"].zeta == pytest.approx(0.43, rel=rel)
    assert modes["dutch_roll"].wn == pytest.approx(1.10, rel=rel)
    assert modes["dutch_roll"].zeta == pytest.approx(0.28, rel=rel)
    assert modes["phugoid"].wn == pytest.approx(0.071, rel=rel)
    assert modes["roll"].tau == pytest.approx(0.14, rel=rel)
    assert math.log(2) / modes["spiral"].eigenvalue.real == pytest.approx(354, rel=rel)  # doubling time
    # control Jacobian: symmetric outer elevons pitch down at -1.37/20deg rad/s^2 per rad (aircraft-data)
    assert (B[4, 2] + B[4, 3]) * math.radians(20) == pytest.approx(-1.37, rel=0.02)


def test_rk4_converges_with_fourth_order():
    """Bare airframe with initial rates and fixed surfaces: halving the substep cuts the error about 16x."""
    base = AircraftParams(allocation=False, p_0=0.2, q_0=0.05, r_0=-0.1)

    def final_state(h):
        m = build_model(replace(base, max_substep=h))
        s = advance(m, initial_state(m), 0.0, 1.0, m.trim.deflections)
        return np.array(s.x[:9])

    ref = final_state(1e-3 / 8)
    e1 = np.linalg.norm(final_state(0.02) - ref)
    e2 = np.linalg.norm(final_state(0.01) - ref)
    assert 12.0 < e1 / e2 < 20.0  # 2^4 = 16 for a fourth-order method


def test_advance_splits_a_step_into_equal_substeps(model):
    s0 = initial_state(model)
    command = (1e5, -2e5, 3e4)
    s = s0
    for j in range(10):
        s = step(model, s, 1.0 + j * 1e-3, 1e-3, command)
    assert advance(model, s0, 1.0, 0.01, command) == s  # exactly the same operations
    s3 = s0
    for j in range(3):
        s3 = step(model, s3, 1.0 + j * 0.0025 / 3, 0.0025 / 3, command)
    assert advance(model, s0, 1.0, 0.0025, command) == s3  # 2.5 ms > max_substep: three substeps


def test_uncertainty_starts_at_t_uncertainty():
    """10% c_A CG shift from t = 0.05 s: D_theta is zero before, then the pitch acceleration of the shift."""
    p = AircraftParams(dx_cg=0.78, t_uncertainty=0.05)
    m = build_model(p)
    times, rows = simulate(m, 0.1, 0.01)
    D = dict(zip(np.round(times, 6), _column(rows, "D_theta"), strict=True))
    assert all(abs(D[t]) < 1e-12 for t in (0.0, 0.01, 0.02, 0.03, 0.04))
    # about the shifted CG the lift (= weight at trim) has arm dx: q_dot = -dx W cos(theta) / (I_y - m dx^2)
    theta = m.trim.alpha
    expected = -p.dx_cg * p.m * p.g_0 * math.cos(theta) / (p.I_y - p.m * p.dx_cg**2)
    assert D[0.05] == pytest.approx(expected, rel=0.02)  # thrust/drag moments about the new CG are ~1%
    assert expected == pytest.approx(-0.39, abs=0.01)


def test_uncertainty_changes_only_the_true_model():
    p = AircraftParams(k_I=0.3, k_C=-0.3, dx_cg=0.78, dy_cg=0.156, dz_cg=0.156)
    m = build_model(p)
    nominal = build_model(AircraftParams())
    assert m.allocator == nominal.allocator  # the allocator never sees the uncertainty
    assert m.trim == nominal.trim
    assert m.uncertain.aero.moment_scale == pytest.approx(0.7)
    assert m.uncertain.inertia[1][1] == pytest.approx(1.3 * p.I_y)


def test_theta_reaching_90_deg_is_a_domain_error():
    p = AircraftParams(aero_on=False, gravity_on=False, thrust_on=False, q_0=1.0)
    m = build_model(p)
    # theta = alpha_0 + q_0 t reaches 89.9 deg at t = 1.5018 s: caught at the end of that 1 ms substep
    with pytest.raises(DomainError, match=r"theta reached 89\.9\d deg at t = 1\.502 s"):
        simulate(m, 3.0, 0.01)


@pytest.mark.parametrize(
    "index, value, words",
    [(4, float("nan"), "state q became non-finite at t = 2.5 s"), (11, -1.0, "altitude h = -1 m at t = 2.5"),
     (0, float("inf"), "state u became non-finite")],
)  # fmt: skip
def test_domain_errors_name_the_variable_and_time(model, index, value, words):
    x = list(initial_state(model).x)
    x[index] = value
    with pytest.raises(DomainError, match=words.replace(".", r"\.")):
        check_domain(PlantState(tuple(x), model.trim.deflections), 2.5)


def test_invalid_parameters_raise_with_every_problem():
    with pytest.raises(ValueError, match=r"plant: invalid parameters: m = -1 must be > 0 kg; tau_act = 0"):
        build_model(AircraftParams(m=-1.0, tau_act=0.0))
