"""Properties of the control and observer cores over random states, references and valid parameter sets.

* Finite outputs: law (15)/(20) (``compute_control``) for any attitude with |theta| < 89 deg, any rates,
  references, disturbance estimate and achieved moment, and any parameter set that ``check_params`` accepts
  (h, g, m, n positive odd, 2 > h/g > 1, m > n, alpha, gamma >= 0, beta > 0, epsilon, sigma >= 0); the ESO's
  RK4 step for any state, measurement and input, with gains that ``check_params`` accepts.
* Continuity where the paper says: with the boundary layer sigma > 0 (Sect. 4) the sliding variable and the
  law are continuous in e and e_dot, also at e = 0, e_dot = 0 and on s = 0 (the fractional powers are Hoelder
  there, not Lipschitz); with sigma = 0 the sgn(s) of the reaching law (14) makes the law jump by
  2 epsilon across s = 0, and the same detector sees that jump. fal is continuous at |e| = delta and at 0.

The continuity detector: f is continuous at x iff |f(x + d) - f(x)| -> 0 as d -> 0. Every term here is
smooth or a power C |d|^a with a >= a_min (a_min = min(1, 2 - h/g, h/g - 1, mh/ng - 1) for the law, 1 for fal),
so from an offset d to d2 = 1e-13 each term's change shrinks by at least (d2/d)^a_min. Terms of opposite sign
may cancel at one offset, so the reference is the largest of change(d) (d2/d)^a_min over d = 1e-4, 1e-5, 1e-6,
and the detector allows 4 times it (plus rounding). A jump J keeps the change at about J for every offset,
and 4 (1e-7)^a_min < 1 for a_min >= 0.1 (h/g is kept in [1.1, 1.9] here), so a jump not hidden by the
Hoelder change at those offsets is seen; the sigma = 0 test shows that it is.

Deterministic in CI (derandomized); ``make fuzz`` sets ``COSIM_FUZZ_EXAMPLES`` for many random examples.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference.fal import fal
from reference.surfaces import sliding_surface

from fmus.controller.law import compute_control, law_constants
from fmus.controller.params import ControllerParams
from fmus.controller.params import check_params as check_controller
from fmus.controller.surfaces import channel_law, surface_gains
from fmus.eso.observer import eso_gains, rk4_channel, substeps
from fmus.eso.params import EsoParams, bandwidth_gains
from fmus.eso.params import check_params as check_eso

_EXAMPLES = int(os.environ.get("COSIM_FUZZ_EXAMPLES", "0"))
DEG = math.pi / 180.0
D_REF, D2 = (1e-4, 1e-5, 1e-6), 1e-13  # offsets of the continuity detector (scaled error units or rad)


def props(n: int):
    return settings(max_examples=_EXAMPLES or n, derandomize=not _EXAMPLES, database=None, deadline=None)


def odd(lo: int, hi: int):
    return st.integers((lo + 1) // 2, (hi - 1) // 2).map(lambda i: 2 * i + 1)


@st.composite
def exponents(draw, hg_range=(1.0, 2.0)):
    """(h, g, m, n): positive odd, hg_range[0] <= h/g <= hg_range[1] inside (1, 2), m > n."""
    g = draw(odd(3, 41))
    lo, hi = hg_range
    # h = g + 2b: h/g = 1 + 2b/g; strict 1 < h/g < 2 means 1 <= b <= (g-1)/2
    b_lo = max(1, math.ceil((lo - 1.0) * g / 2.0))
    b_hi = min((g - 1) // 2, math.floor((hi - 1.0) * g / 2.0))
    b = draw(st.integers(b_lo, max(b_lo, b_hi)))
    n = draw(odd(1, 21))
    m = n + 2 * draw(st.integers(1, 10))
    return g + 2 * b, g, m, n


@st.composite
def controller_params(draw, sigma_min: float = 0.0, hg_range=(1.0, 2.0)) -> ControllerParams:
    h, g, m, n = draw(exponents(hg_range))
    Ix, Iy, Iz = (draw(st.floats(0.5, 2.0)) * I for I in (2007535.0, 2183303.0, 1128960.0))
    p = ControllerParams(
        law=draw(st.sampled_from([0, 1, 2])),
        use_eso=draw(st.booleans()),
        eso_input_measured=draw(st.booleans()),
        error_scale=draw(st.one_of(st.sampled_from([1.0, 180.0 / math.pi]), st.floats(0.1, 100.0))),
        alpha=draw(st.floats(0.0, 10.0)),
        beta=draw(st.floats(0.01, 100.0)),
        gamma=draw(st.floats(0.0, 10.0)),
        h=h,
        g=g,
        m=m,
        n=n,
        epsilon_phi=draw(st.floats(0.0, 100.0)),
        epsilon_theta=draw(st.floats(0.0, 100.0)),
        epsilon_psi=draw(st.floats(0.0, 100.0)),
        sigma=draw(st.floats(sigma_min, 5.0)),
        Ix=Ix,
        Iy=Iy,
        Iz=Iz,
        Ixz=draw(st.floats(-0.5, 0.5)) * math.sqrt(Ix * Iz),
    )
    assert check_controller(p) == [], check_controller(p)  # the strategy stays inside the valid set
    return p


def vec(lo: float, hi: float):
    return st.tuples(*[st.floats(lo, hi)] * 3)


attitudes = st.tuples(st.floats(-math.pi, math.pi), st.floats(-89.0 * DEG, 89.0 * DEG), st.floats(-math.pi, math.pi))
references = st.tuples(st.floats(-math.pi, math.pi), st.floats(-89.0 * DEG, 89.0 * DEG), st.floats(-math.pi, math.pi))


def _step_channel(z, y, a, h, g):
    """One observer channel over a communication step h, with the FMU's integrator (as ``step_observer``)."""
    n = substeps(h, g.max_substep)
    return rk4_channel(z, y, a, n, h / n, g)


