"""nodes/base.py: run_node (signals, on_shutdown before destroy) and labelled array messages."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.nodes.base import labelled_array
from crawler_sm_adrc.nodes.qos import COMMAND_QOS
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]


_SCRIPT = textwrap.dedent("""
    import sys
    from std_msgs.msg import String
    from crawler_sm_adrc.nodes.base import CrawlerNode, run_node, wait_acked
    from crawler_sm_adrc.nodes.qos import COMMAND_QOS

    class Last(CrawlerNode):
        def __init__(self):
            super().__init__("last_words")
            self.pub = self.create_publisher(String, "last_words", COMMAND_QOS)
            self.create_timer(0.05, lambda: self.pub.publish(String(data="alive")))

        def on_shutdown(self):
            self.pub.publish(String(data="bye"))
            wait_acked(self.pub)

    sys.exit(run_node(Last, sys.argv))
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_node_calls_on_shutdown_before_destroying(harness, sig):
    from std_msgs.msg import String
    got = harness.collect(String, "last_words", COMMAND_QOS)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert harness.spin_until(lambda: any(m.data == "alive" for m in got), 20.0)
        proc.send_signal(sig)
        assert harness.spin_until(lambda: any(m.data == "bye" for m in got), 5.0)
        assert proc.wait(guard(10)) == 0, proc.stdout.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_labelled_array_messages():
    msg = labelled_array(("left", "right"), (1.0, -2.0))
    assert [d.label for d in msg.layout.dim] == ["left", "right"]
    assert I.unpack_array(msg, ("right", "left")) == [-2.0, 1.0]
    assert I.unpack_array(Float64MultiArray(data=[3.0, 4.0]), ("left", "right")) == [3.0, 4.0]
    with pytest.raises(ValueError, match="lacks"):
        I.unpack_array(labelled_array(("a", "b"), (1, 2)), ("left", "right"))
    with pytest.raises(ValueError, match="labels"):
        labelled_array(("left",), (1.0, 2.0))


def _sim_time_node(harness, *remaps):
    from rclpy.parameter import Parameter
    from test_parameters import DemoNode
    args = ["--ros-args", *[a for r in remaps for a in ("-r", r)]] if remaps else None
    return harness.add(DemoNode(context=harness.context, cli_args=args,
                                parameter_overrides=[Parameter("use_sim_time", value=True)]))


def test_a_node_on_sim_time_warns_when_it_sees_two_clock_sources(harness, capfd):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    node = _sim_time_node(harness)
    first = harness.node.create_publisher(Clock, "/clock", 10)
    harness.spin_for(1.5)
    assert node.clock_sources.check() == []              # one clock: nothing to say
    second = harness.add(Node("sim_node", namespace="/robot2", context=harness.context))
    second.create_publisher(Clock, "/clock", 10)
    assert harness.spin_until(lambda: node.clock_sources.publishers, 5.0)
    warnings = [line for line in capfd.readouterr().err.splitlines() if "clock sources" in line]
    assert warnings and warnings[0].startswith("[WARN]")
    assert "2 clock sources on '/clock' (/robot2/sim_node, /test_harness)" in warnings[0]
    assert first


def test_a_remapped_clock_is_the_one_checked(harness):
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    node = _sim_time_node(harness, "/clock:=/robot1/clock")
    assert node.clock_sources.topic == "/robot1/clock"
    other = harness.add(Node("sim_node", namespace="/robot2", context=harness.context))
    other.create_publisher(Clock, "/clock", 10)
    harness.node.create_publisher(Clock, "/clock", 10)
    harness.node.create_publisher(Clock, "/robot1/clock", 10)
    harness.spin_for(1.5)
    assert node.clock_sources.check() == []              # two on /clock, one on its own
