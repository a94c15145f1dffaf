"""core/sliding_mode.py: eq. 35 removes the disturbance estimate, the sliding surface's
integrand, and the reaching law that drives the surface to zero."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from crawler_sm_adrc.core.sliding_mode import (control, nlsef, nlsef_first_order, sfal,
                                               sliding_rate)
from crawler_sm_adrc.core.xp import SCALAR

values = st.floats(-50.0, 50.0)


@given(u0=values, z3=values, b0=st.floats(0.5, 50.0))
def test_eq_35_leaves_u0_once_the_disturbance_estimate_is_added_back(u0, z3, b0):
    assert b0 * control(u0, z3, b0) + z3 == pytest.approx(u0, rel=1e-12, abs=1e-12)


@given(e=st.floats(-10.0, 10.0), c_s=st.floats(0.01, 5.0), gamma=st.floats(0.05, 0.95))
def test_the_sliding_integrand_is_odd_with_magnitude_c_s_e_to_gamma(e, c_s, gamma):
    r = sliding_rate(SCALAR, e, c_s, gamma)
    assert sliding_rate(SCALAR, -e, c_s, gamma) == -r
    assert abs(r) == pytest.approx(c_s * abs(e) ** gamma, rel=1e-12)
    assert math.copysign(1.0, r) == math.copysign(1.0, e) or e == 0.0


def test_the_first_order_form_is_eq_34_with_the_equivalent_control_for_the_k3_term():
    """With no rate error the k3 term of eq. 34 is zero; the first-order form replaces it by
    dy_d/dt - rate (eq. 25-27), nothing else."""
    S, e1, ydot_ref, rate = 0.3, -0.2, 0.7, 0.1
    g = dict(k1=120.0, k2=80.0, a3=0.75, a4=1.25, delta=0.1, eps0=1.0)
    full = nlsef(SCALAR, S, e1, 0.0, g["k1"], g["k2"], 50.0, g["a3"], g["a4"], 1.5, g["delta"],
                 g["eps0"])
    first = nlsef_first_order(SCALAR, S, e1, ydot_ref, rate, g["k1"], g["k2"], g["a3"], g["a4"],
                              g["delta"], g["eps0"])
    assert first - (ydot_ref - rate) == pytest.approx(full, rel=1e-12)


@pytest.mark.parametrize("S0", [2.0, 0.05, -1.0])
def test_the_reaching_law_drives_the_surface_to_zero_without_crossing_it(S0):
    """dS/dt = -k1 sfal(S, a3) (eq. 34 on a converged observer, e1' = 0): |S| falls every step
    and S keeps its sign, from outside and inside the linear region."""
    k1, a3, delta, eps0, h = 120.0, 0.75, 0.1, 1.0, 1e-4
    S = S0
    for _ in range(20000):                   # 2 s
        nxt = S - h * k1 * sfal(SCALAR, S, a3, delta, eps0)
        assert abs(nxt) < abs(S) and math.copysign(1.0, nxt) == math.copysign(1.0, S0)
        S = nxt
    assert abs(S) < 1e-6 * max(1.0, abs(S0))
