"""canbus/odometry.py: dead reckoning of two track speeds on the arc (eq. 1 and eq. 3 inverted)."""

from __future__ import annotations

import math

import pytest

from crawler_sm_adrc.canbus.odometry import DeadReckoning


def test_a_full_circle_in_small_steps_ends_where_it_started():
    """Tracks at 0.4 and 0.6 m/s on a 0.5 m gauge: omega = 0.4 rad/s on a 1.25 m radius."""
    dr = DeadReckoning(0.5)
    steps = 1000
    h = 2.0 * math.pi / 0.4 / steps
    for _ in range(steps):
        dr.step(0.4, 0.6, h)
    assert (dr.v, dr.omega) == (pytest.approx(0.5), pytest.approx(0.4))
    assert (dr.x, dr.y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    assert -math.pi < dr.theta <= math.pi                        # wrapped


def test_set_speeds_gives_the_twist_without_moving():
    dr = DeadReckoning(0.6)
    dr.set_speeds(-0.3, 0.3)
    assert (dr.x, dr.y, dr.theta) == (0.0, 0.0, 0.0)
    assert (dr.v, dr.omega) == (0.0, pytest.approx(1.0))


@pytest.mark.parametrize("gauge", [0.0, -1.0, float("nan"), "0.5"])
def test_a_bad_gauge_is_refused_by_name(gauge):
    with pytest.raises(ValueError, match="track_gauge must be a positive number"):
        DeadReckoning(gauge)
