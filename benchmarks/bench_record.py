"""How many messages a second crawler_record sustains, and the bag writer alone.

1. BagWriter without ROS: odometry-sized messages (~720 B) written as fast as possible, MCAP
   and sqlite3, with the default 0.5 s flush.
2. crawler_record as a real process: one publisher sends Odometry at a fixed rate for a few
   seconds (reliable, deep queues); the bag is read back and the messages missing counted.

Run: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST PYTHONPATH=. python benchmarks/bench_record.py
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "93")

from bagfixtures import odometry  # noqa: E402

from crawler_sm_adrc.trials.bagread import read_bag  # noqa: E402
from crawler_sm_adrc.trials.bagwrite import BagWriter, qos  # noqa: E402

TOP = Path(__file__).resolve().parents[1]


def writer_only(storage: str, n: int = 50_000) -> float:
    data = odometry(1.0, 1.0, 2.0, 0.3)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with BagWriter(Path(d) / "b", storage) as w:
            c = w.add_topic("/odom", "nav_msgs/msg/Odometry", [qos()])
            for k in range(n):
                w.write(c, k, data)
        return n / (time.perf_counter() - t0)


def recorder(rate: float, seconds: float = 3.0) -> tuple[int, int, float]:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "b"
        env = {**os.environ, "PYTHONPATH": str(TOP)}
        proc = subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.record", "-o", str(out),
                                 "--no-preset", "--topics", "/bench"], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rclpy.init()
        node = Node("bench_publisher")
        pub = node.create_publisher(Odometry, "/bench", 1000)
        try:
            while pub.get_subscription_count() == 0:
                rclpy.spin_once(node, timeout_sec=0.05)
            time.sleep(1.0)                     # the recorder's own QoS settles (graph period)
            msg = Odometry()
            n = int(rate * seconds)
            t0 = time.perf_counter()
            for k in range(n):
                msg.header.stamp.nanosec = k
                pub.publish(msg)
                delay = t0 + (k + 1) / rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            sent_rate = n / (time.perf_counter() - t0)
            time.sleep(1.0)
        finally:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
            node.destroy_node()
            rclpy.shutdown()
        got = read_bag(out).count("/bench")
        return n, got, sent_rate


def robot_mix(storage: str, seconds: float, topics: int = 6, rate: float = 100.0) -> dict:
    """The robot's load: ``topics`` Odometry topics at ``rate`` Hz each (6 x 100 = 600 msg/s,
    about what the preset records on the robot), each from its own publisher as the nodes do;
    missing = published - in the bag, against the recorder's own count (recorder_stats.yaml)."""
    import rclpy
    import yaml
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    names = [f"/bench_mix{k}" for k in range(topics)]
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "b"
        env = {**os.environ, "PYTHONPATH": str(TOP)}
        proc = subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.record", "-o", str(out),
                                 "-s", storage, "--no-preset", "--topics", *names], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        rclpy.init()
        node = Node("bench_mix")
        pubs = [node.create_publisher(Odometry, n, 100) for n in names]
        try:
            while any(p.get_subscription_count() == 0 for p in pubs):
                rclpy.spin_once(node, timeout_sec=0.05)
            time.sleep(1.5)                     # the recorder's QoS switch settles
            msg, n = Odometry(), int(rate * seconds)
            t0 = time.perf_counter()
            for k in range(n):
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k, 1000)
                for p in pubs:
                    p.publish(msg)
                delay = t0 + (k + 1) / rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            offered = n * topics / (time.perf_counter() - t0)
            time.sleep(1.0)
        finally:
            proc.send_signal(signal.SIGINT)
            log = proc.communicate(timeout=30)[0].decode()
            node.destroy_node()
            rclpy.shutdown()
        bag = read_bag(out)
        got = sum(bag.count(t) for t in names)
        stats = yaml.safe_load((out / "recorder_stats.yaml").read_text())
        close = next((line for line in log.splitlines() if "closed" in line), "")
        queued = next((line.split("]: ")[-1].split()[0] for line in log.splitlines()
                       if "still queued at shutdown" in line), "0")
        return dict(sent=n * topics, got=got, offered=offered, counted=stats["lost"],
                    close=close[close.find("lost"):], queued=int(queued))


def main() -> None:
    import argparse

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from loadgen import busy_loops, machine_speed

    ap = argparse.ArgumentParser()
    ap.add_argument("--mix-only", action="store_true", help="only the 600 msg/s robot mix")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each robot-mix run")
    opts = ap.parse_args()
    if not opts.mix_only:
        for storage in ("mcap", "sqlite3"):
            print(f"BagWriter alone, {storage}: {writer_only(storage):,.0f} messages/s")
        for rate in (1000.0, 3000.0, 6000.0):
            n, got, sent = recorder(rate)
            print(f"crawler_record at {sent:,.0f} msg/s offered: {got}/{n} recorded "
                  f"({100 * (n - got) / n:.1f} % lost)")
    for load in (0, 2):
        with busy_loops(load):
            speed = machine_speed()
            for storage in ("mcap", "sqlite3"):
                r = robot_mix(storage, opts.seconds)
                print(f"robot mix 6 x 100 Hz, {storage}, {load} busy loops (machine-speed loop "
                      f"{speed:.2f} s): {r['offered']:,.0f} msg/s offered, {r['sent'] - r['got']} of "
                      f"{r['sent']} missing from the bag, {r['counted']} counted lost by the "
                      f"recorder ({r['queued']} taken from the queues at shutdown); its close "
                      f"line: {r['close']}")


if __name__ == "__main__":
    main()
