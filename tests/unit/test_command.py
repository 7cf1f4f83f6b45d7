"""Command generator core: shapes, exact prefilter, derivatives vs finite differences, step independence."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from fmus.command.generator import advance_states, command_channels, initial_states, references
from fmus.command.params import ChannelParams, CommandParams, check_params
from fmus.command.prefilter import advance_filter, filtered_reference, initial_filter_state, transition_matrix
from fmus.command.signals import raw_reference

PULSE = ChannelParams(base=0.1, amplitude=0.05, t_on=2.0, t_off=8.0, shape=1, frequency=0.5, wn=0.0, zeta=1.0)


def simulate(c: ChannelParams, h: float, T: float, t0: float = 0.0):
    """Times and (r, r_dot, r_ddot) of one channel stepped like a master does (t = t0 + k h)."""
    n = int(round((T - t0) / h))
    x = initial_filter_state(c, t0)
    out = [filtered_reference(x, c, t0) if c.wn else raw_reference(c, t0)]
    for k in range(n):
        t = t0 + k * h
        if c.wn:
            x = advance_filter(x, c, t, h)
        out.append(filtered_reference(x, c, t0 + (k + 1) * h) if c.wn else raw_reference(c, t0 + (k + 1) * h))
    return t0 + h * np.arange(n + 1), np.array(out)


def test_paper_defaults_are_the_sect4_pulses_on_the_trim_attitude():
    chans = command_channels(CommandParams())
    assert check_params(CommandParams()) == []
    before = [raw_reference(c, 1.0)[0] for c in chans]
    during = [raw_reference(c, 5.0)[0] for c in chans]
    after = [raw_reference(c, 9.0)[0] for c in chans]
    np.testing.assert_allclose(before, [0.0, math.radians(3.85), 0.0], atol=1e-15)
    np.testing.assert_allclose(during, [math.radians(5.0), math.radians(3.85 + 4.0), 0.0], atol=1e-15)
    np.testing.assert_allclose(after, before, atol=1e-15)


def test_raw_shapes():
    step = dataclasses.replace(PULSE, shape=0)
    doublet = dataclasses.replace(PULSE, shape=2)
    sine = dataclasses.replace(PULSE, shape=3)
    on, off = 0.1 + 0.05, 0.1
    assert raw_reference(step, 1.999) == (off, 0.0, 0.0) and raw_reference(step, 2.0) == (on, 0.0, 0.0)
    assert raw_reference(step, 100.0)[0] == on
    assert raw_reference(PULSE, 7.999)[0] == on and raw_reference(PULSE, 8.0)[0] == off
    assert [raw_reference(doublet, t)[0] for t in (1.0, 3.0, 5.0, 7.0, 9.0)] == [
        off,
        on,
        0.1 - 0.05,
        0.1 - 0.05,
        off,
    ]
    assert raw_reference(sine, 2.5) == pytest.approx(
        (0.1 + 0.05, 0.0, -0.05 * math.pi**2), abs=1e-15
    )  # quarter period of 0.5 Hz after t_on
    assert raw_reference(sine, 8.5) == (0.1, 0.0, 0.0)
    # a master's t0 + k h may miss the switching time by an ulp: treated as reached
    assert raw_reference(PULSE, 2.0 - 1e-13)[0] == on


@pytest.mark.parametrize("wn, zeta", [(2.0, 0.3), (2.0, 1.0), (2.0, 1.0 + 1e-9), (3.0, 2.5), (10.0, 0.7)])
def test_transition_matrix_is_expm(wn, zeta):
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    for tau in (0.0, 1e-3, 0.37, 5.0):
        np.testing.assert_allclose(
            np.reshape(transition_matrix(wn, zeta, tau), (2, 2)), expm(A * tau), rtol=1e-12, atol=1e-14
        )


def test_prefilter_step_is_the_critically_damped_closed_form_and_settles():
    c = dataclasses.replace(PULSE, shape=0, wn=4.0, zeta=1.0)
    ts, r = simulate(c, 1e-3, 6.0)
    tau = np.clip(ts - 2.0, 0.0, None)
    closed = 0.1 + 0.05 * (1.0 - (1.0 + 4.0 * tau) * np.exp(-4.0 * tau))  # r(t) of a critically damped filter
    np.testing.assert_allclose(r[:, 0], closed, atol=1e-14)
    assert r[-1, 0] == pytest.approx(0.15, abs=1e-6) and abs(r[-1, 1]) < 1e-5  # set point reached at 6 s


def test_prefilter_sine_reaches_the_forced_response():
    c = dataclasses.replace(PULSE, shape=3, frequency=0.5, t_off=60.0, wn=5.0, zeta=0.7)
    ts, r = simulate(c, 1e-2, 20.0)
    w = math.pi
    G = 25.0 / (25.0 - w * w + 2j * 0.7 * 5.0 * w)
    late = ts > 10.0  # transient ~ exp(-zeta wn 8 s) = 1e-12
    np.testing.assert_allclose(r[late, 0], 0.1 + 0.05 * abs(G) * np.sin(w * (ts[late] - 2.0) + np.angle(G)), atol=1e-12)


@pytest.mark.parametrize("shape", [0, 1, 2, 3])
@pytest.mark.parametrize("wn, zeta", [(0.0, 1.0), (1.5, 0.5), (6.0, 1.0), (6.0, 1.8)])
def test_derivatives_agree_with_finite_differences(shape, wn, zeta):
    """r' and r'' against central differences of r and r' over +-1e-5 s around every 10 ms sample.

    The filter is exact for any step, so r(t +- delta) comes from propagating the sample states by delta.
    """
    c = dataclasses.replace(PULSE, shape=shape, wn=wn, zeta=zeta, t_on=1.0, t_off=3.0, frequency=0.7)
    h, delta = 1e-2, 1e-5
    ts, r = simulate(c, h, 4.0)
    states = [initial_filter_state(c, 0.0)]
    for k in range(len(ts) - 1):
        states.append(advance_filter(states[-1], c, ts[k], h) if wn else states[-1])
    checked = 0
    for k in range(1, len(ts)):
        t = ts[k]
        if min(abs(t - s) for s in (1.0, 2.0, 3.0)) < 2 * delta:
            continue  # the raw shape (and r'' of the filtered one) jumps there
        if wn:
            plus = filtered_reference(advance_filter(states[k], c, t, delta), c, t + delta)
            minus = filtered_reference(advance_filter(states[k - 1], c, ts[k - 1], h - delta), c, t - delta)
        else:
            plus, minus = raw_reference(c, t + delta), raw_reference(c, t - delta)
        # truncation delta^2/6 |r^(4)| <= 1e-11 * (fastest pole 20 rad/s)^4 * 0.05 ~ 1e-7; rounding
        # 1e-16/delta
        assert (plus[0] - minus[0]) / (2 * delta) == pytest.approx(r[k, 1], abs=1e-7)
        assert (plus[1] - minus[1]) / (2 * delta) == pytest.approx(r[k, 2], abs=1e-7)
        checked += 1
    assert checked >= 390


@pytest.mark.parametrize("shape", [0, 1, 2, 3])
def test_prefilter_result_does_not_depend_on_the_step_size(shape):
    """Exact integration split at the switching times: 1 ms and 37 ms steps (37 ms misses 2 s) agree."""
    c = dataclasses.replace(PULSE, shape=shape, wn=3.0, zeta=0.6, t_off=5.0, frequency=0.3)
    ts_fine, fine = simulate(c, 1e-3, 7.4)
    ts_coarse, coarse = simulate(c, 0.037, 7.4)
    idx = np.rint(ts_coarse / 1e-3).astype(int)
    np.testing.assert_allclose(coarse[:, :2], fine[idx, :2], atol=1e-12)  # rounding of ~7000 exact steps


def test_three_channel_generator_matches_channels():
    p = CommandParams(phi_wn=3.0, theta_shape=2, psi_shape=3, psi_amplitude=0.02)
    chans = command_channels(p)
    states = initial_states(chans, 0.0)
    for k in range(3000):
        states = advance_states(states, chans, k * 1e-3, 1e-3)
    refs = references(states, chans, 3.0)
    assert refs[1] == raw_reference(chans[1], 3.0) and refs[2] == raw_reference(chans[2], 3.0)
    assert refs[0][0] == pytest.approx(math.radians(5.0) * (1 - (1 + 3.0) * math.exp(-3.0)), rel=1e-10)


@pytest.mark.parametrize(
    "changes, needle",
    [
        ({"phi_shape": 4}, "phi_shape = 4 must be one of"),
        ({"theta_t_off": 1.0}, "theta_t_off = 1.0 must be >= theta_t_on = 2.0"),
        ({"psi_shape": 3, "psi_frequency": 0.0}, "psi_frequency = 0.0 must be > 0"),
        ({"phi_wn": -1.0}, "phi_wn = -1.0 must be >= 0"),
        ({"theta_wn": 2.0, "theta_zeta": 0.0}, "theta_zeta = 0.0 must be > 0"),
        ({"psi_base": float("nan")}, "psi_base = nan is not finite"),
    ],
)
def test_bad_parameter_is_named(changes, needle):
    problems = check_params(dataclasses.replace(CommandParams(), **changes))
    assert any(needle in msg for msg in problems), problems
