"""SIL pipeline over DDS: odom -> track_cmd latency and CPU per control step of each node.

    python benchmarks/bench_sil_latency.py [--sim-seconds 10] [--executors events single multi]

Runs sim_node + guidance_node + controller_node in one process on the U path (crawler_sm_adrc.sil,
lock-step sim time) and times, per control step (100 Hz of sim time):

- odom -> track_cmd: sim_node publishes odom (then /clock) -> controller_node's odom callback
  -> with sync_to_odom true (the robot's setting) the step right there, else its timer (fired
  by that /clock) -> track_cmd; split into the DDS hop and the controller's share; and the
  round trip back to sim_node (one more hop); each executor with sync_to_odom true and false;
- CPU (thread time) of each node's callbacks per step: subscriptions (its /clock too) and
  timers; sim_node's stepping thread (plant, sensors, publishing); the recorder's callbacks;
  and the executor's own overhead (process CPU minus all of those).

Targets: odom -> track_cmd median < 1 ms, p99 < 5 ms. Numbers, never asserts.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections import defaultdict

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from crawler_sm_adrc.core import simulate  # noqa: E402
from crawler_sm_adrc.core.resources import config_path  # noqa: E402
from crawler_sm_adrc.sil.run import EXECUTORS, prepare_sil  # noqa: E402

SKIP = 20   # first control steps not timed (start-up)


class Probe:
    """Wraps the nodes' callbacks to time them (thread CPU) and the odom -> track_cmd path.

    Only control steps from SKIP on are counted (start-up and discovery excluded).
    """

    def __init__(self):
        self.cpu = defaultdict(float)        # node -> thread CPU seconds in its callbacks
        self.calls = defaultdict(int)
        self.marks = defaultdict(dict)       # event -> {sim step: perf_counter_ns}
        self.active = False
        self.cpu_window = [None, None]       # process CPU at the first and last counted step
        self.first_step = self.last_step = None
        self.sim = None

    def _timed(self, name, fn):
        def wrapper(*args, **kwargs):
            c0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                if self.active:
                    self.cpu[name] += time.thread_time() - c0
                    self.calls[name] += 1
        return wrapper

    def _mark(self, event, fn, first_only=True):
        def wrapper(*args, **kwargs):
            k = self.sim.steps
            if not (first_only and k in self.marks[event]):
                self.marks[event][k] = time.perf_counter_ns()
            return fn(*args, **kwargs)
        return wrapper

    def _on_step(self, fn):
        def wrapper(*args, **kwargs):
            k = self.sim.steps
            if k == SKIP:
                self.active, self.first_step = True, k
                self.cpu_window[0] = time.process_time()
            if self.active:
                self.cpu_window[1], self.last_step = time.process_time(), k
            return fn(*args, **kwargs)
        return wrapper

    def attach(self, nodes):
        self.sim = sim = nodes["sim"]
        ctl = nodes["controller"]
        # event marks (wrapped first, so the CPU wrappers below do not count them)
        sim.odom_pub.publish = self._mark("odom published", sim.odom_pub.publish)
        track_sub = next(s for s in sim.subscriptions if s.topic_name.endswith("/track_cmd"))
        track_sub.callback = self._mark("track_cmd at sim", track_sub.callback)
        odom_sub = next(s for s in ctl.subscriptions if s.topic_name.endswith("/odom"))
        odom_sub.callback = self._mark("odom at controller", odom_sub.callback)
        ctl.track_pub.publish = self._mark("track_cmd published", ctl.track_pub.publish)
        for name, node in nodes.items():
            for sub in node.subscriptions:
                sub.callback = self._timed(name, sub.callback)
            for timer in node.timers:
                timer.callback = self._timed(name, timer.callback)
        for method in ("_measure", "_publish_odom", "_publish_state", "_publish_clock"):
            setattr(sim, method, self._timed("sim", getattr(sim, method)))
        sim._step_plant = self._on_step(self._timed("sim", sim._step_plant))

    def intervals(self, start: str, end: str) -> list[float]:
        a, b = self.marks[start], self.marks[end]
        return [(b[k] - a[k]) * 1e-9 for k in a if k in b and k >= SKIP and b[k] >= a[k]]


def pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def run(executor: str, sim_seconds: float, sync: bool) -> None:
    probe = Probe()
    with prepare_sil("u", gains_file=config_path("gains", "u_psma.yaml"), seed=1,
                     executor=executor, sim_config=simulate.SimConfig(t_max=sim_seconds),
                     node_overrides={"controller_node": {"sync_to_odom": sync}}) as trial:
        probe.attach(trial.nodes)
        r = trial.run(timeout=600.0)
    steps = max(1, probe.last_step - probe.first_step)
    cpu_total = probe.cpu_window[1] - probe.cpu_window[0]
    print(f"\n## executor '{executor}', sync_to_odom {str(sync).lower()}: {r.steps} control steps ({r.sim_time:.1f} s sim) in "
          f"{r.wall_time:.1f} s wall (start-up included), lockstep timeouts {r.lockstep_timeouts}")
    print("odom -> track_cmd latency (ms)                 median     p99     max   samples")
    for label, a, b in (("odom published -> track_cmd published", "odom published", "track_cmd published"),
                        ("  odom published -> at controller", "odom published", "odom at controller"),
                        ("  at controller -> track_cmd published", "odom at controller", "track_cmd published"),
                        ("round trip: odom published -> track_cmd at sim", "odom published", "track_cmd at sim")):
        v = probe.intervals(a, b)
        if v:
            print(f"  {label:44s} {statistics.median(v) * 1e3:7.3f} {pct(v, 99) * 1e3:7.3f} "
                  f"{max(v) * 1e3:7.3f} {len(v):8d}")
    print(f"CPU per control step (ms of thread time in the node's callbacks; {steps} steps)")
    named = 0.0
    for name in ("sim", "guidance", "controller", "recorder"):
        named += probe.cpu[name]
        print(f"  {name:12s} {probe.cpu[name] / steps * 1e3:7.3f}   ({probe.calls[name] / steps:.1f} "
              f"callbacks/step)")
    print(f"  {'executor':12s} {(cpu_total - named) / steps * 1e3:7.3f}   (process CPU minus the above)")
    print(f"  {'total':12s} {cpu_total / steps * 1e3:7.3f}   -> {0.01 / (cpu_total / steps):.1f}x "
          f"real time if CPU-bound on one core")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sim-seconds", type=float, default=10.0)
    ap.add_argument("--executors", nargs="+", default=list(EXECUTORS), choices=EXECUTORS)
    ap.add_argument("--sync", nargs="+", default=["true", "false"], choices=["true", "false"],
                    help="controller_node's sync_to_odom: true (params.yaml, the robot) steps on "
                         "the odom of the coming step; false (run_sil's default) on the tick")
    args = ap.parse_args(argv)
    print(f"SIL latency benchmark: U path, {args.sim_seconds:g} s of sim time per executor, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for executor in args.executors:
        for sync in args.sync:
            run(executor, args.sim_seconds, sync == "true")
    return 0


if __name__ == "__main__":
    sys.exit(main())
