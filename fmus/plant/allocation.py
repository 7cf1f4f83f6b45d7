"""Control allocation: the commanded total moment U = M_b (eqs. 1-2) -> six surface deflection commands.

The allocator is the plant's flight computer and uses the *nominal* model only (no k_I, k_C, CG offset):

1. subtract the nominal bare-airframe moment at the current state: M_needed = U - M_bare,nom(x);
2. work in angular-acceleration space, a = I_nom^-1 M, so that an infeasible demand is met in the
   least-squares sense of rad/s^2 (roll and yaw errors weigh like pitch errors);
3. five *virtual* controls v = (ie_l, ie_r, oe_l, oe_r, delta_r): the two split drag rudders act as one signed
   control delta_r (> 0 opens the left one, < 0 the right one), so only one side opens at a time;
4. weighted minimum-change solution min ||W (v - v_trim)|| s.t. Q A v = a_needed, with v_trim the trim
   deflections (a zero command at trim reproduces the trim exactly), by the redistributed pseudo-inverse:
   surfaces that violate their bounds are fixed at the bound and the rest re-solved (at most 5 passes). The
   pseudo-inverses of all 31 free subsets are precomputed, so a call is a few 5x3 products in plain floats.

Bounds are the deflection limits; with ``allocation_rate_aware`` also |v - v_now| <= rate_max max(tau, h): a
first-order actuator commanded within that band moves at no more than its rate limit, so demand a lagging
surface cannot deliver now is redistributed to the others instead of being lost. The drag rudders' drag (and
the side-switching transient) is not modelled by the allocator.
"""

from __future__ import annotations

from typing import NamedTuple

from .aero import AeroConstants, bare_moment_coefficients, effectiveness_matrix
from .dynamics import air_data

N_VIRTUAL = 5
_RCOND = 1e-6  # relative singular-value cut for the subset pseudo-inverses (rank-deficient subsets)


class AllocatorTables(NamedTuple):
    """Precomputed allocator data (``make_allocator``)."""

    aero: AeroConstants  # nominal aerodynamic constants
    inertia_inv: tuple[tuple[float, float, float], ...]  # nominal I^-1 [1/(kg m^2)]
    A: tuple[tuple[float, ...], ...]  # (3, 5): angular acceleration per Pa of Q and rad of v
    pinv: tuple  # 32 entries indexed by the bitmask of free controls: (5, 3) tuples (None for mask 0)
    v_trim: tuple[float, ...]  # (5,) preferred (trim) virtual deflections [rad]
    A_v_trim: tuple[float, float, float]  # A @ v_trim
    delta_max: tuple[float, ...]  # (5,) [rad]
    rate_max: tuple[float, ...]  # (5,) [rad/s]
    tau: float  # s
    rate_aware: bool
    aero_on: bool


def make_allocator(p, aero_nominal: AeroConstants, inertia_inv, delta_trim) -> AllocatorTables:
    """Build the allocator for parameters ``p`` around the trim deflections ``delta_trim`` (6 floats, rad).

    A = I_nom^-1 diag(S b, S c_A, S b) C, with C = ``aero.effectiveness_matrix`` (3, 5); B_eff = Q A.
    """
    import numpy as np

    C = effectiveness_matrix(aero_nominal)
    scale = np.diag([p.S * p.b, p.S * p.c_A, p.S * p.b])
    A = np.array(inertia_inv) @ scale @ C
    w = np.array([p.w_ie, p.w_ie, p.w_oe, p.w_oe, p.w_dr])
    pinv = [None]
    for mask in range(1, 2**N_VIRTUAL):
        free = [i for i in range(N_VIRTUAL) if mask >> i & 1]
        P = np.zeros((N_VIRTUAL, 3))
        # min ||W dv|| s.t. A dv = e  <=>  y = W dv = pinv(A W^-1) e  (least squares + min norm if singular)
        P[free] = np.linalg.pinv(A[:, free] / w[free], rcond=_RCOND) / w[free, None]
        pinv.append(tuple(tuple(float(c) for c in row) for row in P))
    d = delta_trim
    v_trim = (d[0], d[1], d[2], d[3], abs(d[4]) - abs(d[5]))
    return AllocatorTables(
        aero=aero_nominal,
        inertia_inv=inertia_inv,
        A=tuple(tuple(float(c) for c in row) for row in A),
        pinv=tuple(pinv),
        v_trim=tuple(float(c) for c in v_trim),
        A_v_trim=tuple(float(c) for c in A @ np.array(v_trim)),
        delta_max=(p.delta_max_ie, p.delta_max_ie, p.delta_max_oe, p.delta_max_oe, p.delta_max_dr),
        rate_max=(p.rate_max_ie, p.rate_max_ie, p.rate_max_oe, p.rate_max_oe, p.rate_max_dr),
        tau=p.tau_act,
        rate_aware=bool(p.allocation_rate_aware),
        aero_on=bool(p.aero_on),
    )


