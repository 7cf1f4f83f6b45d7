"""Exact second-order reference prefilter r'' = wn^2 (u - r) - 2 zeta wn r', states (r, r').

Over a piece of the raw shape (:mod:`signals`), u is a constant plus a sinusoid, so the filter has the
closed-form solution x(t + tau) = Phi(tau) (x(t) - x_p(t)) + x_p(t + tau), with Phi = expm(A tau) in closed
form and x_p the forced response to the piece. A communication step is split at the shape's switching times,
so the result is the exact solution whatever the step size, and r' and r'' are the filter's own state and
state derivative (exact).
"""

from __future__ import annotations

import math
from math import hypot  # Python's own (correctly rounded), not libc's, also when compiled

from .params import ChannelParams
from .signals import T_EPS, Piece, piece_at, piece_value, switch_times

State = tuple[float, float]


def transition_matrix(wn: float, zeta: float, tau: float) -> tuple[float, float, float, float]:
    """Entries (a11, a12, a21, a22) of expm(A tau), A = [[0, 1], [-wn^2, -2 zeta wn]] (wn, zeta > 0).

    Uses expm = e^(mu tau) [C I + S (A - mu I)] with mu = -zeta wn, C = cosh(kappa tau),
    S = sinh(kappa tau)/kappa and kappa^2 = wn^2 (zeta^2 - 1): cos/sin when underdamped, a series near
    zeta = 1, and for the overdamped case exponentials that cannot overflow. tau >= 0 [s].
    """
    mu = -zeta * wn
    kk = wn * wn * (zeta * zeta - 1.0)  # kappa^2
    x2 = kk * tau * tau
    if abs(x2) < 1e-6:
        em = math.exp(mu * tau)
        ec = em * (1.0 + x2 / 2.0 + x2 * x2 / 24.0)
        es = em * tau * (1.0 + x2 / 6.0 + x2 * x2 / 120.0)
    elif x2 > 0.0:
        kappa = math.sqrt(kk)
        e_fast, e_slow = math.exp((mu - kappa) * tau), math.exp((mu + kappa) * tau)
        ec = 0.5 * (e_slow + e_fast)
        es = 0.5 * (e_slow - e_fast) / kappa
    else:
        nu = math.sqrt(-kk)
        em = math.exp(mu * tau)
        ec = em * math.cos(nu * tau)
        es = em * math.sin(nu * tau) / nu
    zw = zeta * wn
    return ec + zw * es, es, -wn * wn * es, ec - zw * es


def forced_state(piece: Piece, wn: float, zeta: float, t: float) -> State:
    """Forced response (r_p, r_p') of the filter to a piece at t: the constant, and the sine through G(jw)."""
    level, amp, w, t_ref = piece
    if amp == 0.0:
        return level, 0.0
    re, im = wn * wn - w * w, 2.0 * zeta * wn * w
    gain = wn * wn / hypot(re, im)
    phase = w * (t - t_ref) - math.atan2(im, re)
    return level + amp * gain * math.sin(phase), amp * gain * w * math.cos(phase)


def propagate(x: State, piece: Piece, wn: float, zeta: float, t: float, tau: float) -> State:
    """Exact filter state at t + tau [s] from x at t, the input following ``piece`` throughout."""
    a11, a12, a21, a22 = transition_matrix(wn, zeta, tau)
    p0, p1 = forced_state(piece, wn, zeta, t)
    q0, q1 = forced_state(piece, wn, zeta, t + tau)
    d0, d1 = x[0] - p0, x[1] - p1
    return a11 * d0 + a12 * d1 + q0, a21 * d0 + a22 * d1 + q1


def advance_filter(x: State, c: ChannelParams, t: float, h: float) -> State:
    """Filter state at t + h from x at t, split at the shape's switching times inside (t, t + h)."""
    t_end = t + h
    for ts in switch_times(c):
        if t + T_EPS < ts < t_end - T_EPS:
            x = propagate(x, piece_at(c, t), c.wn, c.zeta, t, ts - t)
            t = ts
    return propagate(x, piece_at(c, t), c.wn, c.zeta, t, t_end - t)


def initial_filter_state(c: ChannelParams, t0: float) -> State:
    """Filter at rest on the raw input at t0: (u(t0), 0)."""
    return piece_value(piece_at(c, t0), t0)[0], 0.0


def filtered_reference(x: State, c: ChannelParams, t: float) -> tuple[float, float, float]:
    """(r, r', r'') [rad, rad/s, rad/s^2] of the filter state x at t, r'' from the filter equation."""
    u = piece_value(piece_at(c, t), t)[0]
    return x[0], x[1], c.wn * c.wn * (u - x[0]) - 2.0 * c.zeta * c.wn * x[1]
