"""The float/array namespace's own helpers: wrap_angle and the mask reductions."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core import xp


@settings(max_examples=500, deadline=None)
@given(angle=st.floats(-50.0, 50.0))
def test_wrap_angle_lands_in_the_half_open_interval_and_keeps_the_direction(angle):
    w = xp.wrap_angle(xp.SCALAR, angle)
    assert -math.pi < w <= math.pi
    assert abs(math.cos(w) - math.cos(angle)) < 1e-12
    assert abs(math.sin(w) - math.sin(angle)) < 1e-12
    k = (angle - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9
    arr = xp.wrap_angle(np, np.array([angle, angle]))
    assert arr.tolist() == [w, w]       # one robot and a swarm: the same numbers


def test_wrap_angle_ends_of_the_interval():
    assert xp.wrap_angle(xp.SCALAR, math.pi) == math.pi
    assert xp.wrap_angle(xp.SCALAR, -math.pi) == math.pi
    assert xp.wrap_angle(xp.SCALAR, 0.0) == 0.0
    assert xp.wrap_angle(xp.SCALAR, 3 * math.pi) == math.pi


def test_mask_reductions_agree_with_numpy():
    for mask in (np.zeros(0, bool), np.ones(5, bool), np.array([True, False]), np.zeros((2, 3), bool)):
        assert xp.all_true(mask) == bool(mask.all())
        assert xp.any_true(mask) == bool(mask.any())
    assert xp.true_like(np, np.zeros(3)).tolist() == [True] * 3 and xp.true_like(xp.SCALAR, 1.0) is True
