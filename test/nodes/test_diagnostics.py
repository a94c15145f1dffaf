"""nodes/diagnostics.py: diagnostics status, watchdog on the node clock, finite checks, reject counter."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rclpy.clock import ClockType, ROSClock
from rclpy.time import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from crawler_sm_adrc.nodes.diagnostics import Diagnostics, Watchdog, finite
from test_parameters import DemoNode


def test_diagnostics_publish_on_change_with_values(harness):
    node = harness.add(DemoNode(context=harness.context))
    got = harness.collect(DiagnosticArray, "/diagnostics", 10)
    node.diagnostics.values_fn = lambda: {"ignored": 3}
    harness.spin_for(0.3)
    got.clear()
    published = []
    node.diagnostics.publish = lambda: published.append(node.diagnostics.status())
    node.diagnostics.update(Diagnostics.WARN, "odom stale", {"odom_age": 0.25})
    assert [s.message for s in published] == ["odom stale"]   # at once, in update(): no 1 Hz tick
    del node.diagnostics.publish
    node.diagnostics.publish()
    assert harness.spin_until(lambda: any(s.message == "odom stale" for a in got for s in a.status), 2.0)
    status = [s for a in got for s in a.status if s.message == "odom stale"][0]
    assert status.level == DiagnosticStatus.WARN and status.name == "demo"
    assert {kv.key: kv.value for kv in status.values} == {"odom_age": "0.25", "ignored": "3"}


def _ros_clock(t: float) -> ROSClock:
    clock = ROSClock()
    clock._set_ros_time_is_active(True)
    clock.set_ros_time_override(Time(nanoseconds=int(t * 1e9), clock_type=ClockType.ROS_TIME))
    return clock


def test_watchdog_follows_the_node_clock():
    clock = _ros_clock(100.0)
    w = Watchdog(clock, 0.2)
    assert w.stale() and w.age() == math.inf
    w.feed()
    clock.set_ros_time_override(Time(seconds=100.15, clock_type=ClockType.ROS_TIME))
    assert not w.stale() and w.age() == pytest.approx(0.15)
    clock.set_ros_time_override(Time(seconds=100.25, clock_type=ClockType.ROS_TIME))
    assert w.stale()
    w.feed()
    clock.set_ros_time_override(Time(seconds=50.0, clock_type=ClockType.ROS_TIME))
    assert w.stale()  # time jumped back: not trusted until fed again


floats = st.floats(allow_nan=True, allow_infinity=True)


@given(st.lists(floats, max_size=6), floats)
def test_finite_matches_math_isfinite(values, scalar):
    assert finite(values, scalar) == (all(map(math.isfinite, values)) and math.isfinite(scalar))


def test_reject_counter_counts_per_topic(harness):
    node = harness.add(DemoNode(context=harness.context))
    node.rejects.reject("odom", "NaN")
    node.rejects.reject("odom", "NaN")
    node.rejects.reject("cmd_vel", "inf")
    assert node.rejects.counts == {"odom": 2, "cmd_vel": 1} and node.rejects.total == 3


def test_values_are_plain_strings_and_the_hardware_id_names_the_node(harness):
    node = harness.add(DemoNode(context=harness.context))
    node.diagnostics.update(Diagnostics.OK, "running",
                            {"output_mode": "voltage", "saturated": False, "gains_file": "", "n": 3})
    status = node.diagnostics.status()
    assert {kv.key: kv.value for kv in status.values} == {
        "output_mode": "voltage", "saturated": "false", "gains_file": "", "n": "3"}
    assert status.hardware_id == "/demo"


def _any_node(kind: str, context):
    import uuid
    from rclpy.parameter import Parameter
    from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
    from crawler_sm_adrc.nodes.sim_node import SimNode
    if kind == "can_bridge_node":
        channel = uuid.uuid4().hex
        return CanBridgeNode(context=context, parameter_overrides=[
            Parameter("interface", value="virtual"), Parameter("channel", value=channel)]), channel
    cls = {"controller_node": ControllerNode, "guidance_node": GuidanceNode, "sim_node": SimNode}[kind]
    return cls(context=context), f"/{kind}"


@pytest.mark.parametrize("kind", ["controller_node", "guidance_node", "sim_node", "can_bridge_node"])
def test_every_node_says_stopped_as_its_last_status_with_its_hardware_id(harness, kind):
    from crawler_sm_adrc.nodes.base import shutdown_node
    got = harness.collect(DiagnosticArray, "/diagnostics", 50)
    node, hardware_id = _any_node(kind, harness.context)
    harness.add(node)
    assert harness.spin_until(lambda: harness.node.count_subscribers("/diagnostics") > 0
                              and node.count_subscribers("/diagnostics") > 0)
    harness.spin_for(0.2)
    harness.remove(node)
    shutdown_node(node)
    mine = lambda: [s for a in got for s in a.status if s.name == kind]   # noqa: E731
    assert harness.spin_until(lambda: mine() and mine()[-1].message == "stopped", 3.0), \
        [(s.level, s.message) for s in mine()]
    last = mine()[-1]
    assert last.level == DiagnosticStatus.STALE and last.hardware_id == hardware_id
