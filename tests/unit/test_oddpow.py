"""Real odd-root powers (reference.oddpow) and the finiteness of every power term of the control law."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference.oddpow import odd_pow, signed_pow

from fmus.controller.params import ControllerParams
from fmus.controller.surfaces import channel_law, surface_gains

H, G, M, N = 13, 11, 11, 9  # Table 3
# every power the law uses: h/g, mh/ng, 2 - h/g (odd numerators) and h/g - 1, mh/ng - 1 (even numerators)
EXPONENTS = [(H, G), (M * H, N * G), (2 * G - H, G), (H - G, G), (M * H - N * G, N * G)]
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
odd = st.integers(min_value=0, max_value=20).map(lambda k: 2 * k + 1)


@given(x=finite, num=odd, den=odd)
def test_odd_numerator_keeps_sign_and_is_antisymmetric(x, num, den):
    y = odd_pow(x, num, den)
    assert math.isfinite(y)
    assert odd_pow(-x, num, den) == -y
    assert y == 0.0 or math.copysign(1.0, y) == math.copysign(1.0, x)


@given(x=finite, k=st.integers(min_value=0, max_value=20), den=odd)
def test_even_numerator_is_even_and_non_negative(x, k, den):
    y = odd_pow(x, 2 * k, den)
    assert y >= 0.0
    assert odd_pow(-x, 2 * k, den) == y


@given(x=st.floats(min_value=-100.0, max_value=100.0), dx=st.floats(min_value=-1e-3, max_value=1e-3))
def test_continuity_including_through_zero(x, dx):
    # Hoelder bound of sign(x)|x|^p: |f(x) - f(y)| <= 2^(1-p) |x - y|^p for p <= 1 and
    # <= p max(|x|, |y|)^(p-1) |x - y| for p > 1 (mean value theorem); 1e-12 absorbs rounding of the powers.
    for num, den in EXPONENTS:
        p = num / den
        diff = abs(odd_pow(x + dx, num, den) - odd_pow(x, num, den))
        if p <= 1.0:
            bound = 2.0 ** (1.0 - p) * abs(dx) ** p
        else:
            bound = p * max(abs(x), abs(x + dx)) ** (p - 1.0) * abs(dx)
        assert diff <= bound * (1 + 1e-9) + 1e-12


def test_real_odd_roots_of_negative_numbers():
    assert odd_pow(-8.0, 1, 3) == pytest.approx(-2.0, rel=1e-15)
    assert odd_pow(-8.0, 2, 3) == pytest.approx(4.0, rel=1e-15)
    assert odd_pow(-2.0, H, G) == pytest.approx(-(2.0 ** (H / G)), rel=1e-15)


@given(x=finite)
def test_signed_pow_is_odd_pow_for_odd_ratios(x):
    for num, den in EXPONENTS:
        if num % 2:
            assert signed_pow(x, num / den) == odd_pow(x, num, den)


def test_even_denominator_and_negative_power_are_rejected():
    with pytest.raises(ValueError, match="denominator"):
        odd_pow(1.0, 1, 2)
    with pytest.raises(ValueError, match="numerator"):
        odd_pow(1.0, -1, 3)


def test_derivative_terms_are_finite_at_zero():
    # Q1, Q2, Q3 (exponent h/g - 1, mh/ng - 1 > 0) and e_dot^(2-h/g) vanish at 0: no singular term (Theorem 1)
    for num, den in EXPONENTS:
        assert odd_pow(0.0, num, den) == 0.0
        assert odd_pow(-0.0, num, den) == 0.0
    for law in (0, 1, 2):
        p = ControllerParams(law=law)
        sg = surface_gains(law, p.alpha, p.beta, p.gamma, p.h, p.g, p.m, p.n)
        for sigma in (0.0, 0.8):
            s, acc = channel_law(0.0, 0.0, 20.0, sigma, sg)
            assert s == 0.0 and acc == 0.0


@given(
    e=st.floats(min_value=-1e3, max_value=1e3),
    e_dot=st.floats(min_value=-1e3, max_value=1e3),
    law=st.sampled_from([0, 1, 2]),
    sigma=st.sampled_from([0.0, 0.8]),
)
def test_law_is_finite_everywhere(e, e_dot, law, sigma):
    sg = surface_gains(law, 1.0, 1.0, 1.0, H, G, M, N)
    s, acc = channel_law(e, e_dot, 20.0, sigma, sg)
    assert math.isfinite(s) and math.isfinite(acc)
