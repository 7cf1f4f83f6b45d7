"""``fmus/kinematics.py`` (eq. 6, shared by the plant and controller FMUs) against the matrix forms of
``tests/reference/kinematics.py``, and the plant's and controller's uses of it against each other."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from reference.kinematics import kinematic_matrix, kinematic_matrix_inverse, kinematic_matrix_rate
from reference.plant import euler_accelerations  # the readable form of what plant outputs inline

from fmus import kinematics
from fmus.controller.law import control_acceleration, law_constants
from fmus.controller.params import ControllerParams

angle = st.floats(-3.0, 3.0)
theta_ = st.floats(-1.45, 1.45)  # |theta| < 83 deg: cond(P_X) = 1/cos(theta) stays below ~10
vec = st.tuples(*[st.floats(-5.0, 5.0)] * 3)


def _trig(phi: float, theta: float) -> tuple[float, float, float, float]:
    return math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)


# Tolerances: each component is a sum of two or three products of O(1) factors, so the scalar and the matrix
# forms differ by a few ulp of the largest term; 1e-13 of |x| (plus 1e-14 absolute) bounds that with margin, and
# the inverse adds a factor 1/cos(theta) <= 9 (|theta| <= 1.45).
@settings(max_examples=300, deadline=None)
@given(phi=angle, theta=theta_, x=vec)
def test_body_rates_is_P_X(phi, theta, x):
    want = np.array(kinematic_matrix(phi, theta)) @ np.array(x)
    assert_allclose(
        kinematics.body_rates(*_trig(phi, theta), *x), want, rtol=1e-13, atol=1e-13 * max(map(abs, x)) + 1e-14
    )


@settings(max_examples=300, deadline=None)
@given(phi=angle, theta=theta_, x_dot=vec)
def test_rate_product_is_P_X_dot_times_X_dot(phi, theta, x_dot):
    want = np.array(kinematic_matrix_rate(phi, theta, x_dot[0], x_dot[1])) @ np.array(x_dot)
    scale = max(map(abs, x_dot)) ** 2 + 1e-300
    assert_allclose(kinematics.rate_product(*_trig(phi, theta), *x_dot), want, rtol=1e-13, atol=1e-13 * scale)


@settings(max_examples=300, deadline=None)
@given(phi=angle, theta=theta_, w=vec)
def test_both_inverse_forms_are_P_X_inverse(phi, theta, w):
    """The plant's P_X^-1 (``euler_rates``) and the controller's (``euler_rates_tan``) are the same matrix."""
    want = np.array(kinematic_matrix_inverse(phi, theta)) @ np.array(w)
    sphi, cphi, sth, cth = _trig(phi, theta)
    atol = 1e-12 * max(map(abs, w)) / cth + 1e-14
    assert_allclose(kinematics.euler_rates(sphi, cphi, sth, cth, *w), want, rtol=1e-12, atol=atol)
    assert_allclose(kinematics.euler_rates_tan(sphi, cphi, sth / cth, cth, *w), want, rtol=1e-12, atol=atol)
    back = np.array(kinematic_matrix(phi, theta)) @ np.array(kinematics.euler_rates(sphi, cphi, sth, cth, *w))
    assert_allclose(back, w, rtol=1e-12, atol=atol)


def test_plant_and_controller_agree_on_the_attitude_acceleration():
    """Eq. (6) ties the FMUs: the acceleration X'' the plant reports for a body acceleration omega' at X' = 0 is
    the controller's B U for U = I omega' (the same P_X^-1, one in each FMU)."""
    p = ControllerParams()
    c = law_constants(p)
    inertia = np.array([[p.Ix, 0.0, -p.Ixz], [0.0, p.Iy, 0.0], [-p.Ixz, 0.0, p.Iz]])
    rng = np.random.default_rng(6)
    for _ in range(200):
        phi, theta = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4)
        w_dot = rng.uniform(-2, 2, 3)
        plant = euler_accelerations(phi, theta, 0.0, 0.0, 0.0, tuple(w_dot))
        controller = control_acceleration(tuple(inertia @ w_dot), phi, theta, c)
        # I^-1 (I omega') in the controller: cond(I) ~ 2, so ~1e-15 relative before P_X^-1 (<= 1/cos 1.4 ~ 6)
        assert_allclose(controller, plant, rtol=1e-12, atol=1e-13 * np.max(np.abs(w_dot)) / math.cos(theta))


@pytest.mark.parametrize("module", ["fmus.plant.kinematics", "fmus.controller.kinematics"])
def test_the_fmu_folders_see_the_shared_module(module):
    """In the repository each FMU folder's ``kinematics`` is ``fmus/kinematics.py`` (the builder bundles that file)."""
    import importlib

    mod = importlib.import_module(module)
    for name in mod.__all__:
        assert getattr(mod, name) is getattr(kinematics, name)
