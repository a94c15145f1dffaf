"""Review: guidance_node must ignore (and count) an odom whose yaw comes out non-finite, e.g. a
finite but overflowing quaternion: otherwise the watchdog is fed, the pose holds theta = NaN and
guidance/tracking_error carries NaN while the node believes odom is fine."""

import types

from nav_msgs.msg import Odometry

from crawler_sm_adrc.nodes.guidance_node import GuidanceNode


def _fake_node():
    fed, rejected = [], []
    return types.SimpleNamespace(
        p=types.SimpleNamespace(path_frame="odom"), _pose=None, _child_frame="",
        rejects=types.SimpleNamespace(reject=lambda topic, reason: rejected.append(topic)),
        odom_watch=types.SimpleNamespace(feed=lambda: fed.append(1)), fed=fed, rejected=rejected)


def test_an_overflowing_quaternion_is_ignored_and_counted():
    msg = Odometry()
    msg.header.frame_id = "odom"
    q = msg.pose.pose.orientation
    q.x, q.y, q.z, q.w = 1e200, -1e200, 1e200, 1e200   # finite; the yaw formula gives inf - inf
    node = _fake_node()
    GuidanceNode._on_odom(node, msg)
    assert node.rejected == ["odom"] and node.fed == [] and node._pose is None


def test_a_good_odom_is_taken():
    msg = Odometry()
    msg.header.frame_id = "odom"
    msg.pose.pose.orientation.w = 1.0
    node = _fake_node()
    GuidanceNode._on_odom(node, msg)
    assert node.rejected == [] and node.fed == [1] and node._pose == (0.0, 0.0, 0.0, 0.0)


def test_an_unset_or_unnormalised_quaternion_is_ignored_and_counted():
    for q_xyzw in ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 3.0, 3.0)):
        msg = Odometry()
        msg.header.frame_id = "odom"
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = q_xyzw
        node = _fake_node()
        GuidanceNode._on_odom(node, msg)
        assert node.rejected == ["odom"] and node.fed == [] and node._pose is None, q_xyzw
