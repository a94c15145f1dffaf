"""CPU of guidance_node and controller_node per 100 Hz period, each in a process of its own.

    python benchmarks/bench_node_cpu.py [--seconds 10] [--executors single events]
                                        [--clocks wall sim] [--profile guidance|controller]

sim_node runs in a process of its own in real-time mode on the U path (the robot and its
localisation: odom at 100 Hz); guidance_node and controller_node each run in a process of
their own, as ``ros2 launch`` runs them, with the package's parameters, in the given executor
('single': what each node's executable spins, SingleThreadedExecutor; 'events': rclpy's
EventsExecutor). Two clocks:

- wall: no /clock, every node on the wall clock (as on the robot);
- sim: sim_node publishes /clock at 100 Hz (real-time factor 1, no lock-step) and every node
  is on sim time, so each /clock message wakes each node's executor too.

Each node process reports its CPU (user + system, every thread: rclpy, DDS, the executor) over
``--seconds`` after a warm-up, divided by the 100 Hz periods of that time: CPU ms per 10 ms
period, and the share of one core. The machine-speed loop (loadgen.machine_speed) is printed
beside each case.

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

    spin_for(WARMUP)
    prof = None
    if profile:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    c0, w0, t0 = time.process_time(), time.monotonic(), clock.now().nanoseconds
    s0 = n.control_clock.steps if node == "controller" else 0
    spin_for(seconds)
    c1, w1, t1 = time.process_time(), time.monotonic(), clock.now().nanoseconds
    s1 = n.control_clock.steps if node == "controller" else 0
    if prof is not None:
        import pstats
        prof.disable()
        pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(30)
    report = {"cpu": c1 - c0, "wall": w1 - w0, "node_time": (t1 - t0) * 1e-9,
              "steps": s1 - s0, "state": getattr(n, "_state", ""),
              "missed": getattr(n, "missed_steps", 0)}
    executor.remove_node(n)
    shutdown_node(n)
    executor.shutdown()
    rclpy.try_shutdown()
    print(json.dumps(report), flush=True)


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
        extra = f", {r['steps']} steps, {r['missed']} missed" if node == "controller" else ""
        print(f"   {node + '_node':16s} {ms:5.2f} ms CPU per 10 ms period ({10 * ms:4.1f} % of a "
              f"core) over {r['wall']:.1f} s wall, {r['node_time']:.1f} s node time{extra}; "
              f"state {r['state'] or '-'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--executors", nargs="+", default=["single", "events"],
                    choices=("single", "events"))
    ap.add_argument("--clocks", nargs="+", default=["wall", "sim"], choices=("wall", "sim"))
    ap.add_argument("--profile", default="", choices=("", *NODES))
    ap.add_argument("--child", default="", choices=("", *NODES), help=argparse.SUPPRESS)
    ap.add_argument("--ns", default="", help=argparse.SUPPRESS)
    ap.add_argument("--params", default="", help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.child:
        child(opts.child, opts.executors[0], opts.ns, opts.params, opts.seconds,
              opts.profile == opts.child)
        return
    print("CPU per node process (every thread), per 10 ms period of wall time; U path, "
          "sim_node real time in its own process")
    for clock in opts.clocks:
        for kind in opts.executors:
            show(run_case(kind, clock, opts.seconds, opts.profile))


if __name__ == "__main__":
    main()
