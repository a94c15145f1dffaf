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
        end = time.monotonic() + timeout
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