def _finite(*vectors) -> bool:
    return all(math.isfinite(x) for v in vectors for x in v)


# -------------------------------------------------------------------------------------- controller


@props(300)
@given(
    p=controller_params(),
    X=attitudes,
    X_dot=vec(-5.0, 5.0),
    omega=vec(-5.0, 5.0),
    r=references,
    r_dot=vec(-5.0, 5.0),
    r_ddot=vec(-20.0, 20.0),
    D_hat=vec(-50.0, 50.0),
    U_ach=vec(-1e7, 1e7),
)
def test_the_law_is_finite_for_valid_parameters_and_attitudes(p, X, X_dot, omega, r, r_dot, r_ddot, D_hat, U_ach):
    out = compute_control(X, X_dot, omega, r, r_dot, r_ddot, D_hat, U_ach, law_constants(p))
    assert _finite(out.U_cmd, out.a, out.s, out.e), out
    assert all(-math.pi <= e < math.pi for e in out.e)


def _change(f, x: float, d: float) -> float:
    """max |f(x +- d) - f(x)|."""
    y = f(x)
    return max(abs(f(x + d) - y), abs(f(x - d) - y))


def _continuous_at(f, x: float, scale: float, a_min: float) -> bool:
    """The detector of the module docstring; ``scale`` bounds |f| near x (for the rounding allowance)."""
    reference = max(_change(f, x, d) * (D2 / d) ** a_min for d in D_REF)
    return _change(f, x, D2) <= 4.0 * reference + 1e-10 * (1.0 + scale)


def _a_min(sg) -> float:
    """Smallest Hoelder exponent of the surface and law terms: e_dot^(2-h/g), |e|^(h/g-1), |e|^(mh/ng-1)."""
    return min(1.0, sg.p_rate, sg.p - 1.0, sg.q - 1.0)


def _surface_point(kind: str, e: float, e_dot: float, sg) -> tuple[float, float]:
    """A point of the given kind: random, e = 0, e_dot = 0, both 0, or on s = 0 (e_dot solved for)."""
    if kind == "e=0":
        return 0.0, e_dot
    if kind == "e_dot=0":
        return e, 0.0
    if kind == "origin":
        return 0.0, 0.0
    if kind == "s=0":  # s = S(e) + (1/beta) e_dot^(h/g) = 0
        S = sliding_surface(e, 0.0, sg)
        return e, -math.copysign((abs(S) / sg.inv_beta) ** (1.0 / sg.p), S)
    return e, e_dot


POINTS = st.sampled_from(["random", "e=0", "e_dot=0", "origin", "s=0"])


