"""Raw reference shapes (step, pulse, doublet, sine) and their exact time derivatives.

Each shape is piecewise ``u(t) = const + amp sin(omega (t - t_ref))`` between switching times (amp = 0 for the
flat pieces), which is what lets the prefilter integrate it exactly. Pieces are right-continuous: at a
switching time the new piece applies. The derivatives of the flat shapes are 0 (the Dirac impulses of a jump
are not representable; use the prefilter for a twice-differentiable reference, as eq. 10 assumes).
"""

from __future__ import annotations

import math

from .params import ChannelParams

# Times within this many seconds of a switching time count as reached: a master's t0 + k*h can miss 2.0 by an
# ulp.
T_EPS = 1e-9
_T_EPS = T_EPS  # the same, as a C double in the compiled module (signals.pxd)

# One analytic piece of a shape, (const, amp, omega, t_ref): u(t) = const + amp sin(omega (t - t_ref)) [rad],
# omega [rad/s], t_ref [s]. A plain tuple, not a NamedTuple: the compiled module passes it as a C struct
# (signals.pxd), which saves a Python object per call on the per-step path.
Piece = tuple[float, float, float, float]


def switch_times(c: ChannelParams) -> tuple[float, ...]:
    """Ascending times [s] at which the shape's formula changes."""
    if c.shape == 0:
        return (c.t_on,)
    if c.shape == 2:
        return (c.t_on, 0.5 * (c.t_on + c.t_off), c.t_off)
    return (c.t_on, c.t_off)


def piece_at(c: ChannelParams, t: float) -> Piece:
    """The piece of the shape in force at time t [s] (right-continuous, within :data:`T_EPS`)."""
    t = t + _T_EPS  # t >= ts - T_EPS: the switching time ts counts as reached
    base, amplitude, t_on, t_off, shape = c.base, c.amplitude, c.t_on, c.t_off, c.shape  # C doubles when compiled
    if t < t_on:
        return (base, 0.0, 0.0, 0.0)
    if shape == 0:
        return (base + amplitude, 0.0, 0.0, 0.0)
    if t >= t_off:
        return (base, 0.0, 0.0, 0.0)
    if shape == 3:
        return (base, amplitude, 2.0 * math.pi * c.frequency, t_on)
    if shape == 2 and t >= 0.5 * (t_on + t_off):
        return (base - amplitude, 0.0, 0.0, 0.0)
    return (base + amplitude, 0.0, 0.0, 0.0)


def piece_value(piece: Piece, t: float) -> tuple[float, float, float]:
    """(u, u_dot, u_ddot) of a piece at t [rad, rad/s, rad/s^2], exact."""
    level, amp, w, t_ref = piece
    if amp == 0.0:
        return level, 0.0, 0.0
    sn, cs = math.sin(w * (t - t_ref)), math.cos(w * (t - t_ref))
    return level + amp * sn, amp * w * cs, -amp * w * w * sn


def raw_reference(c: ChannelParams, t: float) -> tuple[float, float, float]:
    """Raw shape (no prefilter) and its derivatives at t [s]: (r, r_dot, r_ddot) [rad, rad/s, rad/s^2]."""
    return piece_value(piece_at(c, t), t)
