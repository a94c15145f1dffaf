"""can_bridge_node: track_cmd -> command frame latency, and decode throughput.

    python benchmarks/bench_can_bridge.py [--samples 2000] [--rate 200] [--frames 100000]
                                          [--executor single|events]

Latency: a publisher node sends ``track_cmd`` (a distinct value each time) over DDS on
loopback to can_bridge_node (in-process, its own executor thread, ``send_on_track_cmd``); a
second participant on the python-can ``virtual`` bus receives the command frame in a thread
of its own and matches it by value. Printed (median, p99, max): publish -> frame sent (handed
to python-can, which for socketcan is the kernel's queue), its parts (the DDS hop to the
node's callback, the node's callback -> frame sent), and publish -> frame received by that
second participant, which adds its own thread's wake-up under the GIL of this one process.

Decode throughput, frames/s (feedback frames, checksum and counter checked):
- ``M8Codec.decode`` alone;
- ``BridgeCore.on_frame`` (decode + accounting + dead reckoning under the core's lock);
- the node's receive path: frames put on the virtual bus, python-can's Notifier thread ->
  BridgeCore -> joint_states and wheel_odom published once per left/right pair.

Targets: latency median < 1 ms; decode >= 20,000 frames/s. Numbers, never asserts.
"""

from __future__ import annotations

import argparse
import os
import statistics
import threading
import time
import uuid

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import can  # noqa: E402

from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams  # noqa: E402
from crawler_sm_adrc.canbus.codec import CommandFrame, M8Codec  # noqa: E402
from crawler_sm_adrc.core.resources import config_path  # noqa: E402

DBC, MAPPING = config_path("m8.dbc"), config_path("m8_mapping.yaml")


def pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def ms(values) -> str:
    v = [x * 1e3 for x in values]
    return (f"median {statistics.median(v):.3f} ms, p99 {pct(v, 0.99):.3f} ms, "
            f"max {max(v):.3f} ms (n={len(v)})")


def feedback_frames(n: int) -> list[can.Message]:
    """Alternating left/right feedback with advancing counters (all valid)."""
    codec = M8Codec(DBC, MAPPING)
    return [codec.encode_feedback("left" if k % 2 == 0 else "right", 0.5 + 1e-4 * (k % 100), 10.0, 0, k // 2)
            for k in range(n)]


def bench_decode(n: int) -> None:
    frames = feedback_frames(n)
    codec = M8Codec(DBC, MAPPING)
    t0 = time.perf_counter()
    for f in frames:
        codec.decode(f)
    dt = time.perf_counter() - t0
    print(f"M8Codec.decode:            {n / dt:10,.0f} frames/s ({dt / n * 1e6:.1f} us/frame)")
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(feedback_timeout=10.0))
    t0 = time.perf_counter()
    for f in frames:
        core.on_frame(f)
    dt = time.perf_counter() - t0
    assert core.counters.rx == n, core.counters
    print(f"BridgeCore.on_frame:       {n / dt:10,.0f} frames/s ({dt / n * 1e6:.1f} us/frame)")


def _node(context, channel, executor_kind, **params):
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode
    from crawler_sm_adrc.nodes.base import make_executor

    values = dict(interface="virtual", channel=channel, bitrate=0, tx_rate_hz=50.0, **params)
    node = CanBridgeNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    executor = make_executor(executor_kind, context)
    executor.add_node(node)

    def spin():
        # spin_once in a loop, as the package's entry points do: rclpy's EventsExecutor.spin()
        # deadlocks when another thread publishes to a subscription of a node it spins
        while context.ok():
            try:
                executor.spin_once(timeout_sec=0.05)
            except Exception:   # shut down under us
                break
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return node, executor, thread


def bench_rx_path(n: int, executor_kind: str) -> None:
    import rclpy
    from rclpy.context import Context

    channel = f"bench-{uuid.uuid4().hex}"
    context = Context()
    rclpy.init(context=context)
    node, executor, thread = _node(context, channel, executor_kind, feedback_timeout=10.0)
    sender = can.Bus(interface="virtual", channel=channel)
    try:
        while node.supervisor.state != "connected":
            time.sleep(0.01)
        frames = feedback_frames(n)
        rx0 = node.core.counters.rx
        t0 = time.perf_counter()
        for k, f in enumerate(frames):
            sender.send(f)
            if k % 2000 == 1999:       # the virtual bus queue is unbounded: keep the backlog short
                while node.core.counters.rx - rx0 < k - 4000:
                    time.sleep(0.0005)
        while node.core.counters.rx - rx0 < n and time.perf_counter() - t0 < 60:
            time.sleep(0.001)
        dt = time.perf_counter() - t0
        got = node.core.counters.rx - rx0
        print(f"node RX path (Notifier, publish per pair): {got / dt:10,.0f} frames/s "
              f"({got} of {n}, dropped {node.core.counters.dropped_total()})")
    finally:
        sender.shutdown()
        node.close()
        context.try_shutdown()
        thread.join(5.0)
        executor.shutdown()
        node.destroy_node()