@props(300)
@given(
    p=controller_params(sigma_min=0.05, hg_range=(1.1, 1.9)),
    kind=POINTS,
    e=st.floats(-50.0, 50.0),
    e_dot=st.floats(-50.0, 50.0),
    wrt=st.sampled_from(["e", "e_dot"]),
)
def test_surface_and_law_are_continuous_in_e_and_e_dot_with_a_boundary_layer(p, kind, e, e_dot, wrt):
    sg = surface_gains(p.law, p.alpha, p.beta, p.gamma, p.h, p.g, p.m, p.n)
    e0, ed0 = _surface_point(kind, e, e_dot, sg)
    eps = p.epsilon_theta

    def along(fn):
        return (lambda x: fn(x, ed0)) if wrt == "e" else (lambda x: fn(e0, x))

    def law(a, b):
        return channel_law(a, b, eps, p.sigma, sg)[1]

    def surface(a, b):
        return sliding_surface(a, b, sg)

    x0 = e0 if wrt == "e" else ed0
    scale = abs(law(e0, ed0)) + abs(surface(e0, ed0)) + eps
    assert math.isfinite(scale)
    assert _continuous_at(along(surface), x0, scale, _a_min(sg)), (kind, wrt, e0, ed0)
    assert _continuous_at(along(law), x0, scale, _a_min(sg)), (kind, wrt, e0, ed0)


@props(100)
@given(
    law=st.sampled_from([0, 1, 2]),
    gains=st.tuples(st.floats(0.0, 10.0), st.floats(0.1, 10.0), st.floats(0.0, 10.0)),
    eps=st.floats(1.0, 100.0),
    wrt=st.sampled_from(["e", "e_dot"]),
)
def test_without_a_boundary_layer_the_law_jumps_by_2_epsilon_across_s_0(law, gains, eps, wrt):
    """sigma = 0: sgn(s) of eq. (14); the detector that passes above must fail here (it is not vacuous).

    Table 3's exponents (h/g = 13/11, m/n = 11/9) with random alpha, beta, gamma and epsilon.
    """
    p = ControllerParams(law=law, alpha=gains[0], beta=gains[1], gamma=gains[2], sigma=0.0)
    sg = surface_gains(p.law, p.alpha, p.beta, p.gamma, p.h, p.g, p.m, p.n)

    def channel(x):
        return channel_law(x, 0.0, eps, 0.0, sg)[1] if wrt == "e" else channel_law(0.0, x, eps, 0.0, sg)[1]

    assert not _continuous_at(channel, 0.0, eps, _a_min(sg))
    # across s = 0 at the origin: -eps sgn(s), plus (along e_dot) the term -k_lin e_dot^(2-h/g) at +-1e-13
    rest = sg.k_lin * D2**sg.p_rate if wrt == "e_dot" else 0.0
    assert channel(D2) - channel(-D2) == pytest.approx(-2.0 * (eps + rest), rel=1e-12)


@props(150)
@given(
    p=controller_params(sigma_min=0.05, hg_range=(1.1, 1.9)),
    X=st.tuples(st.floats(-1.5, 1.5), st.floats(-80.0 * DEG, 80.0 * DEG), st.floats(-1.5, 1.5)),
    X_dot=vec(-3.0, 3.0),
    omega=vec(-3.0, 3.0),
    r=st.tuples(st.floats(-1.5, 1.5), st.floats(-80.0 * DEG, 80.0 * DEG), st.floats(-1.5, 1.5)),
    i=st.integers(0, 5),
)
def test_the_moment_is_continuous_in_the_attitude_and_its_rates(p, X, X_dot, omega, r, i):
    """Away from theta = +-90 deg and from the +-pi wrap of the error (|X - r| <= 3 rad < pi here)."""
    c = law_constants(p)
    a_min = _a_min(c.sg)
    zero = (0.0, 0.0, 0.0)
    D_hat, U_ach = (0.1, -0.2, 0.3), (1e4, -2e4, 3e4)

    def moment(x: float, j: int) -> float:
        Xs, Xd = list(X), list(X_dot)
        (Xs if i < 3 else Xd)[i % 3] = x
        return compute_control(tuple(Xs), tuple(Xd), omega, r, zero, zero, D_hat, U_ach, c).U_cmd[j]

    x0 = (X if i < 3 else X_dot)[i % 3]
    for j in range(3):
        scale = abs(moment(x0, j)) + 1e3
        assert _continuous_at(lambda x, j=j: moment(x, j), x0, scale, a_min), (i, j)


