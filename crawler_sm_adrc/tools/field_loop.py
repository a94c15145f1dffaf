"""The field loop in software: excite and record, identify, retune, and check on the "robot".

    crawler_demo --field-loop [--out out/field_loop] [--quick]

The "robot" (``--robot``) is config/plant/field_robot_slow.yaml by default, a plant no gains
were tuned on, with a slow motor board (``--robot field_robot``: a milder one). Through the real
nodes on sim time (sim_node with the robot, controller_node, and excite_node or guidance_node),
recorded by crawler_record's own Recorder node with its default preset:

1. an excitation run (config/excite.yaml's sequence; open loop in track volts by default) and a
   U-path trial with the shipped gains (config/gains/u_spsma_sim.yaml);
2. crawler_identify on the two bags -> identified.yaml; recovered against true parameters
   (what speeds determine: per-mass drive and damping per track, lag, delay...) with a stated
   tolerance each;
3. crawler_tune on the identified preset (and samples of its uncertainty), from the
   controller's default gains (controller_node's gains_file default), for the lateral
   (cross-track) error by default (``--objective``: what the check below measures), once per
   swarm seed (``--swarm-seeds``), keeping the run of the lowest training fitness;
4. on held-out terrain seeds, on the TRUE robot: the default gains against the retuned ones
   (and the shipped U gains, the tuner's usual start): lateral error over the whole run and
   after first convergence, mean and max, runs finished.

Everything lands in ``--out`` with a summary (field_loop.md). docs/identify.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import uuid
from pathlib import Path as FilePath
from typing import Sequence

from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE
from crawler_sm_adrc.tuning.fitness import OBJECTIVES

ROBOT = "field_robot_slow"      # config/plant/field_robot_slow.yaml
SHIPPED = "config/gains/u_spsma_sim.yaml"
DEFAULT = DEFAULT_GAINS_FILE   # controller_node's gains_file default: the gains a robot runs unless told
#: Tolerance per recovered quantity (relative unless said): the issue's 10 % on drive and damping,
#: one control period on lag and delay; the total skid to the terrain's skid_var (its mean over
#: the ground driven on is not the preset's mean); the rest looser (resistance varies ±30 %).
TOLERANCE = {"drive_left_per_mass": 0.10, "drive_right_per_mass": 0.10, "damping_left_per_mass": 0.10,
             "damping_right_per_mass": 0.10, "tau": ("abs", 0.01), "delay_steps": ("abs", 1.0),
             "skid_total": ("abs", 0.03),
             "f": 0.30, "mu_per_J": 0.30, "b": 0.10, "J_per_mass": 0.20}


def sil_record(bag: FilePath, driver: str, *, plant: str = ROBOT, terrain: str = "grass", seed: int = 1,
               gains_file: str = SHIPPED, excite_overrides: dict | None = None, path: str = "u",
               timeout: float = 600.0) -> dict:
    """One run through the nodes on sim time, recorded into ``bag``; returns a summary.

    driver: 'excite' (excite_node -> cmd_vel) or 'guidance' (guidance_node on ``path``).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.core.resources import config_path
    from crawler_sm_adrc.nodes.base import shutdown_node
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.sim_node import SimNode
    from crawler_sm_adrc.nodes.recorder_node import Recorder
    from crawler_sm_adrc.interfaces import resolve_path_file

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    over = lambda d: [Parameter(k, value=v) for k, v in d.items()]  # noqa: E731
    if driver == "guidance":
        sc = simulate.make_scenario(path)
        x0, y0, th0 = simulate.start_pose(sc)
    elif driver == "excite":
        x0, y0, th0 = 0.0, 0.0, 0.0
    else:
        raise ValueError(f"driver must be 'excite' or 'guidance', got {driver!r}")
    ns = f"/field_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    context = Context()
    rclpy.init(context=context, args=["crawler_field_loop", "--ros-args", "--params-file",
                                      str(config_path("params.yaml")), "-r", f"__ns:={ns}",
                                      "-r", f"/clock:={ns}/clock", "-r", f"/diagnostics:={ns}/diagnostics"])
    nodes, executor = [], None
    wall0 = time.monotonic()
    try:
        sim = SimNode(context=context, autostart=False, parameter_overrides=over(dict(
            use_sim_time=True, plant=plant,
            terrain=terrain, terrain_seed=seed, sensor_seed=seed, publish_clock=True, lockstep=True,
            real_time_factor=0.0, dt=0.01, initial_x=x0, initial_y=y0, initial_theta=th0)))
        nodes.append(sim)
        excite = {}
        if driver == "excite":
            import yaml

            from crawler_sm_adrc.core.params import ros_parameters

            excite = ros_parameters(yaml.safe_load(config_path("excite.yaml").read_text()), "excite_node")
            excite.update(excite_overrides or {}, use_sim_time=True)
        if excite.get("mode") != "voltage":      # open loop: excite_node alone sends track_cmd
            nodes.append(ControllerNode(context=context, parameter_overrides=over(dict(
                use_sim_time=True, sync_to_odom=False, gains_file=gains_file))))
        if driver == "excite":
            from crawler_sm_adrc.nodes.excite_node import ExciteNode

            drv = ExciteNode(context=context, parameter_overrides=over(excite))
            finished = lambda: drv.state == "done"  # noqa: E731
        else:
            from crawler_sm_adrc.nodes.guidance_node import GuidanceNode

            drv = GuidanceNode(context=context, parameter_overrides=over(dict(
                use_sim_time=True, path_file=str(resolve_path_file(path)))))
            finished = lambda: drv._state == "goal reached"  # noqa: E731
        nodes.append(drv)
        rec = Recorder(context=context, parameter_overrides=over(dict(output=str(bag))))
        nodes.append(rec)
        executor = SingleThreadedExecutor(context=context)
        for n in nodes:
            executor.add_node(n)
        wanted = {rec.resolve_topic_name(t) for t in ("odom", "ground_truth", "track_cmd", "joint_states",
                                                       "cmd_vel")}
        deadline = wall0 + timeout
        while not (wanted - ({rec.resolve_topic_name("cmd_vel")} if excite.get("mode") == "voltage" else set())
                   <= set(rec._subs) and sim.count_subscribers("odom") >= len(nodes) - 1
                   and sim.count_publishers("track_cmd") >= 1):
            if time.monotonic() > deadline:
                raise TimeoutError(f"nodes did not connect within {timeout:g} s (recording {sorted(rec._subs)})")
            executor.spin_once(timeout_sec=0.01)
        sim.start()
        done_at = None
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if done_at is None and finished():
                done_at = sim.steps
            if done_at is not None and sim.steps - done_at >= 100:    # 1 s of zero after the end
                break
        sim.stop()
        for _ in range(50):
            executor.spin_once(timeout_sec=0.005)
        summary = dict(bag=str(bag), driver=driver, sim_time=sim.steps * 0.01, wall_time=time.monotonic() - wall0,
                       finished=done_at is not None, received=rec.received,
                       stop_reason=getattr(drv, "stop_reason", ""))
        rec.stop()
    finally:
        if executor is not None:
            for n in reversed(nodes):
                executor.remove_node(n)
        for n in reversed(nodes):
            shutdown_node(n)
        if executor is not None:
            executor.shutdown()
        context.try_shutdown()
    return summary


