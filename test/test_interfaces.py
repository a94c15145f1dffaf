"""interfaces.py: the ROS interface's names and conversions, on plain values (no ROS graph)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.canbus import mapping
from crawler_sm_adrc.core import gainfile, resources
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


def test_path_files_by_name_and_by_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert I.resolve_path_file("U") == resources.resolve(I.PATH_FILES["u"])
    assert I.resolve_path_file("v").is_file()
    own = tmp_path / "mine.csv"
    own.write_text("0,0\n1,0\n")
    assert I.resolve_path_file("mine.csv") == own
    assert I.resolve_path_file(I.PATH_FILES["u"]) == resources.resolve(I.PATH_FILES["u"])
    with pytest.raises(ValueError, match="neither 'u', 'v'"):
        I.resolve_path_file("w")


def test_find_file_names_what_is_missing(tmp_path):
    with pytest.raises(ValueError, match="gains file '/no/such.yaml' not found"):
        I.find_file("/no/such.yaml", "gains file")


def test_file_parameters_ignore_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert I.resolve_parameter_file("") is None
    assert I.resolve_parameter_file("config/params.yaml") == resources.share_dir() / "config/params.yaml"
    assert I.resolve_parameter_file(str(tmp_path / "x.yaml")) == tmp_path / "x.yaml"