# ------------------------------------------------------------------------------------------ observer


@st.composite
def eso_params(draw) -> EsoParams:
    """Gains ``check_params`` accepts (which includes Han's ordering 1 >= alpha2 >= alpha3, see the test below)."""
    omega0 = draw(st.floats(1.0, 200.0))
    alpha2, alpha3 = draw(st.floats(0.05, 1.0)), draw(st.floats(0.05, 1.0))
    alpha2, alpha3 = max(alpha2, alpha3), min(alpha2, alpha3)
    delta2, delta3 = draw(st.floats(1e-4, 0.5)), draw(st.floats(1e-4, 0.5))
    b1, b2, b3 = bandwidth_gains(omega0, alpha2, alpha3, delta2, delta3)
    # perturb the gains around the bandwidth tuning, staying Hurwitz in the linear zone (check_params)
    f1, f2, f3 = draw(st.floats(0.5, 2.0)), draw(st.floats(0.5, 2.0)), draw(st.floats(0.1, 1.0))
    p = EsoParams(
        beta1=b1 * f1,
        beta2=b2 * f2,
        beta3=b3 * f3,
        alpha2=alpha2,
        alpha3=alpha3,
        delta2=delta2,
        delta3=delta3,
        max_substep=min(1e-3, 1.0 / omega0),  # RK4 sub-steps resolve the observer's poles
    )
    assert check_eso(p) == [], check_eso(p)
    return p


@props(200)
@given(
    p=eso_params(),
    z=vec(-10.0, 10.0),
    y=st.floats(-math.pi, math.pi),
    a=st.floats(-100.0, 100.0),
    h=st.floats(1e-4, 0.02),
)
def test_an_observer_step_is_finite(p, z, y, a, h):
    assert _finite(_step_channel(z, y, a, h, eso_gains(p)))


@props(60)
@given(p=eso_params(), y=st.floats(-1.0, 1.0), a=st.floats(-10.0, 10.0))
def test_the_observer_stays_bounded_over_many_steps(p, y, a):
    """Constant y and a (i.e. D = -a), from z = 0: 1 s of 1 ms steps stays in a wide box.

    Needs Han's ordering alpha2 >= alpha3, which ``check_params`` therefore requires: with alpha3 > alpha2 a 1 rad
    initial error can diverge. Found by this test: beta = (93, 857.12, 238328), alpha2 = 0.25, alpha3 = 1,
    delta2 = 0.03125, delta3 = 0.5 grows without bound (z1 ~ 1e3 after 1 s, 1e17 after 4.5 s): outside the
    linear zone fal weakens the z2 correction but not the z3 one, so the linear zone's Hurwitz condition
    l1 l2 > l3 no longer holds.
    """
    g = eso_gains(p)
    z = (0.0, 0.0, 0.0)
    for _ in range(1000):
        z = _step_channel(z, y, a, 1e-3, g)
        assert _finite(z) and abs(z[0]) < 1e3 and abs(z[1]) < 1e6 and abs(z[2]) < 1e9, z


@props(200)
@given(
    alpha=st.floats(0.05, 1.0),
    delta=st.floats(1e-4, 0.5),
    where=st.sampled_from(["delta", "-delta", "zero", "random"]),
    e=st.floats(-2.0, 2.0),
)
def test_fal_is_continuous_at_the_edge_of_its_linear_zone_and_at_zero(alpha, delta, where, e):
    x0 = {"delta": delta, "-delta": -delta, "zero": 0.0, "random": e}[where]
    assert _continuous_at(lambda x: fal(x, alpha, delta), x0, 1.0 + abs(x0), 1.0)  # a kink at delta, no power


def test_the_default_parameters_are_inside_the_strategies():
    """The paper's values (Table 3) and the ESO defaults satisfy the same checks the strategies assert."""
    assert check_controller(ControllerParams()) == [] and check_eso(EsoParams()) == []
    assert check_controller(replace(ControllerParams(), sigma=0.0)) == []