def bench_latency(samples: int, rate: float, executor_kind: str) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from crawler_sm_adrc.nodes.base import labelled_array
    from crawler_sm_adrc.nodes.qos import COMMAND_QOS

    channel = f"bench-{uuid.uuid4().hex}"
    context = Context()
    rclpy.init(context=context)
    node, executor, thread = _node(context, channel, executor_kind, cmd_timeout=5.0)
    published, arrived, on_bus = {}, {}, {}
    key = lambda v: round(v, 3)   # noqa: E731  (the DBC's 0.002 V grid holds these exactly)

    original = node._on_track_cmd

    def callback(msg):             # the node's own callback, timed at its entry
        arrived[key(msg.data[0])] = time.perf_counter()
        original(msg)
    sub = next(s for s in node.subscriptions if s.topic_name.endswith("/track_cmd"))
    sub.callback = callback
    sent_log, send = [], node.supervisor.send

    def timed_send(msg):           # when python-can has the frame (on the wire for socketcan)
        ok = send(msg)
        sent_log.append((time.perf_counter(), msg))   # decoded after the run, off the path
        return ok
    node.supervisor.send = timed_send

    codec = M8Codec(DBC, MAPPING)
    observer = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            msg = observer.recv(0.05)
            if msg is None:
                continue
            t = time.perf_counter()
            ev = codec.decode(msg)
            if isinstance(ev, CommandFrame) and ev.enable:
                k = key(ev.left)
                on_bus.setdefault(k, t)
    rx = threading.Thread(target=receive, daemon=True)
    rx.start()
    pub_node = Node("bench_publisher", context=context)
    pub = pub_node.create_publisher(Float64MultiArray, "track_cmd", COMMAND_QOS)
    try:
        while pub.get_subscription_count() == 0 or node.supervisor.state != "connected":
            time.sleep(0.01)
        time.sleep(0.2)
        period = 1.0 / rate
        for k in range(samples + 50):
            v = 0.002 * (k % 5000) + 1.0
            msg = labelled_array(("left", "right"), (v, -v))
            published[key(v)] = time.perf_counter()
            pub.publish(msg)
            time.sleep(period)
        time.sleep(0.2)
    finally:
        stop.set()
        rx.join()
        observer.shutdown()
        node.close()
        context.try_shutdown()
        thread.join(5.0)
        executor.shutdown()
        pub_node.destroy_node()
        node.destroy_node()
    sent, side = {}, M8Codec(DBC, MAPPING)
    for t, msg in sent_log:
        ev = side.decode(msg)
        if isinstance(ev, CommandFrame) and ev.enable:
            sent.setdefault(key(ev.left), t)
    keys = [k for k in list(published)[50:] if k in on_bus and k in arrived and k in sent]
    print(f"track_cmd -> command frame on the bus ({executor_kind} executor, {rate:g} Hz, "
          f"{len(keys)} of {samples} matched):")
    print(f"  publish -> frame received:  {ms([on_bus[k] - published[k] for k in keys])}")
    print(f"  DDS hop (publish -> callback): {ms([arrived[k] - published[k] for k in keys])}")
    print(f"  node (callback -> frame sent): {ms([sent[k] - arrived[k] for k in keys])}")
    print(f"  publish -> frame sent:      {ms([sent[k] - published[k] for k in keys])}")
    print(f"  receiver's wake-up (sent -> its recv returns, same process): "
          f"{ms([on_bus[k] - sent[k] for k in keys])}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rate", type=float, default=200.0, help="track_cmd per second")
    ap.add_argument("--frames", type=int, default=100_000, help="frames for the decode benchmarks")
    ap.add_argument("--executor", choices=("single", "events", "multi"), default="single")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    bench_latency(a.samples, a.rate, a.executor)
    bench_decode(a.frames)
    bench_rx_path(min(a.frames, 40_000), a.executor)


if __name__ == "__main__":
    main()
