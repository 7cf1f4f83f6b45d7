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

import math
from typing import NamedTuple

from . import atmosphere
from .actuators import equivalent_time_constant
from .aero import AeroConstants, effectiveness_matrix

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
        tau=equivalent_time_constant(p),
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
    lim = tab.delta_max
    lo = [-lim[0], -lim[1], -lim[2], -lim[3], -lim[4]]
    hi = list(lim)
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
    # air data and bare-airframe moment inlined (hot path): tests/reference/plant.py's allocate_composed has them
    # as functions (air_data, bare_moment_coefficients), the same operations in the same order
    (S, b, c_A, _, _, _, _, _, _, _, _, Cl_beta, Cl_p, Cl_r, Cm_0, Cm_alpha, Cm_q, Cn_beta, Cn_p, Cn_r,
     _, _, _, _, _, _, _, _, _, _, _, ks) = tab.aero  # fmt: skip
    u, v, w = x[0], x[1], x[2]
    V2 = u * u + v * v + w * w
    V = math.sqrt(V2)
    alpha, beta, Q = math.atan2(w, u), math.asin(v / V), 0.5 * atmosphere.density(x[11]) * V2
    half = 0.5 / V
    p_hat, q_hat, r_hat = x[3] * b * half, x[4] * c_A * half, x[5] * b * half
    QS = Q * S
    m1 = moment_cmd[0] - QS * b * (ks * (Cl_beta * beta + Cl_p * p_hat + Cl_r * r_hat))
    m2 = moment_cmd[1] - QS * c_A * (ks * (Cm_0 + Cm_alpha * alpha + Cm_q * q_hat))
    m3 = moment_cmd[2] - QS * b * (ks * (Cn_beta * beta + Cn_p * p_hat + Cn_r * r_hat))
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = tab.inertia_inv
    t1, t2, t3 = tab.A_v_trim
    # e = a_needed / Q - A v_trim: what the changes from trim must deliver (per Pa)
    e1 = (j11 * m1 + j12 * m2 + j13 * m3) / Q - t1
    e2 = (j21 * m1 + j22 * m2 + j23 * m3) / Q - t2
    e3 = (j31 * m1 + j32 * m2 + j33 * m3) / Q - t3
    lo, hi = allocation_bounds(d_now, tab, h)
    return surfaces_from_virtual(_redistribute(e1, e2, e3, lo, hi, tab))


def _redistribute(e1, e2, e3, lo, hi, tab: AllocatorTables) -> list[float]:
    """Redistributed weighted pseudo-inverse: fix violators at their bound, re-solve with the rest.

    The first pass (all five controls free) is unrolled: when it violates no bound, which is most steps, its
    result is the answer (the same operations as :func:`redistribute_passes`, which handles the rest).
    """
    (r0, r1, r2, r3, r4), (t0, t1, t2, t3, t4) = tab.pinv[_ALL_FREE], tab.v_trim
    v0 = t0 + r0[0] * e1 + r0[1] * e2 + r0[2] * e3
    v1 = t1 + r1[0] * e1 + r1[1] * e2 + r1[2] * e3
    v2 = t2 + r2[0] * e1 + r2[1] * e2 + r2[2] * e3
    v3 = t3 + r3[0] * e1 + r3[1] * e2 + r3[2] * e3
    v4 = t4 + r4[0] * e1 + r4[1] * e2 + r4[2] * e3
    lo0, lo1, lo2, lo3, lo4 = lo
    hi0, hi1, hi2, hi3, hi4 = hi
    if lo0 <= v0 <= hi0 and lo1 <= v1 <= hi1 and lo2 <= v2 <= hi2 and lo3 <= v3 <= hi3 and lo4 <= v4 <= hi4:
        return [v0, v1, v2, v3, v4]
    return redistribute_passes(e1, e2, e3, lo, hi, tab)


_ALL_FREE = 2**N_VIRTUAL - 1  # bitmask of the free virtual controls: all five


def redistribute_passes(e1, e2, e3, lo, hi, tab: AllocatorTables) -> list[float]:
    """Redistributed weighted pseudo-inverse, step 4 of the module docstring, from the first pass on.

    Each pass solves v = v_trim + P_free e over the free virtual controls, fixes every violator at its
    bound, removes what that fixed control delivers from e and re-solves with the rest (at most
    ``N_VIRTUAL`` = 5 passes). ``allocate_moments`` calls it through ``_redistribute`` when the unrolled first
    pass violates a bound.

    Parameters
    ----------
    e1, e2, e3 : float
        Angular acceleration the changes from trim must deliver, per Pa of dynamic pressure
        (a_needed / Q - A v_trim) [rad/s^2/Pa].
    lo, hi : sequence of 5 floats
        Lower and upper bounds of the virtual controls [rad] (``allocation_bounds``).
    tab : AllocatorTables
        The allocator (``make_allocator``): pseudo-inverses per free subset, A, v_trim.

    Returns
    -------
    list of 5 floats
        Virtual controls (ie_l, ie_r, oe_l, oe_r, delta_r) [rad], each within [lo, hi].
    """
    A1, A2, A3 = tab.A
    vt = tab.v_trim
    v = list(vt)
    mask = _ALL_FREE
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
