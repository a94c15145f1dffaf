"""CPU of guidance_node and controller_node per 100 Hz period, each in a process of its own.

    python benchmarks/bench_node_cpu.py [--seconds 10] [--executors single events]
                                        [--clocks wall sim] [--profile guidance|controller]

sim_node runs in a process of its own in real-time mode on the U path (the robot and its
localisation: odom at 100 Hz); guidance_node and controller_node each run in a process of
their own, as ``ros2 launch`` runs them, with the package's parameters, in the given executor
('events': rclpy's EventsExecutor, what each node's executable spins by default; 'single':
its SingleThreadedExecutor, ``--executor single``). Two clocks:

- wall: no /clock, every node on the wall clock (as on the robot);
- sim: sim_node publishes /clock at 100 Hz (real-time factor 1, no lock-step) and every node
  is on sim time, so each /clock message wakes each node's executor too.

Each node process reports its CPU (user + system, every thread: rclpy, DDS, the executor) over
``--seconds`` after a warm-up, divided by the 100 Hz periods of that time: CPU ms per 10 ms
period, and the share of one core. The machine-speed loop (loadgen.machine_speed) is printed
beside each case.

``--callbacks`` times only the nodes' own code of one period instead, without DDS or an
executor: each node in this process on a sim clock set by hand, its odom callback and its
step called directly (controller: odom, cmd_vel and the tick; guidance: odom, its step every
other period at its 50 Hz), thread CPU per 100 Hz period, median and p99 over 2000 periods;
and one SingleThreadedExecutor wake-up of each node with nothing ready (the wait set rebuilt
from its entities, which each wake-up of a period pays before any callback).

``--profile NODE`` runs that node under cProfile instead and prints its top functions by own
time (the profile of one control period: executor, /clock, conversion, parameter gate,
diagnostics, watchdogs, control clock).

Numbers only, no asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import yaml  # noqa: E402

from loadgen import machine_speed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NODES = ("guidance", "controller")
WARMUP = 3.0    # s before the window: discovery, the first path, the first steps


def _clock_overrides(clock: str) -> dict:
    sim_time = clock == "sim"
    return {"sim_node": {"publish_clock": sim_time, "lockstep": False, "real_time_factor": 1.0,
                         "use_sim_time": False},
            "guidance_node": {"use_sim_time": sim_time},
            "controller_node": {"use_sim_time": sim_time, "sync_to_odom": True}}


def _parameters(clock: str) -> dict:
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.sil import load_config
    from crawler_sm_adrc.sil.run import node_parameters
    cfg = load_config("u")
    return node_parameters(cfg, simulate.SimConfig(), False, _clock_overrides(clock))


def _ros_args(ns: str, params_file: Path) -> list[str]:
    return ["--ros-args", "--params-file", str(params_file), "-r", f"__ns:={ns}",
            "-r", f"/clock:={ns}/clock", "-r", f"/diagnostics:={ns}/diagnostics"]


def child(node: str, executor_kind: str, ns: str, params_file: str, seconds: float,
          profile: bool) -> None:
    """One node in this process: spin it, report its CPU over the window as JSON on stdout."""
    import rclpy

    from crawler_sm_adrc.nodes.base import make_executor, shutdown_node
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNode

    rclpy.init(args=["bench", *_ros_args(ns, Path(params_file))])
    cls = GuidanceNode if node == "guidance" else ControllerNode
    n = cls()
    executor = make_executor(executor_kind)
    executor.add_node(n)
    clock = n.get_clock()

    def spin_for(wall: float) -> None:
        end = time.monotonic() + wall
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    steps = [0]                 # guidance: its steps are its cmd_vel publications
    if node == "guidance":
        publish = n.cmd_pub.publish

        def counted(msg):
            steps[0] += 1
            publish(msg)

        n.cmd_pub.publish = counted
    count = (lambda: n.control_clock.steps) if node == "controller" else (lambda: steps[0])
    spin_for(WARMUP)
    prof = None
    if profile:
        import cProfile
        prof = cProfile.Profile(time.thread_time)   # CPU of the spinning thread, not wall
        prof.enable()
    c0, w0, t0 = time.process_time(), time.monotonic(), clock.now().nanoseconds
    s0, m0 = count(), getattr(n, "missed_steps", 0)
    spin_for(seconds)
    c1, w1, t1 = time.process_time(), time.monotonic(), clock.now().nanoseconds
    s1 = count()
    if prof is not None:
        import pstats
        prof.disable()
        pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(30)
    report = {"cpu": c1 - c0, "wall": w1 - w0, "node_time": (t1 - t0) * 1e-9,
              "steps": s1 - s0, "state": getattr(n, "_state", ""),
              "missed": getattr(n, "missed_steps", 0) - m0}
    executor.remove_node(n)
    shutdown_node(n)
    executor.shutdown()
    rclpy.try_shutdown()
    print(json.dumps(report), flush=True)


def callbacks(periods: int = 2000) -> dict:
    """Thread CPU [ms] of each node's own callbacks per 100 Hz period (median, p99, mean)."""
    import math
    import statistics

    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.time import Time

    from crawler_sm_adrc.nodes.base import shutdown_node
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNode

    per_node = _parameters("sim")
    ctx = Context()
    rclpy.init(context=ctx, args=["bench", "--ros-args", "-r", f"__ns:=/cbench_{os.getpid()}",
                                  "-r", f"/clock:=/cbench_{os.getpid()}/clock"])
    over = lambda d: [Parameter(k, value=v) for k, v in d.items()]   # noqa: E731
    g = GuidanceNode(context=ctx, parameter_overrides=over(per_node["guidance_node"]))
    c = ControllerNode(context=ctx, parameter_overrides=over(per_node["controller_node"]))
    x0, y0 = per_node["sim_node"]["initial_x"], per_node["sim_node"]["initial_y"]
    th0 = per_node["sim_node"]["initial_theta"]
    odom, cmd = Odometry(), TwistStamped()
    odom.header.frame_id = per_node["guidance_node"].get("path_frame", "odom")
    cmd.twist.linear.x, cmd.twist.angular.z = 0.3, 0.1
    T = 10_000_000
    t = 1_000_000_000_000
    cost = {"guidance": [], "controller": []}
    try:
        for k in range(periods + 50):
            t += T
            for n in (g, c):
                n.get_clock().set_ros_time_override(Time(nanoseconds=t))
            stamp = t - T // 2        # odom of this period, stamped in its second half
            odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(stamp, 10**9)
            s = 0.3 * k * 0.01
            odom.pose.pose.position.x = x0 + s * math.cos(th0)
            odom.pose.pose.position.y = y0 + s * math.sin(th0)
            odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = \
                math.sin(th0 / 2), math.cos(th0 / 2)
            odom.twist.twist.linear.x = 0.3
            c0 = time.thread_time()
            g._on_odom(odom)
            if k % 2 == 0:
                g._step()
            c1 = time.thread_time()
            c._on_odom(odom)
            c._on_cmd(cmd)
            c._on_tick()
            c2 = time.thread_time()
            if k >= 50:
                cost["guidance"].append(1e3 * (c1 - c0))
                cost["controller"].append(1e3 * (c2 - c1))
        steps = c.control_clock.steps
        wake = {}
        for name, n in (("guidance", g), ("controller", c)):   # a wake-up with nothing ready
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(n)
            for _ in range(100):
                ex.spin_once(timeout_sec=0.0)
            c0 = time.thread_time()
            for _ in range(1000):
                ex.spin_once(timeout_sec=0.0)
            wake[name] = time.thread_time() - c0     # ms per wake-up: s per 1000
            ex.remove_node(n)
            ex.shutdown()
    finally:
        shutdown_node(c)
        shutdown_node(g)
        ctx.try_shutdown()
    out = {}
    for name, v in cost.items():
        v = sorted(v)
        out[name] = {"median": statistics.median(v), "p99": v[int(0.99 * len(v))],
                     "mean": statistics.fmean(v), "single_executor_wake_ms": round(wake[name], 3)}
    out["controller"]["steps"] = steps
    out["guidance"]["state"] = g.status
    return out


