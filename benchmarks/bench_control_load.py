"""The control loop under load: the U path in real time through the real nodes, idle and beside
two busy loops, back to back in one run.

    python benchmarks/bench_control_load.py [--executor single|events|multi] [--repeats 1]

As on the robot, the plant does not wait for the controller: sim_node runs in a process of its
own in real-time mode (the wall clock, no /clock, no lock-step), standing for the robot and its
localisation; guidance_node and controller_node run in this process in one executor (as
``crawler_bringup --nodes guidance,controller`` runs them), on the wall clock, with the
package's parameters (controller ``sync_to_odom`` true). Per case:

- control period (wall time between two controller steps): p50, p99, max;
- steps late or missed: the controller's own counts (``late_steps``: a step over 1.5 periods
  after the previous one; ``missed_steps``: the periods those skipped);
- false watchdog firings: controller_node's and guidance_node's stops for stale inputs, and
  sim_node's zero-input steps (its track_cmd timeout) once the command flows;
- tracking error from sim_node's ground truth (core metrics, as crawler_sm_adrc.sil computes them):
  mean position error, max lateral error, ITAE; loaded against idle (the target: within 5 %).

``--fifo N`` repeats the cases with this process and sim_node's at SCHED_FIFO priority N
(``chrt -f N``, docs/realtime.md; needs root or an rtprio limit).

The machine-speed loop is printed beside each case. Numbers only, no asserts.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from loadgen import busy_loops, machine_speed  # noqa: E402
from crawler_sm_adrc.core import metrics, simulate  # noqa: E402
from crawler_sm_adrc.core.guidance import Guidance  # noqa: E402
from crawler_sm_adrc.sil import load_config  # noqa: E402
from crawler_sm_adrc.sil.run import node_parameters  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("mean_position", "max_lateral", "itae")


#: The run on the wall clock, as on the robot: the plant steps at real time, no /clock, no
#: lock-step; the controller steps on odom as params.yaml sets it.
WALL_CLOCK = {"sim_node": {"publish_clock": False, "lockstep": False, "use_sim_time": False},
              "guidance_node": {"use_sim_time": False},
              "controller_node": {"use_sim_time": False, "sync_to_odom": True}}


def _sim_process(ns: str, values: dict, params_file: Path, fifo: int = 0) -> subprocess.Popen:
    params_file.write_text(yaml.safe_dump({f"{ns}/sim_node": {"ros__parameters": values}}))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    prefix = ["chrt", "-f", str(fifo)] if fifo else []
    return subprocess.Popen([*prefix, sys.executable, "-m", "crawler_sm_adrc.nodes.sim_node", "--ros-args",
                             "--params-file", str(params_file), "-r", f"__ns:={ns}",
                             "-r", f"/diagnostics:={ns}/diagnostics"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def run_case(executor_kind: str, load: int, fifo: int = 0) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.nodes.base import make_executor, shutdown_node
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNode

    cfg = load_config("u")
    sc = simulate.SimConfig()
    per_node = node_parameters(cfg, sc, False, WALL_CLOCK)
    ns = f"/bench_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    with busy_loops(load), tempfile.TemporaryDirectory() as tmp:
        speed = machine_speed()
        sim = _sim_process(ns, per_node["sim_node"], Path(tmp) / "sim.yaml", fifo)
        policy = os.sched_getscheduler(0), os.sched_getparam(0)
        if fifo:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
        ctx = Context()
        rclpy.init(context=ctx, args=["bench", "--ros-args", "--params-file", str(cfg.params_file),
                                      "-r", f"__ns:={ns}", "-r", f"/diagnostics:={ns}/diagnostics"])
        over = lambda d: [Parameter(k, value=v) for k, v in d.items()]   # noqa: E731
        guidance = GuidanceNode(context=ctx, parameter_overrides=over(per_node["guidance_node"]))
        ctrl = ControllerNode(context=ctx, parameter_overrides=over(per_node["controller_node"]))
        observer = rclpy.create_node("bench_truth", context=ctx)
        wall, truth, rows, state = [], Guidance(cfg.path, cfg.guidance), [], {}
        step = ctrl._step

        def timed():
            wall.append(time.perf_counter())
            if getattr(guidance, "_state", None) == "odom stale" and state.get("g") != "odom stale" \
                    and len(wall) > 50:
                state["guidance_stale"] = state.get("guidance_stale", 0) + 1
            state["g"] = getattr(guidance, "_state", None)
            step()

        ctrl._step = timed

        def on_truth(msg):
            p, q, tw = msg.pose.pose, msg.pose.pose.orientation, msg.twist.twist
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            th = 2.0 * math.atan2(q.z, q.w)
            if not ctrl.control_steps or state.get("finished"):
                return                                  # from the controller's first step
            dt = t - rows[-1][0] if rows else 0.0
            rows.append((t, p.position.x, p.position.y, th))
            e = truth.step(p.position.x, p.position.y, th, tw.linear.x, max(dt, 0.0))
            if e.done and "done_at" not in state:
                state["done_at"] = t
            if "done_at" in state and (abs(tw.linear.x) < sc.stop_speed
                                       or t - state["done_at"] >= sc.settle_time):
                state["finished"] = True
            if not math.isfinite(e.lateral) or abs(e.lateral) > sc.diverge_distance \
                    or t - rows[0][0] > sc.t_max:
                state["finished"] = state["diverged"] = True

        observer.create_subscription(Odometry, "ground_truth", on_truth, 200)

        def on_diagnostics(msg):   # sim_node's zero-input count, from its own diagnostics
            for st in msg.status:
                for kv in st.values:
                    if kv.key == "zero_input_steps" and "sim_node" in st.name:
                        if ctrl.control_steps and "zero_first" not in state:   # once the command flows
                            state["zero_first"] = int(kv.value)
                        state["zero_last"] = int(kv.value)

        observer.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
        executor = make_executor(executor_kind, ctx)
        for n in (guidance, ctrl, observer):
            executor.add_node(n)
        deadline = time.monotonic() + 300.0
        try:
            while not state.get("finished") and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
        finally:
            for n in (observer, ctrl, guidance):
                executor.remove_node(n)
            shutdown_node(ctrl)
            shutdown_node(guidance)
            observer.destroy_node()
            executor.shutdown()
            ctx.try_shutdown()
            sim.terminate()
            sim.wait(10)
            os.sched_setscheduler(0, *policy)
    a = np.asarray(rows)
    lat, lon, hdg, _ = metrics.errors_along_path(cfg.path, a[:, 0], a[:, 1], a[:, 2], a[:, 3],
                                                 params=cfg.guidance)
    m = metrics.tracking_metrics(a[:, 0] - a[0, 0], lat, lon, hdg)
    periods = np.diff(np.asarray(wall[50:])) * 1e3
    return dict(load=load, fifo=fifo, speed=speed, metrics=m["whole"], periods=periods, late=ctrl.late_steps,
                missed=ctrl.missed_steps, longest=ctrl.longest_step_gap, stale=ctrl.stale_stops,
                guidance_stale=state.get("guidance_stale", 0), steps=ctrl.control_steps,
                zero_input=state.get("zero_last", 0) - state.get("zero_first", 0),
                done="done_at" in state and not state.get("diverged"), duration=a[-1, 0] - a[0, 0])


def show(c: dict) -> None:
    p, m = c["periods"], c["metrics"]
    pc = lambda q: float(np.percentile(p, q))  # noqa: E731
    print(f"== {c['load']} busy loops{', SCHED_FIFO %d' % c['fifo'] if c['fifo'] else ''} (machine-speed loop {c['speed']:.2f} s): "
          f"{c['steps']} steps in {c['duration']:.1f} s, {'done' if c['done'] else 'NOT done'}")
    print(f"   control period p50 {pc(50):.2f} ms, p99 {pc(99):.2f} ms, max {p.max():.1f} ms "
          f"(target period 10 ms)")
    print(f"   late steps {c['late']}, periods missed {c['missed']}, longest gap "
          f"{1e3 * c['longest']:.0f} ms; watchdog stops: controller {c['stale']}, "
          f"guidance {c['guidance_stale']}; sim zero-input steps while running {c['zero_input']}")
    print("   tracking: " + ", ".join(f"{k} {m[k]:.4g}" for k in KEYS))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--executor", default="single", choices=("single", "events", "multi"))
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--loads", type=int, nargs="+", default=[0, 2], help="busy loops per case")
    ap.add_argument("--fifo", type=int, default=0, help="add a loaded case at this SCHED_FIFO priority")
    opts = ap.parse_args()
    print(f"executor {opts.executor}; U path in real time, idle then loaded, back to back")
    for _ in range(opts.repeats):
        cases = [run_case(opts.executor, n) for n in opts.loads]
        fifo = [run_case(opts.executor, n, opts.fifo) for n in opts.loads] if opts.fifo else []
        cases += fifo
        for c in cases:
            show(c)
        for group in (cases[:len(opts.loads)], fifo):
            for c in group[1:]:
                mi, ml = group[0]["metrics"], c["metrics"]
                print(f"   {c['load']} busy loops vs {group[0]['load']}"
                      f"{' (both SCHED_FIFO)' if c['fifo'] else ''}: "
                      + ", ".join(f"{k} {100 * (ml[k] - mi[k]) / mi[k]:+.1f} %" for k in KEYS))


if __name__ == "__main__":
    main()
