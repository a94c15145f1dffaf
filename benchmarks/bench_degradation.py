"""Tracking with a starved controller: guidance slowing and stopping (core/degradation.py).

    python benchmarks/bench_degradation.py [--cases starved busy] [--seeds 1 2]

Two ways of starving controller_node on the U path, through the real nodes (crawler_sm_adrc.sil):

- ``starved``: lock-step sim time, the controller skips its ticks by a pattern from ``--from``
  s on (every 4th period: 25 % missed; every other: 50 %). A skipped period takes no step and
  publishes nothing new; as a motor board holds the last command, sim_node is sent that last
  track_cmd again, so the lock-step goes on at once and the run repeats exactly. The next
  step integrates the periods that passed (core/control_clock.py), and guidance reads the
  missed share on controller/timing as it would from a starved CPU.
- ``busy``: no lock-step, sim time at 2x real time (sim_node publishes /clock at
  ``real_time_factor`` 2), quiet and then beside two busy loops (loadgen.busy_loops): the
  periods missed are whatever this machine's scheduler makes of it.

Per run: mean and max lateral error after convergence (core metrics), the missed share, the
highest guidance level reached and the lowest speed scale. The machine-speed loop is printed
beside the busy runs. Numbers only, no asserts (test/nodes/test_degradation_sil.py asserts the
starved case).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from loadgen import busy_loops, machine_speed  # noqa: E402
from crawler_sm_adrc.core import simulate  # noqa: E402
from crawler_sm_adrc.core.resources import config_path  # noqa: E402
from crawler_sm_adrc.sil.run import prepare_sil  # noqa: E402
from crawler_sm_adrc.sil.starve import starved_run  # noqa: E402

GAINS = str(config_path("gains", "u_spsma.yaml"))


def _show(label: str, r, watch, speed: float | None = None) -> dict:
    conv = r.metrics["converged"] or {}
    row = {"mean": 100 * conv.get("mean_lateral", float("nan")),
           "max": 100 * conv.get("max_lateral", float("nan"))}
    loop = f", machine-speed loop {speed:.2f} s" if speed is not None else ""
    print(f"   {label:28s} after convergence: mean lateral {row['mean']:.2f} cm, max "
          f"{row['max']:.2f} cm; missed {watch.missed_share_run:.0%} of periods; levels "
          f"{'/'.join(watch.levels) or '-'}, lowest v0 scale {watch.lowest_scale:.2f}; "
          f"{'done' if r.done else 'not done'} at {r.sim_time:.1f} s sim{loop}")
    return row


def starved(seeds, start: float) -> None:
    print(f"== starved controller (lock-step, skipped ticks from t = {start:g} s)")
    for seed in seeds:
        rows = {}
        for label, every in (("none skipped", 0), ("every 4th period (25 %)", 4),
                             ("every other period (50 %)", 2)):
            # stopped for good at 50 %: 8 s of it is enough to see the robot stand
            sc = simulate.SimConfig(t_max=start + 8.0) if every == 2 else None
            r, watch = starved_run("u", every, start, gains_file=GAINS, seed=seed, sim_config=sc)
            rows[every] = _show(f"seed {seed}, {label}", r, watch)
        print(f"   seed {seed}: 25 % / quiet mean lateral {rows[4]['mean'] / rows[0]['mean']:.2f}x")


def busy(seeds, rtf: float) -> None:
    from crawler_sm_adrc.sil.starve import Watch
    print(f"== sim time at {rtf:g}x real time, no lock-step, quiet then two busy loops")
    over = {"sim_node": {"lockstep": False, "real_time_factor": rtf},
            "controller_node": {"sync_to_odom": True}}
    for seed in seeds:
        rows = {}
        for loops in (0, 2):
            with busy_loops(loops):
                speed = machine_speed()
                watch = Watch()
                with prepare_sil("u", gains_file=GAINS, seed=seed, node_overrides=over) as trial:
                    watch.attach(trial.nodes)
                    r = trial.run(timeout=None, stall_timeout=60.0)
                rows[loops] = _show(f"seed {seed}, {loops} busy loops", r, watch,
                                    (speed + machine_speed()) / 2)
        print(f"   seed {seed}: loaded / quiet mean lateral {rows[2]['mean'] / rows[0]['mean']:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["starved", "busy"], choices=("starved", "busy"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--from", dest="start", type=float, default=8.0,
                    help="s of sim time before the controller starts skipping")
    ap.add_argument("--rtf", type=float, default=2.0)
    opts = ap.parse_args()
    if "starved" in opts.cases:
        starved(opts.seeds, opts.start)
    if "busy" in opts.cases:
        busy(opts.seeds, opts.rtf)


if __name__ == "__main__":
    main()
