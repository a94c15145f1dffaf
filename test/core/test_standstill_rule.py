"""The controller's standstill rule (core/standstill.py), without ROS."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from crawler_sm_adrc.core.standstill import Standstill, standstill

AT_REST = dict(speed=0.02, yaw_rate=0.05)


def run(mode, rows):
    held, out = False, []
    for v, omega, v_d, omega_d in rows:
        r = standstill(held, v, omega, v_d, omega_d, mode, **AT_REST)
        held = r.held
        out.append(r)
    return out


def test_zero_cmd_brakes_then_holds_at_rest_until_a_non_zero_cmd():
    rows = [(0.5, 0.1, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0), (0.01, 0.02, 0.0, 0.0),
            (0.03, -0.06, 0.0, 0.0), (0.0, 0.0, 0.2, 0.0), (0.0, 0.0, 0.0, 0.0)]
    assert run("zero", rows) == [Standstill(False, None), Standstill(False, None),
                                 Standstill(True, "entered"), Standstill(True, None),
                                 Standstill(False, "cmd_vel non-zero"),
                                 Standstill(True, "entered")]


def test_hold_never_holds_and_switching_to_hold_leaves_it():
    assert all(not r.held for r in run("hold", [(0.0, 0.0, 0.0, 0.0)] * 5))
    assert standstill(True, 0.0, 0.0, 0.0, 0.0, "hold", **AT_REST) == \
        Standstill(False, "standstill is 'hold'")


@given(v=st.floats(-0.0199, 0.0199), omega=st.floats(-0.0499, 0.0499),
       noise=st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), max_size=20))
def test_once_held_odometry_noise_cannot_leave_it(v, omega, noise):
    held = standstill(False, v, omega, 0.0, 0.0, "zero", **AT_REST)
    assert held == Standstill(True, "entered")
    for nv, nw in noise:
        assert standstill(True, nv, nw, 0.0, 0.0, "zero", **AT_REST) == Standstill(True, None)


@given(v_d=st.floats(-1, 1), omega_d=st.floats(-1, 1))
def test_a_non_zero_command_never_enters(v_d, omega_d):
    if v_d == 0.0 and omega_d == 0.0:
        return
    assert not standstill(False, 0.0, 0.0, v_d, omega_d, "zero", **AT_REST).held


def test_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="standstill mode"):
        standstill(False, 0.0, 0.0, 0.0, 0.0, "brake", **AT_REST)
