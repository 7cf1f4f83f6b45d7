"""Trim at the paper's initial condition (12 km, Mach 0.6) against docs/aircraft-data.md's trim check."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import fsolve

from fmus.plant.dynamics import make_dynamics_constants
from fmus.plant.params import AircraftParams
from fmus.plant.trim import TrimError, trim_aircraft, trim_residual


def test_trim_matches_aircraft_data():
    t = trim_aircraft(AircraftParams())
    assert t.solved
    assert t.residual < 1e-10
    # docs/aircraft-data.md: alpha = 3.85 deg, elevons +0.057 deg, thrust 33.70 kN, drag 33.62 kN, L/D = 31.80
    # (values rounded to the digits given; Cm0 = 0.0113 is itself rounded, which moves delta_e by ~0.001 deg)
    assert math.degrees(t.alpha) == pytest.approx(3.85, abs=0.005)
    assert math.degrees(t.delta_e) == pytest.approx(0.057, abs=0.002)
    assert t.thrust == pytest.approx(33700, abs=50)
    assert t.V == pytest.approx(177.04, abs=0.01)
    weight = 109260 * 9.80665
    drag = t.thrust * math.cos(t.alpha)  # thrust along body x, level flight: T cos(alpha) = D
    lift = weight - t.thrust * math.sin(t.alpha)
    assert drag == pytest.approx(33620, abs=50)
    assert lift / drag == pytest.approx(31.8, abs=0.05)  # Table 1's lift-to-drag ratio


def test_trim_agrees_with_scipy():
    """Our numpy Newton solve (the FMU may not import scipy) equals scipy's fsolve on the same equations."""
    p = AircraftParams()
    t = trim_aircraft(p)
    k = make_dynamics_constants(p, 0.0, uncertain=False)
    z = fsolve(lambda z: trim_residual(z, p, k, t.V), [p.alpha_0, 0.0, 30000.0], xtol=1e-13)
    assert np.allclose(z, [t.alpha, t.delta_e, t.thrust], rtol=1e-8, atol=1e-12)


def test_no_trim_when_a_force_is_switched_off():
    t = trim_aircraft(AircraftParams(aero_on=False))
    assert not t.solved and t.alpha == AircraftParams().alpha_0 and t.thrust == 0.0


def test_impossible_trim_is_a_clear_error():
    with pytest.raises(TrimError, match=r"Ma_0 = 0.25.*alpha"):
        trim_aircraft(replace(AircraftParams(), Ma_0=0.25))