def held_out_trials(plant: str, gains: dict[str, str], seeds: Sequence[int], path: str = "u",
                    terrain: str = "grass") -> dict[str, list[dict]]:
    """Core trials of each gain file on ``plant``: lateral error over the whole run and after
    first convergence (core/metrics.py: from the first sample within 5 cm), mean and max, and
    whether the run finished."""
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.core.gainfile import load_gains_file

    sc = simulate.make_scenario(path, plant=plant, terrain=terrain)
    out = {}
    for label, file in gains.items():
        lin, ang = load_gains_file(file)
        rows = []
        for s in seeds:
            r = simulate.run(sc, lin, ang, terrain_seed=s, sensor_seed=s)
            w, c = r.metrics["whole"], r.metrics["converged"]
            rows.append(dict(seed=s, mean_lateral=w["mean_lateral"], max_lateral=w["max_lateral"],
                             conv_mean_lateral=c["mean_lateral"] if c else float("nan"),
                             conv_max_lateral=c["max_lateral"] if c else float("nan"),
                             converge_time=r.metrics["converge_time"], done=bool(r.done)))
        out[label] = rows
    return out


def trial_stats(rows: Sequence[dict]) -> dict:
    """Over the held-out runs: means of the per-run means, the worst and the mean of the
    per-run maxima, for the whole run and after convergence; runs finished."""
    import numpy as np

    col = lambda k: np.array([r[k] for r in rows], float)  # noqa: E731
    return dict(mean_lateral=float(col("mean_lateral").mean()), max_lateral=float(col("max_lateral").max()),
                conv_mean_lateral=float(np.nanmean(col("conv_mean_lateral"))),
                conv_max_lateral=float(np.nanmax(col("conv_max_lateral"))),
                conv_max_lateral_mean=float(np.nanmean(col("conv_max_lateral"))),
                converged=int(np.isfinite(col("conv_mean_lateral")).sum()),
                finished=sum(r["done"] for r in rows), runs=len(rows))