def virtual_from_surfaces(d) -> tuple[float, ...]:
    """Six deflections -> five virtual controls (ie_l, ie_r, oe_l, oe_r, delta_r = |d_drl| - |d_drr|)."""
    return d[0], d[1], d[2], d[3], abs(d[4]) - abs(d[5])


def surfaces_from_virtual(v) -> tuple[float, ...]:
    """Five virtual controls -> six deflection commands; delta_r opens exactly one drag rudder."""
    dr = v[4]
    return v[0], v[1], v[2], v[3], (dr if dr > 0.0 else 0.0), (-dr if dr < 0.0 else 0.0)


def allocation_bounds(d_now, tab: AllocatorTables, h: float) -> tuple[list[float], list[float]]:
    """Lower and upper bounds (5 each, rad) of the virtual controls: limits, and rate band if rate-aware."""
    lo = [-lim for lim in tab.delta_max]
    hi = list(tab.delta_max)
    if tab.rate_aware:
        t = tab.tau if tab.tau > h else h
        for i, cur in enumerate(virtual_from_surfaces(d_now)):
            band = tab.rate_max[i] * t
            if cur - band > lo[i]:
                lo[i] = cur - band
            if cur + band < hi[i]:
                hi[i] = cur + band
    return lo, hi


def allocate_moments(moment_cmd, x, d_now, tab: AllocatorTables, h: float) -> tuple[float, ...]:
    """Surface commands that realise the commanded total moment in the nominal model.

    Parameters
    ----------
    moment_cmd : sequence of 3 floats
        Commanded total moment (L, M, N) about the body-axes origin [N.m] (the paper's U).
    x : sequence of 12 floats
        Current state (``dynamics.STATE_NAMES``).
    d_now : sequence of 6 floats
        Measured surface positions [rad] (for the rate band).
    h : float
        Substep [s].

    Returns
    -------
    tuple of 6 floats
        Deflection commands [rad], order ``aero.SURFACES``, within the deflection limits. Where no bound is
        active, the nominal moment at these deflections equals ``moment_cmd`` exactly (up to rounding).
    """
    if not tab.aero_on:
        return surfaces_from_virtual(tab.v_trim)
    a = tab.aero
    V, alpha, beta, Q = air_data(x)
    half = 0.5 / V
    bare = bare_moment_coefficients(alpha, beta, x[3] * a.b * half, x[4] * a.c_A * half, x[5] * a.b * half, a)
    QS = Q * a.S
    m1 = moment_cmd[0] - QS * a.b * bare[0]
    m2 = moment_cmd[1] - QS * a.c_A * bare[1]
    m3 = moment_cmd[2] - QS * a.b * bare[2]
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = tab.inertia_inv
    t1, t2, t3 = tab.A_v_trim
    # e = a_needed / Q - A v_trim: what the changes from trim must deliver (per Pa)
    e1 = (j11 * m1 + j12 * m2 + j13 * m3) / Q - t1
    e2 = (j21 * m1 + j22 * m2 + j23 * m3) / Q - t2
    e3 = (j31 * m1 + j32 * m2 + j33 * m3) / Q - t3
    lo, hi = allocation_bounds(d_now, tab, h)
    return surfaces_from_virtual(_redistribute(e1, e2, e3, lo, hi, tab))


def _redistribute(e1, e2, e3, lo, hi, tab: AllocatorTables) -> list[float]:
    """Redistributed weighted pseudo-inverse: fix violators at their bound, re-solve with the rest."""
    A1, A2, A3 = tab.A
    vt = tab.v_trim
    v = list(vt)
    mask = 2**N_VIRTUAL - 1
    for _ in range(N_VIRTUAL):
        P = tab.pinv[mask]
        violated = False
        for i in range(N_VIRTUAL):
            if mask >> i & 1:
                row = P[i]
                v[i] = vt[i] + row[0] * e1 + row[1] * e2 + row[2] * e3
        for i in range(N_VIRTUAL):
            if mask >> i & 1 and not lo[i] <= v[i] <= hi[i]:
                v[i] = lo[i] if v[i] < lo[i] else hi[i]
                dv = v[i] - vt[i]
                e1 -= A1[i] * dv
                e2 -= A2[i] * dv
                e3 -= A3[i] * dv
                mask &= ~(1 << i)
                violated = True
        if not violated or mask == 0:
            break
    # the last pass may leave a free control outside its bound only if passes ran out: clip for safety
    return [lo[i] if v[i] < lo[i] else (hi[i] if v[i] > hi[i] else v[i]) for i in range(N_VIRTUAL)]
