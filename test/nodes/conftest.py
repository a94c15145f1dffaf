"""Fixtures for spinning nodes in-process over real DDS (loopback only).

Each test gets its own rclpy Context, so nodes of one test never see another's; the executor is
spun from the test thread (``Harness.spin_until``), which keeps the order of events deterministic.
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # before rclpy loads DDS
# As the Makefile does: the venv is the ament prefix (rclpy's message packages, our share dir).
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from machine_speed import guard  # noqa: E402


class Harness:
    """A context, an executor and a helper node for publishers, subscribers and clients."""

    def __init__(self, context: Context):
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.node = Node("test_harness", context=context)
        self.executor.add_node(self.node)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def remove(self, node: Node) -> None:
        self.executor.remove_node(node)
        self.nodes.remove(node)

    def spin_until(self, predicate, timeout: float = 5.0, step: float = 0.005) -> bool:
        """Spin until ``predicate()``; False after ``timeout`` s of a quiet machine, stretched by
        this machine's slowness just now (a hang guard, never a deadline under test)."""
        end = time.monotonic() + guard(timeout)
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.002)

    def collect(self, msg_type, topic: str, qos) -> list:
        out: list = []
        self.node.create_subscription(msg_type, topic, out.append, qos)
        return out

    def call(self, srv_type, name: str, request, timeout: float = 5.0):
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not available"
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"service {name} did not answer"
        self.node.destroy_client(client)
        return future.result()

    def close(self) -> None:
        for n in list(self.nodes):
            self.executor.remove_node(n)
            n.destroy_node()
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def harness():
    """A fresh context per test, in the session's domain (test/conftest.py claims one)."""
    context = Context()
    rclpy.init(context=context)
    h = Harness(context)
    try:
        yield h
    finally:
        h.close()
        rclpy.shutdown(context=context)


class SimClock:
    """Publishes /clock from the harness: nodes on ``use_sim_time`` step when the test says.

    Time is kept in integer nanoseconds, so steps of a timer's period land exactly on its ticks.
    """

    def __init__(self, harness: Harness, start: float = 1.0):
        from rosgraph_msgs.msg import Clock
        self._msg_type = Clock
        self.harness = harness
        self.ns = int(round(start * 1e9))
        self.pub = harness.node.create_publisher(Clock, "/clock", 10)

    @property
    def t(self) -> float:
        return self.ns * 1e-9

    def publish(self) -> None:
        from builtin_interfaces.msg import Time
        self.pub.publish(self._msg_type(clock=Time(sec=self.ns // 10**9, nanosec=self.ns % 10**9)))

    def advance(self, dt: float) -> None:
        self.ns += int(round(dt * 1e9))
        self.publish()

    def wait_matched(self, node, timeout: float = 5.0) -> None:
        """Until ``node``'s clock follows /clock (its time-source subscription matched)."""
        def synced():
            self.publish()
            self.harness.spin_for(0.01)
            return node.get_clock().now().nanoseconds == self.ns
        assert self.harness.spin_until(synced, timeout), "node clock does not follow /clock"


def odometry(x=0.0, y=0.0, yaw=0.0, v=0.0, omega=0.0, frame="odom", child="base_link"):
    import math
    from nav_msgs.msg import Odometry
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(v), float(omega)
    return msg


def twist(v_d=0.0, omega_d=0.0):
    from geometry_msgs.msg import TwistStamped
    msg = TwistStamped()
    msg.header.frame_id = "base_link"
    msg.twist.linear.x, msg.twist.angular.z = float(v_d), float(omega_d)
    return msg


@pytest.fixture
def sim_clock(harness):
    return SimClock(harness)


class TrackPlant:
    """A small stand-in for the robot (method notes §1 reading): per channel a first-order lag
    ``dv/dt = a v + b u`` (a1 -32 1/s, b1 3.4 m/s^2/V; a2 -40 1/s, b2 17 rad/s^2/V), exact
    discretisation over each command's hold, and unicycle kinematics for the pose."""

    def __init__(self, x=0.0, y=0.0, yaw=0.0, a=(-32.0, -40.0), b=(3.4, 17.0)):
        self.x, self.y, self.yaw, self.v, self.omega = x, y, yaw, 0.0, 0.0
        self.a, self.b = a, b

    def step(self, u_left: float, u_right: float, dt: float) -> None:
        import math
        u = ((u_right + u_left) / 2.0, (u_right - u_left) / 2.0)
        new = []
        for state, a, b, uu in zip((self.v, self.omega), self.a, self.b, u):
            e = math.exp(a * dt)
            new.append(state * e + b / a * (e - 1.0) * uu)
        v_mid, w_mid = 0.5 * (self.v + new[0]), 0.5 * (self.omega + new[1])
        self.x += v_mid * math.cos(self.yaw + 0.5 * w_mid * dt) * dt
        self.y += v_mid * math.sin(self.yaw + 0.5 * w_mid * dt) * dt
        self.yaw = math.atan2(math.sin(self.yaw + w_mid * dt), math.cos(self.yaw + w_mid * dt))
        self.v, self.omega = new

    def odometry(self, **kwargs):
        return odometry(self.x, self.y, self.yaw, self.v, self.omega, **kwargs)


def params_yaml_section(node_name: str) -> str:
    """The text of ``node_name``'s section in config/params.yaml (keyed ``/**/<node_name>``, any
    namespace; ``'/**'`` for the one of every node), comments included: its key's line and the
    indented lines under it. The top-level key is found by parsing the YAML, so a comment or a
    nested key of the same name cannot be taken for it."""
    from pathlib import Path
    import yaml
    text = (Path(__file__).resolve().parents[2] / "config" / "params.yaml").read_text()
    root = yaml.compose(text)
    key = "/**" if node_name == "/**" else f"/**/{node_name}"
    keys = [k for k, _ in root.value if k.value == key]
    assert len(keys) == 1, f"config/params.yaml has {len(keys)} top-level '{key}' sections"
    lines = text.splitlines()[keys[0].start_mark.line:]
    end = next((i for i, line in enumerate(lines[1:], 1) if line and not line[0].isspace()),
               len(lines))
    return "\n".join(lines[:end]) + "\n"


def undocumented_parameters(node) -> list[str]:
    """Declared parameters of ``node`` that config/params.yaml neither sets nor documents, and
    commented defaults ('# name: value') that differ from the node's actual default."""
    import re
    import yaml
    own = params_yaml_section(node.get_name())
    active = yaml.safe_load(own)[f"/**/{node.get_name()}"]["ros__parameters"]
    section = own + params_yaml_section("/**")     # names every node has are documented there
    commented = dict(re.findall(r"^\s*#\s*([A-Za-z_][\w.]*):\s*([^\s#]+)", section, re.M))
    problems = []
    for name in node._parameters:
        if not node.parameter_gate.owns(name) or name in active:   # rclpy's own: not ours to document
            continue
        if name in commented:
            if yaml.safe_load(commented[name]) != node.get_parameter(name).value:
                problems.append(f"{name}: commented default {commented[name]} != "
                                f"{node.get_parameter(name).value!r}")
            continue
        group, _, field = name.rpartition(".")
        if group and f"{group}.<field>" in section and re.search(rf"^\s*#.*\b{field}\b", section, re.M):
            continue   # a field of a documented group ('linear.<field>' ... '#   k1, k2, k3')
        problems.append(f"{name}: not in params.yaml")
    return problems
