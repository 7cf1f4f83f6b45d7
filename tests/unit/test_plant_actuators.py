"""Surface actuators: limits are never exceeded; the unsaturated response is the exact first-order lag."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from fmus.plant.actuators import lag_factor, make_actuator_constants, step_actuators
from fmus.plant.params import AircraftParams

ACT = make_actuator_constants(AircraftParams())

commands = st.lists(
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1.0, 1.0)), min_size=6, max_size=6
)


@settings(max_examples=300, deadline=None)
@given(st.lists(commands, min_size=1, max_size=40), st.floats(1e-5, 0.05), st.floats(1e-4, 0.5))
def test_actuators_never_exceed_deflection_or_rate_limits(sequence, h, tau):
    act = ACT._replace(tau=tau)
    factor = lag_factor(h, tau)
    d = (0.0, 0.01, -0.02, 0.3, 0.0, 0.349)
    for cmd in sequence:
        new = step_actuators(d, cmd, h, act, factor)
        for old, now, lim, rate in zip(d, new, act.delta_max, act.rate_max, strict=True):
            assert math.isfinite(now)
            assert abs(now) <= lim
            # one rounding of d + step may exceed rate*h by an ulp of |d| (<= 0.35 rad): 1e-15 absolute
            assert abs(now - old) <= rate * h + 1e-15
        d = new


def test_small_step_is_the_exact_first_order_lag():
    """Below the rate limit, d(t) = c (1 - exp(-t/tau)) at every substep (exact ZOH solution)."""
    h, tau, c = 1e-3, ACT.tau, math.radians(1.0)  # 1 deg: initial rate 20 deg/s < 100 deg/s
    factor = lag_factor(h, tau)
    d = (0.0,) * 6
    for k in range(1, 301):
        d = step_actuators(d, (c,) * 6, h, ACT, factor)
        assert abs(d[0] - c * -math.expm1(-k * h / tau)) <= 1e-15


def test_large_step_is_rate_limited_then_lags():
    h = 1e-3
    factor = lag_factor(h, ACT.tau)
    d = (0.0,) * 6
    target = math.radians(15.0)
    d = step_actuators(d, (target,) * 6, h, ACT, factor)
    assert abs(d[0] - ACT.rate_max[0] * h) <= 1e-15  # full rate in the first substep
    for _ in range(2000):
        d = step_actuators(d, (target,) * 6, h, ACT, factor)
    assert abs(d[0] - target) < 1e-12


def test_nan_command_holds_the_surface():
    d = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    new = step_actuators(d, (float("nan"),) + (0.0,) * 5, 1e-3, ACT, lag_factor(1e-3, ACT.tau))
    assert new[0] == 0.1
