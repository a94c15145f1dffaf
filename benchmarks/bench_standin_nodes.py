"""Two gain files through the real nodes on a stand-in robot, quiet and beside busy loops.

    python benchmarks/bench_standin_nodes.py --gains RETUNED.yaml [--incumbent SHIPPED.yaml]
        [--robot config/standin/heavy_slow.yaml] [--seeds 101 ... 110] [--rtf 2] [--loops 0 2]

The field loop's test on the robot (tuning/transfer.py's rule: no seed's mean lateral error
after convergence more than 5 % above the incumbent's, no max more than 1 cm above, the mean
over the seeds at least 15 % lower), run through sim_node, guidance_node and controller_node
over DDS, as on the robot: no lock-step, sim time at ``--rtf`` x real time (sim_node's /clock),
controller_node synced to odom; once on a quiet machine and once beside ``--loops`` busy loops
(loadgen.busy_loops), where the periods the controller misses are whatever this machine's
scheduler makes of it. The core simulator's version of the same test is transfer.run_rows.

Per seed and gain file: mean and max lateral error after convergence (cm), the share of control
periods missed; per load: the rule's verdict. The machine-speed loop is printed beside each
load. Numbers only, no asserts. Without ``--gains``: the controller's default gains
(v_spsma_sim, the field loop's retune start) against the shipped U gains.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from loadgen import busy_loops, machine_speed  # noqa: E402
from crawler_sm_adrc.core.resources import config_path  # noqa: E402
from crawler_sm_adrc.sil.run import prepare_sil  # noqa: E402
from crawler_sm_adrc.sil.starve import Watch  # noqa: E402
from crawler_sm_adrc.tuning import transfer  # noqa: E402

ROBOT = "config/standin/heavy_slow.yaml"


def run_row(gains: str, robot: str, seed: int, rtf: float) -> dict:
    """One U trial through the nodes: the row transfer.judge takes, and the missed share."""
    over = {"sim_node": {"plant": robot, "lockstep": False, "real_time_factor": rtf},
            "controller_node": {"sync_to_odom": True}}
    watch = Watch()
    with prepare_sil("u", gains_file=gains, seed=seed, node_overrides=over) as trial:
        watch.attach(trial.nodes)
        r = trial.run(timeout=None, stall_timeout=60.0)
    c = r.metrics["converged"]
    return dict(seed=seed, conv_mean_lateral=c["mean_lateral"] if c else float("nan"),
                conv_max_lateral=c["max_lateral"] if c else float("nan"), done=bool(r.done),
                missed=watch.missed_share_run)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gains", default=str(config_path("gains", "v_spsma_sim.yaml")))
    ap.add_argument("--incumbent", default=str(config_path("gains", "u_spsma_sim.yaml")))
    ap.add_argument("--robot", default=ROBOT)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(101, 111)))
    ap.add_argument("--rtf", type=float, default=2.0)
    ap.add_argument("--loops", type=int, nargs="+", default=[0, 2])
    opts = ap.parse_args(argv)
    print(f"{opts.gains} against {opts.incumbent} on {opts.robot}, U path, through the nodes at "
          f"{opts.rtf:g}x real time", flush=True)
    for loops in opts.loops:
        with busy_loops(loops):
            before = machine_speed()
            rows = {"gains": [], "incumbent": []}
            for seed in opts.seeds:
                for key in rows:
                    rows[key].append(run_row(getattr(opts, key), opts.robot, seed, opts.rtf))
                a, b = rows["gains"][-1], rows["incumbent"][-1]
                print(f"   {loops} busy loops, seed {seed}: incumbent {100 * b['conv_mean_lateral']:.3f} / "
                      f"{100 * b['conv_max_lateral']:.2f} cm (missed {b['missed']:.0%}), gains "
                      f"{100 * a['conv_mean_lateral']:.3f} / {100 * a['conv_max_lateral']:.2f} cm "
                      f"(missed {a['missed']:.0%})", flush=True)
            after = machine_speed()
        verdict = transfer.judge(transfer.seed_cases(rows["gains"]), transfer.seed_cases(rows["incumbent"]),
                                 where="seeds through the nodes", incumbent_name=Path(opts.incumbent).name)
        print(f"== {loops} busy loops (machine-speed loop {before:.2f} s before, {after:.2f} s after): "
              f"{verdict.line}", flush=True)


if __name__ == "__main__":
    main()
