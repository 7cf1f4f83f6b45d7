"""ISA atmosphere and the aerodynamic model against docs/aircraft-data.md and the sign conventions it states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reference.plant import aero_coefficients, aero_moments, bare_moment_coefficients, surface_moment_coefficients

from fmus.plant.aero import make_aero_constants
from fmus.plant.atmosphere import density, geopotential_altitude, isa
from fmus.plant.model import build_model, initial_state
from fmus.plant.params import AircraftParams

DEG20 = math.radians(20.0)


def test_isa_at_12km_matches_aircraft_data():
    # docs/aircraft-data.md, "ISA at 12,000 m": values given to 4-5 significant digits
    T, p, rho, a = isa(12000.0)
    assert geopotential_altitude(12000.0) == pytest.approx(11977, abs=0.5)
    assert T == pytest.approx(216.65, abs=1e-9)
    assert p == pytest.approx(19399, rel=1e-4)
    assert rho == pytest.approx(0.31194, rel=2e-5)
    assert a == pytest.approx(295.07, rel=2e-5)
    V = 0.6 * a
    assert V == pytest.approx(177.04, rel=3e-5)
    assert 0.5 * rho * V * V == pytest.approx(4888.7, rel=2e-5)


def test_isa_sea_level_and_layer_continuity():
    T, p, rho, a = isa(0.0)
    assert (T, p) == (pytest.approx(288.15), pytest.approx(101325.0))
    assert rho == pytest.approx(1.225, rel=1e-6)  # the ISA sea-level density
    for H in (11000.0, 20000.0):  # layer bases are geopotential
        h = H * 6356766.0 / (6356766.0 - H)
        below, above = isa(h - 1e-6), isa(h + 1e-6)
        assert_allclose(below, above, rtol=1e-9)
    for h in (0.0, 5000.0, 11500.0, 12000.0, 19000.0, 25000.0):
        assert density(h) == pytest.approx(isa(h)[2], rel=1e-13)


angles = st.floats(-0.4, 0.4)
rates = st.floats(-0.2, 0.2)
deflections = st.lists(st.floats(-0.35, 0.35), min_size=6, max_size=6)


@settings(max_examples=200, deadline=None)
@given(angles, angles, rates, rates, rates, deflections, st.floats(0.5, 1.5))
def test_full_coefficients_equal_bare_plus_surfaces(alpha, beta, ph, qh, rh, d, scale):
    """The two readable forms of the moment coefficients agree: ``aero_coefficients`` sums bare airframe and
    surfaces in one expression (as ``dynamics.derivatives`` inlines it), ``bare_moment_coefficients`` +
    ``surface_moment_coefficients`` split them (as ``model.outputs`` and the allocator do).

    Tolerance: k (a + b) against k a + k b regroups the sums; each coefficient is O(0.1-1) and a few ulp off.
    """
    a = make_aero_constants(AircraftParams(), moment_scale=scale)
    _, _, _, Cl, Cm, Cn = aero_coefficients(alpha, beta, ph, qh, rh, d, a)
    bare = bare_moment_coefficients(alpha, beta, ph, qh, rh, a)
    surf = surface_moment_coefficients(d, a)
    assert_allclose([Cl, Cm, Cn], np.add(bare, surf), rtol=1e-12, atol=1e-15)


def test_sign_conventions():
    """docs/aircraft-data.md: TE down > 0; delta_a = (dL-dR)/2 > 0 rolls right; left rudder nose left."""
    a = make_aero_constants(AircraftParams())
    zero = (0.0,) * 6
    base = aero_coefficients(0.05, 0.0, 0.0, 0.0, 0.0, zero, a)
    sym = aero_coefficients(0.05, 0.0, 0.0, 0.0, 0.0, (0.1, 0.1, 0.1, 0.1, 0.0, 0.0), a)
    assert sym[0] > base[0]  # trailing edge down adds lift
    outer = surface_moment_coefficients((0.0, 0.0, 0.1, 0.1, 0.0, 0.0), a)
    inner = surface_moment_coefficients((0.1, 0.1, 0.0, 0.0, 0.0, 0.0), a)
    assert outer[1] < 0.0 < inner[1]  # outer elevons behind the CG pitch down, inner ones (ahead) up
    roll = surface_moment_coefficients((0.1, -0.1, 0.1, -0.1, 0.0, 0.0), a)
    assert roll[0] > 0.0 and roll[2] < 0.0  # right roll, adverse (left) yaw
    left = surface_moment_coefficients((0.0, 0.0, 0.0, 0.0, 0.1, 0.0), a)
    right = surface_moment_coefficients((0.0, 0.0, 0.0, 0.0, 0.0, 0.1), a)
    assert left[2] < 0.0 < right[2] and left[2] == -right[2]
    drag_l = aero_coefficients(0.05, 0.0, 0.0, 0.0, 0.0, (0, 0, 0, 0, 0.1, 0), a)[1]
    drag_neg = aero_coefficients(0.05, 0.0, 0.0, 0.0, 0.0, (0, 0, 0, 0, -0.1, 0), a)[1]
    assert drag_l - base[1] == pytest.approx(0.032 * 0.1) and drag_neg == drag_l  # drag of the opening |d|


@pytest.mark.parametrize(
    "surfaces, axis, expected",
    [
        # docs/aircraft-data.md "Angular acceleration at 20 deg" (I^-1 M with the paper's inertia, incl. I_xz)
        ((0, 0, DEG20, DEG20, 0, 0), 1, -1.37),  # outer symmetric: q_dot
        ((DEG20, DEG20, 0, 0, 0, 0), 1, 0.17),  # inner symmetric
        ((0, 0, DEG20, -DEG20, 0, 0), 0, 7.35),  # outer differential: p_dot
        ((0, 0, DEG20, -DEG20, 0, 0), 2, -1.14),  # ... and its adverse r_dot
        ((DEG20, -DEG20, 0, 0, 0, 0), 0, 1.67),  # inner differential
        ((0, 0, 0, 0, DEG20, 0), 2, -0.65),  # drag rudder (left: nose left)
    ],
)
def test_control_power_matches_aircraft_data(surfaces, axis, expected):
    model = build_model(AircraftParams())
    x = initial_state(model).x
    M = np.array(aero_moments(x, surfaces, model.nominal.aero)[1])
    acc = np.array(model.nominal.inertia_inv) @ M
    # the data are rounded to 2-3 significant digits: 2% (and 0.005 rad/s^2 for the small ones)
    assert acc[axis] == pytest.approx(expected, rel=0.02, abs=0.005)
