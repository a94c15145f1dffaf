"""interfaces.py: the ROS interface's names and conversions, on plain values (no ROS graph)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.canbus import mapping
from crawler_sm_adrc.core import gainfile
from crawler_sm_adrc.tuning import fitness


def _array(labels, data):
    """A Float64MultiArray look-alike (the rosbags messages have the same fields)."""
    return SimpleNamespace(data=list(data), layout=SimpleNamespace(
        dim=[SimpleNamespace(label=lab) for lab in labels]))


def test_one_home_for_labels_and_channels():
    assert I.TRACK_LABELS == ("left", "right") and mapping.SIDES is I.TRACK_LABELS
    assert I.CHANNELS == ("linear", "angular")
    assert gainfile.CHANNELS is I.CHANNELS and fitness.CHANNELS is I.CHANNELS


@given(st.floats(-math.pi + 1e-9, math.pi - 1e-9))
def test_yaw_quaternion_round_trip(yaw):
    x, y, z, w = I.quaternion_from_yaw(yaw)
    assert I.yaw_from_quaternion(SimpleNamespace(x=x, y=y, z=z, w=w)) == pytest.approx(yaw, abs=1e-9)


def test_odom_state_reads_pose_and_body_twist():
    x, y, z, w = I.quaternion_from_yaw(0.5)
    msg = SimpleNamespace(
        pose=SimpleNamespace(pose=SimpleNamespace(position=SimpleNamespace(x=1.0, y=2.0),
                                                  orientation=SimpleNamespace(x=x, y=y, z=z, w=w))),
        twist=SimpleNamespace(twist=SimpleNamespace(linear=SimpleNamespace(x=0.3),
                                                    angular=SimpleNamespace(z=-0.1))))
    assert I.odom_state(msg) == pytest.approx((1.0, 2.0, 0.5, 0.3, -0.1))


def test_labelled_pack_and_unpack():
    labels, data = I.pack_labelled(("left", "right"), (1, -2))
    assert labels == ["left", "right"] and data == [1.0, -2.0]
    assert I.unpack_labelled(labels, data, ("right", "left")) == [-2.0, 1.0]
    assert I.unpack_array(_array(labels, data), ("right", "left")) == [-2.0, 1.0]
    assert I.unpack_array(_array((), (3.0, 4.0)), I.TRACK_LABELS) == [3.0, 4.0]   # by position
    with pytest.raises(ValueError, match="labels"):
        I.pack_labelled(("left",), (1.0, 2.0))
    with pytest.raises(ValueError, match="expected 2 values"):
        I.unpack_array(_array((), (3.0,)), I.TRACK_LABELS)
    with pytest.raises(ValueError, match="expected 2 values"):
        I.unpack_array(_array((), (3.0, 4.0, 5.0)), I.TRACK_LABELS)
    with pytest.raises(ValueError, match="lacks"):
        I.unpack_array(_array(("a", "b"), (1, 2)), I.TRACK_LABELS)
