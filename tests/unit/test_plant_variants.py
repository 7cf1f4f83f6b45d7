"""Plant variants beside the paper's model: second-order actuators, delayed surface commands, ramped uncertainty.

Each is off by default, and then the plant is the first-order model bit for bit (the golden trajectory test
holds that for the closed loop; here the core functions).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from fmus.plant.actuators import make_actuator_constants, second_order_transition, step_actuators2
from fmus.plant.dynamics import make_dynamics_constants
from fmus.plant.model import build_model, constants_at, initial_state, simulate, uncertainty_fraction
from fmus.plant.params import AircraftParams, check_params

SECOND = AircraftParams(actuator_order=2, omega_act=40.0, zeta_act=0.7)
UNCERTAIN = dict(k_I=-0.3, k_C=0.3, dx_cg=-0.78, dy_cg=0.156, dz_cg=-0.156, t_uncertainty=0.2)


@settings(max_examples=60)
@given(st.floats(1e-5, 0.1), st.floats(1.0, 300.0), st.floats(0.05, 3.0))
def test_transition_is_the_matrix_exponential(h, omega, zeta):
    A = np.array([[0.0, 1.0], [-(omega**2), -2.0 * zeta * omega]])
    want = expm(A * h)
    got = np.array(second_order_transition(h, omega, zeta)).reshape(2, 2)
    # scaling and squaring loses about log2(|A h|) ulps per squaring: up to ~1e-13 relative for |A h| ~ 300
    # (omega 300 rad/s, h 0.1 s); at the plant's h = 1 ms, |A h| < 10, it is ~1e-15
    norm = np.abs(A * h).sum(axis=1).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15 * (1.0 + norm) * np.abs(want).max())


def test_small_step_is_the_exact_second_order_response():
    """Below every limit, d(t) = c (1 - e^(-zeta w t) (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t))."""
    act = make_actuator_constants(SECOND)
    h, c, w, z = 1e-3, math.radians(0.5), SECOND.omega_act, SECOND.zeta_act
    phi = second_order_transition(h, w, z)
    d, r = (0.0,) * 6, (0.0,) * 6
    wd = w * math.sqrt(1 - z * z)
    for k in range(1, 400):
        d, r = step_actuators2(d, r, (c,) * 6, h, act, phi)
        t = k * h
        want = c * (1 - math.exp(-z * w * t) * (math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t)))
        assert abs(d[0] - want) <= 1e-12 * c


commands = st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1, 1)), min_size=6, max_size=6)


@settings(max_examples=200)
@given(st.lists(commands, min_size=1, max_size=40), st.floats(1e-4, 0.02), st.floats(5.0, 200.0), st.floats(0.1, 2.0))
def test_second_order_actuators_never_exceed_their_limits(sequence, h, omega, zeta):
    act = make_actuator_constants(dataclasses.replace(SECOND, omega_act=omega, zeta_act=zeta))
    phi = second_order_transition(h, omega, zeta)
    d, r = (0.0, 0.01, -0.02, 0.3, 0.0, 0.349), (0.0,) * 6
    for cmd in sequence:
        new, r = step_actuators2(d, r, cmd, h, act, phi)
        for old, now, rate, lim, rmax in zip(d, new, r, act.delta_max, act.rate_max, strict=True):
            assert math.isfinite(now) and math.isfinite(rate)
            assert abs(now) <= lim and abs(rate) <= rmax
            assert abs(now - old) <= rmax * h + 1e-15
        d = new


def _deflections(params: AircraftParams, n: int, command) -> np.ndarray:
    model = build_model(params)
    _, rows = simulate(model, n * 1e-3, 1e-3, command_fn=command)
    return np.array(rows)[:, 16:22]


def test_delayed_commands_are_the_undelayed_ones_shifted():
    """Allocation off, 12 ms of delay: the deflections are those of the undelayed plant 12 steps later."""
    base = AircraftParams(allocation=False)
    trim = build_model(base).trim.deflections
    pulse = tuple(d + (0.02 if i < 4 else 0.0) for i, d in enumerate(trim))

    def command(t, out):
        return pulse if 0.05 <= t < 0.15 else trim

    plain = _deflections(base, 300, command)
    delayed = _deflections(dataclasses.replace(base, delay_act=0.012), 300, command)
    # the state differs once the surfaces move, but the surface channel alone is a pure shift of the command
    np.testing.assert_allclose(delayed[12:, :4], plain[:-12, :4], rtol=0, atol=1e-15)
    np.testing.assert_allclose(delayed[:62, :4], np.repeat(plain[:1, :4], 62, axis=0), rtol=0, atol=0)


def test_fractional_delay_lies_between_the_neighbouring_whole_delays():
    base = AircraftParams(allocation=False)
    trim = build_model(base).trim.deflections
    ramp = lambda t, out: tuple(d + 0.1 * t for d in trim)  # noqa: E731 - linear in t: interpolation is exact
    a = _deflections(dataclasses.replace(base, delay_act=0.0105), 100, ramp)
    lo = _deflections(dataclasses.replace(base, delay_act=0.010), 100, ramp)
    hi = _deflections(dataclasses.replace(base, delay_act=0.011), 100, ramp)
    np.testing.assert_allclose(a[30:], 0.5 * (lo[30:] + hi[30:]), rtol=0, atol=1e-12)


def test_ramp_grows_the_uncertainty_linearly():
    p = AircraftParams(**UNCERTAIN, t_uncertainty_ramp=0.4)
    assert uncertainty_fraction(p, 0.1) == 0.0 and uncertainty_fraction(p, 0.4) == 0.5
    assert uncertainty_fraction(p, 0.7) == 1.0
    model = build_model(p)
    half = constants_at(model, 0.4)
    want = make_dynamics_constants(p, model.trim.thrust, True, scale=0.5)
    np.testing.assert_allclose(np.array(half.mass_matrix_inv), np.array(want.mass_matrix_inv), rtol=1e-12)
    assert half.aero.moment_scale == 1.0 + 0.5 * p.k_C
    assert constants_at(model, 0.6) is model.uncertain and constants_at(model, 0.19) is model.nominal


def test_ramp_of_zero_is_the_step_bit_for_bit():
    step = np.array(simulate(build_model(AircraftParams(**UNCERTAIN)), 0.5, 1e-3)[1])
    ramp0 = np.array(simulate(build_model(AircraftParams(**UNCERTAIN, t_uncertainty_ramp=0.0)), 0.5, 1e-3)[1])
    assert np.array_equal(step, ramp0)
    slow = np.array(simulate(build_model(AircraftParams(**UNCERTAIN, t_uncertainty_ramp=0.2)), 0.5, 1e-3)[1])
    assert np.array_equal(slow[:200], step[:200]) and not np.array_equal(slow[201:], step[201:])


def test_defaults_keep_the_two_field_state():
    """First-order, undelayed: PlantState carries no rate or queue (the saved FMU state is unchanged)."""
    model = build_model(AircraftParams())
    state = initial_state(model)
    assert state.rate == () and state.queue == ()
    assert initial_state(build_model(SECOND)).rate == (0.0,) * 6


def test_variant_parameters_are_checked():
    problems = check_params(AircraftParams(actuator_order=3, zeta_act=0.0, delay_act=-0.1, t_uncertainty_ramp=-1))
    text = "; ".join(problems)
    assert all(n in text for n in ("actuator_order", "zeta_act", "delay_act", "t_uncertainty_ramp")), text
