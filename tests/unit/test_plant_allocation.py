"""Control allocation: exact where nothing saturates, one drag rudder at a time, limits and redistribution."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reference.plant import aero_moments, forces_moments

from fmus.plant.allocation import allocate_moments, allocation_bounds, virtual_from_surfaces
from fmus.plant.model import build_model, initial_state
from fmus.plant.params import AircraftParams

H = 1e-3


@pytest.fixture(scope="module")
def model():
    return build_model(AircraftParams(allocation_rate_aware=False))


@pytest.fixture(scope="module")
def rate_aware_model():
    return build_model(AircraftParams())


def perturbed_state(model, dv, dalpha, beta, rates):
    x = list(initial_state(model).x)
    V = model.trim.V + dv
    alpha = model.trim.alpha + dalpha
    x[0], x[1], x[2] = (
        V * math.cos(alpha) * math.cos(beta),
        V * math.sin(beta),
        V * math.sin(alpha) * math.cos(beta),
    )
    x[3], x[4], x[5] = rates
    return x


def test_zero_command_at_trim_gives_the_trim_deflections(rate_aware_model):
    m = rate_aware_model
    x = initial_state(m).x
    # zero total moment at trim = the bare airframe's moment cancelled by the trim elevons
    bare, surf = aero_moments(x, m.trim.deflections, m.nominal.aero)
    assert_allclose(np.add(bare, surf), 0.0, atol=1e-6)  # N.m, of moments ~1e4
    d = allocate_moments((0.0, 0.0, 0.0), x, m.trim.deflections, m.allocator, H)
    assert_allclose(d, m.trim.deflections, rtol=0, atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-20, 20), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
    st.tuples(st.floats(-0.2, 0.2), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)),
    # up to beyond the control power (about half of uniform draws saturate something)
    st.tuples(st.floats(-1.2e7, 1.2e7), st.floats(-3e6, 3e6), st.floats(-8e5, 8e5)),
)  # fmt: skip
def test_realised_moment_equals_command_where_nothing_saturates(model, dv, dalpha, beta, rates, cmd):
    """No uncertainty: the true total moment at the allocated deflections is the command (rounding only)."""
    x = perturbed_state(model, dv, dalpha, beta, rates)
    d = allocate_moments(cmd, x, model.trim.deflections, model.allocator, H)
    lo, hi = allocation_bounds(model.trim.deflections, model.allocator, H)
    v = virtual_from_surfaces(d)
    saturated = any(not lo[i] + 1e-12 < v[i] < hi[i] - 1e-12 for i in range(5))
    realised = forces_moments(x, d, model.uncertain)[3:]  # true model; no uncertainty set
    if not saturated:
        # rounding of a pseudo-inverse solution on ~1e6 N.m: 1e-9 relative, 1e-3 N.m absolute
        assert_allclose(realised, cmd, rtol=1e-9, atol=1e-3)
    assert min(d[4], d[5]) == 0.0  # only one drag rudder opens
    for di, lim in zip(d, model.actuators.delta_max, strict=True):
        assert abs(di) <= lim


def test_property_test_sees_unsaturated_cases(model):
    """Guard for the property above: moderate commands are reachable without saturation."""
    x = initial_state(model).x
    d = allocate_moments((5e5, -5e5, 1e5), x, model.trim.deflections, model.allocator, H)
    assert max(abs(v) for v in d) < math.radians(15)
    assert_allclose(forces_moments(x, d, model.uncertain)[3:], (5e5, -5e5, 1e5), rtol=1e-9)


def test_yaw_sign_selects_the_drag_rudder(model):
    x = initial_state(model).x
    nose_left = allocate_moments((0.0, 0.0, -2e5), x, model.trim.deflections, model.allocator, H)
    nose_right = allocate_moments((0.0, 0.0, 2e5), x, model.trim.deflections, model.allocator, H)
    assert nose_left[4] > 0.0 and nose_left[5] == 0.0
    assert nose_right[5] > 0.0 and nose_right[4] == 0.0


def test_redistribution_beats_clipping(model):
    """A roll demand that saturates the outer elevons: re-solving with the rest gets closer than clipping."""
    x = initial_state(model).x
    cmd = np.array([1.6e7, 0.0, 0.0])
    d = np.array(allocate_moments(cmd, x, model.trim.deflections, model.allocator, H))
    lim = np.array(model.actuators.delta_max)
    assert np.all(np.abs(d) <= lim)
    assert abs(abs(d[2]) - lim[2]) < 1e-12  # outer elevons saturated
    # unconstrained solution of the same problem, clipped
    tab = model.allocator
    free = np.array(tab.pinv[31])
    bare = np.array(aero_moments(x, (0.0,) * 6, model.nominal.aero)[0])
    Q = model.trim.Q
    e = np.array(tab.inertia_inv) @ (cmd - bare) / Q - np.array(tab.A_v_trim)
    v = np.clip(np.array(tab.v_trim) + free @ e, -lim[:5], lim[:5])
    clipped = (v[0], v[1], v[2], v[3], max(v[4], 0.0), max(-v[4], 0.0))
    inv = np.array(tab.inertia_inv)

    def acc_error(defl):
        return np.linalg.norm(inv @ (np.array(forces_moments(x, defl, model.uncertain)[3:]) - cmd))

    assert acc_error(d) < 0.9 * acc_error(clipped)


def test_huge_commands_stay_within_limits_and_push_the_right_way(model):
    x = initial_state(model).x
    for axis in range(3):
        for sign in (-1.0, 1.0):
            cmd = [0.0, 0.0, 0.0]
            cmd[axis] = sign * 1e9
            d = allocate_moments(cmd, x, model.trim.deflections, model.allocator, H)
            assert all(abs(di) <= lim for di, lim in zip(d, model.actuators.delta_max, strict=True))
            realised = forces_moments(x, d, model.uncertain)[3:]
            assert sign * realised[axis] > 1e5  # the commanded axis gets a large moment of the right sign


def test_rate_aware_bounds_keep_commands_within_the_rate_band(rate_aware_model):
    """With allocation_rate_aware, every command is within rate_max * tau of the current position."""
    m = rate_aware_model
    x = initial_state(m).x
    d_now = m.trim.deflections
    d = allocate_moments((3e6, 3e6, 5e5), x, d_now, m.allocator, H)
    band = [r * m.actuators.tau for r in m.actuators.rate_max]
    v, v_now = virtual_from_surfaces(d), virtual_from_surfaces(d_now)
    for i in range(5):
        assert abs(v[i] - v_now[i]) <= band[i] + 1e-15
