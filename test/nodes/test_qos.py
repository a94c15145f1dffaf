"""nodes/qos: each profile matches the peers its topic has (our nodes, rviz, ros2 bag, a
sensor-data driver), and a late subscriber gets the latched path."""

from nav_msgs.msg import Path
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSCompatibility, QoSProfile, ReliabilityPolicy,
                       qos_check_compatible, qos_profile_sensor_data, qos_profile_system_default)

from crawler_sm_adrc.nodes.qos import (COMMAND_QOS, MONITOR_QOS, ODOM_SUB_QOS, PATH_QOS,
                                       STATE_PUB_QOS)

RELIABLE_SUB = QoSProfile(depth=10)                 # rviz's and ros2 bag's default subscription


def matches(publisher: QoSProfile, subscription: QoSProfile) -> bool:
    compatibility, _ = qos_check_compatible(publisher, subscription)
    return compatibility != QoSCompatibility.ERROR


def test_odom_subscribers_take_reliable_and_sensor_data_publishers():
    assert matches(STATE_PUB_QOS, ODOM_SUB_QOS)
    assert matches(qos_profile_sensor_data, ODOM_SUB_QOS)        # a best-effort localiser
    assert ODOM_SUB_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    # a reliable subscription would refuse that localiser: why odom is subscribed best effort
    assert not matches(qos_profile_sensor_data, RELIABLE_SUB)


def test_state_publishers_serve_every_kind_of_subscriber():
    for subscription in (RELIABLE_SUB, qos_profile_sensor_data, qos_profile_system_default,
                         ODOM_SUB_QOS):
        assert matches(STATE_PUB_QOS, subscription), subscription


def test_commands_and_monitors_are_reliable_commands_keep_only_the_newest():
    assert (COMMAND_QOS.history, COMMAND_QOS.depth) == (HistoryPolicy.KEEP_LAST, 1)
    assert COMMAND_QOS.durability == DurabilityPolicy.VOLATILE     # no stale command on connect
    for profile in (COMMAND_QOS, MONITOR_QOS):
        assert profile.reliability == ReliabilityPolicy.RELIABLE
        assert matches(profile, profile) and matches(profile, RELIABLE_SUB)
    assert MONITOR_QOS.depth > 1                                    # a recorder sees every sample


def test_the_path_is_latched_and_needs_a_latched_publisher():
    assert (PATH_QOS.durability, PATH_QOS.depth) == (DurabilityPolicy.TRANSIENT_LOCAL, 1)
    assert matches(PATH_QOS, PATH_QOS) and matches(PATH_QOS, RELIABLE_SUB)
    # a volatile publisher cannot serve a latched subscription: both ends use PATH_QOS
    assert not matches(STATE_PUB_QOS, PATH_QOS)


def test_a_subscriber_started_after_the_planner_still_gets_the_last_path(harness):
    pub = harness.node.create_publisher(Path, "path", PATH_QOS)
    for frame in ("old", "map"):
        msg = Path()
        msg.header.frame_id = frame
        pub.publish(msg)
    late = harness.collect(Path, "path", PATH_QOS)
    assert harness.spin_until(lambda: len(late) >= 1, 5.0)
    harness.spin_for(0.1)
    assert [m.header.frame_id for m in late] == ["map"]              # depth 1: the newest only
