"""core/kinematics.py: eq. 1 integrated exactly, eq. 3 and its inverse, eq. 10 and its inverse."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from crawler_sm_adrc.core.kinematics import (body_twist, channel_commands, track_commands,
                                             track_speeds_of_twist, unicycle_one, unicycle_step)

finite = st.floats(-30.0, 30.0, allow_nan=False)
speed = st.floats(-2.0, 2.0, allow_nan=False)
rate = st.floats(-3.0, 3.0, allow_nan=False)


@given(finite, finite)
def test_eq10_mix_and_unmix_are_inverse(u_v, u_w):
    u_l, u_r = track_commands(u_v, u_w)
    assert (u_l, u_r) == (u_v - u_w, u_v + u_w)
    back = channel_commands(u_l, u_r)
    assert back == (pytest.approx(u_v, abs=1e-12), pytest.approx(u_w, abs=1e-12))


@given(speed, rate, st.floats(0.3, 1.0))
def test_body_twist_inverts_the_track_speeds_of_a_twist(v, omega, b):
    v_l, v_r = track_speeds_of_twist(v, omega, b)
    assert v_r - v_l == pytest.approx(b * omega, abs=1e-12)        # the gauge turns the body
    assert body_twist(v_l, v_r, b) == (pytest.approx(v, abs=1e-12), pytest.approx(omega, abs=1e-12))


@given(speed, rate, st.floats(0.001, 0.5), st.floats(-math.pi, math.pi))
def test_two_half_steps_are_one_step_on_the_arc(v, omega, h, theta):
    once = unicycle_one(0.0, 0.0, theta, v, omega, h)
    half = unicycle_one(0.0, 0.0, theta, v, omega, 0.5 * h)
    twice = unicycle_one(*half, v, omega, 0.5 * h)
    assert twice == pytest.approx(once, abs=1e-12)


def test_a_quarter_turn_ends_on_the_circle():
    r, omega = 2.0, 0.5
    x, y, th = unicycle_one(0.0, 0.0, 0.0, r * omega, omega, math.pi / 2 / omega)
    assert (x, y, th) == (pytest.approx(r), pytest.approx(r), pytest.approx(math.pi / 2))


def test_the_swarm_form_equals_the_one_robot_form():
    rng = np.random.default_rng(3)
    v, omega, theta = rng.normal(0, 1, 50), rng.normal(0, 2, 50), rng.uniform(-3, 3, 50)
    omega[:5] = 0.0                                   # the straight-line limit too
    xs, ys, ths = unicycle_step(np.zeros(50), np.zeros(50), theta, v, omega, 0.05)
    for k in range(50):
        assert (xs[k], ys[k], ths[k]) == pytest.approx(unicycle_one(0.0, 0.0, theta[k], v[k],
                                                                    omega[k], 0.05), abs=1e-12)