def _spawn(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, *args], env=env, **kw)


def run_case(executor_kind: str, clock: str, seconds: float, profile: str = "") -> dict:
    ns = f"/cpu_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    per_node = _parameters(clock)
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for name, values in per_node.items():
            files[name] = Path(tmp) / f"{name}.yaml"
            files[name].write_text(yaml.safe_dump({f"{ns}/{name}": {"ros__parameters": values}}))
        speed = machine_speed()
        sim = _spawn(["-m", "crawler_sm_adrc.nodes.sim_node", *_ros_args(ns, files["sim_node"])],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        kids = {node: _spawn([__file__, "--child", node, "--executors", executor_kind,
                              "--ns", ns, "--params", str(files[f"{node}_node"]),
                              "--seconds", str(seconds)] + (["--profile", node] if profile == node else []),
                             stdout=subprocess.PIPE,
                             stderr=None if profile == node else subprocess.DEVNULL, text=True)
                for node in NODES}
        try:
            out = {node: json.loads(p.communicate(timeout=seconds + 120)[0].strip().splitlines()[-1])
                   for node, p in kids.items()}
        finally:
            for p in kids.values():
                if p.poll() is None:
                    p.kill()
            sim.terminate()
            sim.wait(10)
        return {"executor": executor_kind, "clock": clock, "speed": speed,
                "speed_after": machine_speed(), "nodes": out}


def show(c: dict) -> None:
    print(f"== {c['clock']} clock, {c['executor']} executor (machine-speed loop "
          f"{c['speed']:.2f} s before, {c['speed_after']:.2f} s after)")
    for node, r in c["nodes"].items():
        periods = r["wall"] * 100.0
        ms = 1e3 * r["cpu"] / periods
        extra = f", {r['steps']} steps ({1e3 * r['cpu'] / max(r['steps'], 1):.2f} ms each)"
        if node == "controller":
            extra += f", {r['missed']} periods missed"
        print(f"   {node + '_node':16s} {ms:5.2f} ms CPU per 10 ms period ({10 * ms:4.1f} % of a "
              f"core) over {r['wall']:.1f} s wall, {r['node_time']:.1f} s node time{extra}; "
              f"state {r['state'] or '-'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--executors", nargs="+", default=["single", "events"],
                    choices=("single", "events"))
    ap.add_argument("--clocks", nargs="+", default=["wall", "sim"], choices=("wall", "sim"))
    ap.add_argument("--callbacks", action="store_true",
                    help="time the nodes' own callbacks per period, no DDS, no executor")
    ap.add_argument("--profile", default="", choices=("", *NODES))
    ap.add_argument("--child", default="", choices=("", *NODES), help=argparse.SUPPRESS)
    ap.add_argument("--ns", default="", help=argparse.SUPPRESS)
    ap.add_argument("--params", default="", help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.child:
        child(opts.child, opts.executors[0], opts.ns, opts.params, opts.seconds,
              opts.profile == opts.child)
        return
    if opts.callbacks:
        speed = machine_speed()
        r = callbacks()
        print(f"the nodes' own callbacks per 100 Hz period, thread CPU (machine-speed loop "
              f"{speed:.2f} s before, {machine_speed():.2f} s after)")
        for name, v in r.items():
            print(f"   {name + '_node':16s} median {v['median']:.3f} ms, p99 {v['p99']:.3f} ms, "
                  f"mean {v['mean']:.3f} ms  " + ", ".join(f"{k} {v[k]}" for k in v
                                                          if k not in ("median", "p99", "mean")))
        return
    print("CPU per node process (every thread), per 10 ms period of wall time; U path, "
          "sim_node real time in its own process")
    for clock in opts.clocks:
        for kind in opts.executors:
            show(run_case(kind, clock, opts.seconds, opts.profile))


if __name__ == "__main__":
    main()