def recovered_table(truth, identified, terrain_skid: float) -> list[dict]:
    from crawler_sm_adrc.identify.fit import per_mass

    a, b = per_mass(truth, terrain_skid), per_mass(identified, terrain_skid)
    rows = []
    for k, tol in TOLERANCE.items():
        if isinstance(tol, tuple):
            err, ok, shown = b[k] - a[k], abs(b[k] - a[k]) <= tol[1] + 1e-12, f"± {tol[1]:g}"
        else:
            err = (b[k] - a[k]) / a[k] if a[k] else float("nan")
            ok, shown = abs(err) <= tol, f"± {tol:.0%}"
        rows.append(dict(quantity=k, truth=a[k], identified=b[k], error=err, tolerance=shown, ok=bool(ok),
                         relative=not isinstance(tol, tuple)))
    return rows


def best_fitness(history_csv: FilePath) -> float:
    """The final best fitness of a crawler_tune run, from the history it writes beside its gains."""
    import csv

    with open(history_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{history_csv}: no iteration recorded")
    return float(rows[-1]["best_fitness"])


def _parser():
    ap = argparse.ArgumentParser(prog="crawler_demo --field-loop", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/field_loop", help="output directory (default: out/field_loop)")
    ap.add_argument("--robot", default=ROBOT,
                    help=f"the plant preset standing in for the robot: a name under config/plant/ or a "
                         f"YAML file (default: {ROBOT}), or a robot of another structure than the "
                         f"identified model (config/standin/*.yaml, docs/standin.md); never a tuning "
                         f"target, only the truth")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: the same recordings and identification, a tiny swarm, 2 held-out "
                         "seeds (the retune is not a result)")
    ap.add_argument("--particles", type=int, default=100, help="the retune's swarm (default 100)")
    ap.add_argument("--iterations", type=int, default=100, help="the retune's iterations (default 100)")
    ap.add_argument("--plant-samples", type=int, default=4)
    ap.add_argument("--terrain-seeds", type=int, nargs="+", default=[1, 2, 3, 4], metavar="SEED",
                    help="the retune's grounds (default 1 2 3 4; never the --held-out seeds)")
    ap.add_argument("--swarm-seeds", type=int, nargs="+", default=[1, 2, 3], metavar="SEED",
                    help="one retune per seed; the lowest training fitness is kept (default 1 2 3)")
    ap.add_argument("--held-out", type=int, nargs="+", default=list(range(101, 111)), metavar="SEED")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--objective", choices=OBJECTIVES, default="lateral",
                    help="the error the retune's fitness integrates: lateral (cross-track, what the "
                         "held-out check measures; default) or position (the paper's)")
    ap.add_argument("--excite-mode", choices=("voltage", "reference"), default="voltage",
                    help="excitation open loop (track volts, default) or closed loop (speed references)")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    overlap = sorted(set(args.terrain_seeds) & set(args.held_out))
    if overlap:
        ap.error(f"--terrain-seeds {overlap} are also --held-out seeds: the check must be on ground "
                 "the retune never saw")
    from crawler_sm_adrc.core.resources import config_path, resolve
    from crawler_sm_adrc.core.terrain import load_terrain_params
    from crawler_sm_adrc.standin import StandinParams, load_robot_params
    from crawler_sm_adrc.tools import identify as identify_tool
    from crawler_sm_adrc.tools import tune as tune_tool

    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.quick:
        args.particles, args.iterations, args.plant_samples, args.held_out = 4, 2, 2, args.held_out[:2]
        args.swarm_seeds, args.terrain_seeds = args.swarm_seeds[:1], args.terrain_seeds[:2]
    times, summary = {}, {}
    # --quick keeps the whole excitation: a shorter one leaves the U trial (biased: its commands
    # answer the ground) most of the data, and the identification would not be the loop's
    excite = {}
    if args.excite_mode == "voltage":
        excite.update(mode="voltage", rate_hz=100.0, uv_amp=4.0, uw_amp=4.0, max_speed=0.8, max_turn_rate=1.5)
    t0 = time.monotonic()
    bags = []
    for name, driver in (("excite", "excite"), ("u_trial", "guidance")):
        bag = out / name
        if bag.exists():
            shutil.rmtree(bag)
        summary[name] = sil_record(bag, driver, plant=args.robot, excite_overrides=excite)
        bags.append(str(bag))
        times[f"record {name}"] = summary[name]["wall_time"]
        print(f"field loop: recorded {bag} ({summary[name]['sim_time']:.0f} s sim, "
              f"{summary[name]['wall_time']:.0f} s wall)", file=sys.stderr)
    t = time.monotonic()
    result, preset, report = identify_tool.run(bags, out / "identified.yaml", report=out / "identify_report")
    times["identify"] = time.monotonic() - t
    truth = load_robot_params(args.robot)
    # a stand-in robot has no parameters of the identified family to compare (docs/standin.md)
    table = [] if isinstance(truth, StandinParams) else recovered_table(
        truth, result.params, load_terrain_params("grass").skid_mean)
    t = time.monotonic()
    tuned = out / "u_retuned.yaml"
    # from the controller's default gains: the retune can only keep or better them on the
    # identified plant (the swarm's first particle)
    tune_argv = ["u", "--plant", str(preset), "--plant-samples", str(args.plant_samples),
                 "--terrain-seeds", *map(str, args.terrain_seeds), "--start", DEFAULT,
                 "--particles", str(args.particles), "--iterations", str(args.iterations),
                 "--objective", args.objective,
                 "--quiet"] + (["--workers", str(args.workers)] if args.workers else [])
    # one retune per swarm seed; the lowest training fitness is kept (it ranks them as held-out
    # ground does, docs/identify.md), which the held-out check below never sees
    runs = {seed: out / f"u_retuned_seed{seed}.yaml" for seed in args.swarm_seeds}
    fitness = {}
    for seed, run in runs.items():
        if tune_tool.main(tune_argv + ["--seed", str(seed), "--output", str(run), "--force"]) != 0:
            print("field loop: crawler_tune failed", file=sys.stderr)
            return 1
        fitness[seed] = best_fitness(run.with_suffix(".csv"))
    kept = min(fitness, key=fitness.get)
    shutil.copyfile(runs[kept], tuned)
    times["retune"] = time.monotonic() - t
    print(f"field loop: retuned for the {args.objective} error ({args.particles} particles x "
          f"{args.iterations} iterations, swarm seeds {args.swarm_seeds}) -> {tuned} (seed {kept})",
          file=sys.stderr)
    gains = {f"default {FilePath(DEFAULT).stem}": str(resolve(DEFAULT)),
             "shipped u_spsma_sim": str(config_path("gains", "u_spsma_sim.yaml")),
             "pre-tuning u_sma": str(config_path("gains", "u_sma.yaml")), "retuned": str(tuned)}
    if len(runs) > 1:
        gains.update({f"retuned, swarm seed {seed}": str(run) for seed, run in runs.items()})
    trials = held_out_trials(args.robot, gains, args.held_out)
    stats = {label: trial_stats(rows) for label, rows in trials.items()}
    times["total"] = time.monotonic() - t0
    md = [f"# Field loop on {args.robot}", "", "## Recorded (SIL, real nodes, crawler_record)", ""]
    md += [f"- {k}: {v['sim_time']:.0f} s of sim time in {v['wall_time']:.0f} s, "
           f"{v['received']} messages{'; ' + v['stop_reason'] if v['stop_reason'] else ''}" for k, v in summary.items()]
    md += ["", f"## Identified ({preset.name}): held-out fit v {result.fit_held_out['v']:.1f} %, "
           f"omega {result.fit_held_out['omega']:.1f} %", "",
           "| quantity | truth | identified | error | tolerance | within |", "|---|---|---|---|---|---|"]
    if not table:
        md[-2:] = [f"{args.robot} is a robot of another structure than the identified model "
                   "(docs/standin.md): no parameter of it to compare."]
    for r in table:
        err = f"{r['error']:+.1%}" if r["relative"] else f"{r['error']:+.4g}"
        md.append(f"| {r['quantity']} | {r['truth']:.5g} | {r['identified']:.5g} | {err} | {r['tolerance']} | "
                  f"{'yes' if r['ok'] else 'NO'} |")
    base = stats[next(iter(stats))]
    md += ["", f"## Retuned ({tuned.name}): crawler_tune {' '.join(tune_argv)} --seed SEED", "",
           f"The fitness: ITAE of the {args.objective} error (crawler_tune --objective {args.objective}). "
           "Best training fitness per swarm seed: " + ", ".join(f"{k}: {v:.6g}" for k, v in fitness.items())
           + f"; kept: seed {kept}."]
    md += ["", f"## Held-out terrain seeds {args.held_out} on the true robot (U path, grass)", "",
           "Lateral error in cm: whole run (the 20 cm start offset included), and after first "
           "convergence (from the first sample within 5 cm, core/metrics.py); max after convergence "
           "as the worst run (the mean of the runs' maxima). Change against the first row.", "",
           "| gains | whole mean | whole max | converged mean | converged max | finished | "
           "whole mean vs default | converged mean vs default |", "|---|---|---|---|---|---|---|---|"]
    for label, s in stats.items():
        md.append(f"| {label} | {100 * s['mean_lateral']:.3f} | {100 * s['max_lateral']:.1f} | "
                  f"{100 * s['conv_mean_lateral']:.3f} | {100 * s['conv_max_lateral']:.2f} "
                  f"({100 * s['conv_max_lateral_mean']:.2f}) | {s['finished']}/{s['runs']} | "
                  f"{s['mean_lateral'] / base['mean_lateral'] - 1:+.1%} | "
                  f"{s['conv_mean_lateral'] / base['conv_mean_lateral'] - 1:+.1%} |")
    md += ["", "## Wall times (s)", ""] + [f"- {k}: {v:.0f}" for k, v in times.items()]
    (out / "field_loop.md").write_text("\n".join(md) + "\n")
    (out / "field_loop.json").write_text(json.dumps(dict(summary=summary, recovered=table, held_out=trials,
                                                         retune_fitness=fitness, kept_seed=kept,
                                                         stats=stats, times=times,
                                                         fit=result.fit_held_out), indent=1, default=str))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
