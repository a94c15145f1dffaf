"""The SIL's collector (sil/recorder.py) ends a run on the robot's own goal: guidance_node's
"goal reached" on /diagnostics, not the true pose's own latch (a localisation error may stop
the robot short of the true end, and that run is over all the same)."""

from __future__ import annotations

import os
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.sil.config import load_config
from crawler_sm_adrc.sil.recorder import SilCollector

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture
def graph():
    """A collector on the U path and a node that plays the robot to it, in a context of their own."""
    ctx = Context()
    rclpy.init(context=ctx, args=["test_sil_recorder", "--ros-args", "-r", "__ns:=/rec_test"])
    cfg = load_config("u", None, None, 1, None)
    collector = SilCollector(ctx, cfg, simulate.SimConfig(), cfg.guidance)
    robot = Node("robot", context=ctx)
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {"truth": robot.create_publisher(Odometry, I.GROUND_TRUTH, qos),
            "diag": robot.create_publisher(DiagnosticArray, I.DIAGNOSTICS, qos)}
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(collector.node)
    ex.add_node(robot)
    deadline = time.monotonic() + 20.0
    while collector.node.count_publishers(I.GROUND_TRUTH) == 0 or \
            robot.count_subscribers(I.DIAGNOSTICS) == 0:
        assert time.monotonic() < deadline, "the collector did not discover the robot"
        ex.spin_once(timeout_sec=0.05)
    yield collector, pubs, ex, cfg
    ex.shutdown()
    collector.node.destroy_node()
    robot.destroy_node()
    rclpy.shutdown(context=ctx)


def _truth(t, x, y, theta=0.0, v=0.0):
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    m.pose.pose.orientation.z, m.pose.pose.orientation.w = I.quaternion_from_yaw(theta)[2:]
    m.twist.twist.linear.x = v
    return m


def _status(t, name, message):
    m = DiagnosticArray()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(round(t * 1e9)), 1_000_000_000)
    m.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message=message)]
    return m


def _settle(ex, until, seconds=3.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        ex.spin_once(timeout_sec=0.02)


def test_the_run_ends_on_the_robots_goal_report_not_on_the_true_pose(graph):
    collector, pubs, ex, cfg = graph
    x0, y0 = float(cfg.path.x[0]), float(cfg.path.y[0])
    heading = float(cfg.path.alpha[0])
    for k in range(50):                       # at rest on the path, far from its end
        pubs["truth"].publish(_truth(0.01 * k, x0, y0, heading))
    # another robot's guidance and this one's while still tracking do not end it
    pubs["diag"].publish(_status(0.3, "other/guidance_node", I.GOAL_REACHED))
    pubs["diag"].publish(_status(0.4, I.guidance_status_name("/rec_test"), "tracking"))
    _settle(ex, lambda: len(collector.rows["ground_truth"]) == 50)
    _settle(ex, lambda: collector.done_at is not None, seconds=0.5)
    assert len(collector.rows["ground_truth"]) == 50
    assert collector.done_at is None and not collector.finished
    pubs["diag"].publish(_status(0.55, I.guidance_status_name("/rec_test"), I.GOAL_REACHED))
    _settle(ex, lambda: collector.done_at is not None)
    assert collector.done_at == pytest.approx(0.55)
    assert not collector.finished             # ended by the next true pose, at rest
    pubs["truth"].publish(_truth(0.6, x0, y0, heading))
    _settle(ex, lambda: collector.finished)
    assert collector.finished and not collector.diverged
