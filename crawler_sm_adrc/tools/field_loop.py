"""The field loop in software: excite and record, identify, retune, and check on the "robot".

    crawler_demo --field-loop [--out out/field_loop] [--quick]

The "robot" (``--robot``) is config/plant/field_robot_slow.yaml by default, a plant no gains
were tuned on, with a slow motor board (``--robot field_robot``: a milder one). Through the real
nodes on sim time (sim_node with the robot, controller_node, and excite_node or guidance_node),
recorded by crawler_record's own BagRecorderNode with its default preset:

1. an excitation run (config/excite.yaml as it is, its sequence and limits; open loop in track
   volts by default, ``--excite-mode``) and a
   U-path trial with the shipped gains (config/gains/u_spsma_sim.yaml);
2. crawler_identify on the two bags -> identified.yaml; recovered against true parameters
   (what speeds determine: per-mass drive and damping per track, lag, delay...) with a stated
   tolerance each; the U trial replayed on the identified plant (crawler_identify --validate:
   predicted lateral error and command statistics against the recorded ones);
3. crawler_tune on the identified preset (and samples of its uncertainty, widened for what a
   fit cannot see: ``--plant-widen``, on by default), from the
   controller's default gains (controller_node's gains_file default), for the lateral
   (cross-track) error by default (``--objective``: what the check below measures), once per
   swarm seed (``--swarm-seeds``), keeping the run of the lowest training fitness;
4. the gate (tuning/transfer.py): the retune against the shipped gains on the identified plant
   widened for what a fit cannot see (delay ±1 period, lag x0.5-2, drives ±20 %); when it does
   not beat them there, or the identified plant did not reproduce the trial, one line says so
   and u_recommended.yaml holds the shipped gains (the retune beside it, u_retuned.yaml);
5. on held-out terrain seeds, on the TRUE robot: the default gains against the retuned ones,
   the recommended ones (and the shipped U gains, the tuner's usual start): lateral error over
   the whole run and after first convergence, mean and max, runs finished; the retune judged
   against the shipped gains per seed by the gate's rule.

The recordings run in lock-step (the sim waits for the nodes); the robot runs them in real time,
where a command computed from period k's odom reaches the plant in period k+1. So steps 3-5 judge
the loop as deployed: ``--deploy-latency`` periods (default 1) more delay on the identified plant
(identified_deployed.yaml), and that command latency on the true robot (core/simulate.py's
``command_latency``; 0 judges the loop as it was recorded).

Each step is a function returning a small dataclass (record_step ... held_out_step).
Everything lands in ``--out`` with a summary (field_loop.md). docs/identify.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import time
from pathlib import Path as FilePath
from typing import Sequence

from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE
from crawler_sm_adrc.tuning.fitness import OBJECTIVES

ROBOT = "field_robot_slow"      # config/plant/field_robot_slow.yaml
STALL = 120.0                   # [s] wall without a sim step: the nodes hang (a busy machine only slows them)
CONNECT_TIMEOUT = 600.0         # [s] wall for DDS discovery of the run's nodes
SHIPPED = "config/gains/u_spsma_sim.yaml"
DEFAULT = DEFAULT_GAINS_FILE   # controller_node's gains_file default: the gains a robot runs unless told
#: Tolerance per recovered quantity (relative unless said): 10 % on drive and damping,
#: one control period on lag and delay; the total skid to the terrain's skid_var (its mean over
#: the ground driven on is not the preset's mean); the rest looser (resistance varies ±30 %).
TOLERANCE = {"drive_left_per_mass": 0.10, "drive_right_per_mass": 0.10, "damping_left_per_mass": 0.10,
             "damping_right_per_mass": 0.10, "tau": ("abs", 0.01), "delay_steps": ("abs", 1.0),
             "skid_total": ("abs", 0.03),
             "f": 0.30, "mu_per_J": 0.30, "b": 0.10, "J_per_mass": 0.20}


def sil_record(bag: FilePath, driver: str, *, plant: str = ROBOT, terrain: str = "grass", seed: int = 1,
               gains_file: str = SHIPPED, excite_overrides: dict | None = None, path: str = "u",
               timeout: float | None = None, stall: float = STALL) -> dict:
    """One run through the nodes on sim time (sil's SilStack), recorded into ``bag`` by
    crawler_record's node; returns a summary.

    Lock-step: the sim waits for the nodes, so on a busy machine a run takes what it takes (the
    74 s excitation took 600 s of wall time with the machine-speed loop at 1.4 s). It is ended
    only by ``stall`` wall seconds without a sim step (a hang) or the wall ``timeout`` (none by
    default); a run that ended so raises: a truncated recording is not the loop's.

    driver: 'excite' (excite_node -> cmd_vel, or track_cmd in voltage mode, from rest at the
    origin) or 'guidance' (guidance_node on ``path``, from the paper's start). The run ends 1 s
    of sim time after the driver is done (the excitation's end, or the SIL's end rule).
    """
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.nodes.recorder_node import BagRecorderNode
    from crawler_sm_adrc.sil.config import load_config
    from crawler_sm_adrc.sil.run import SilStack, node_parameters

    if driver not in ("excite", "guidance"):
        raise ValueError(f"driver must be 'excite' or 'guidance', got {driver!r}")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    over = lambda d: [Parameter(k, value=v) for k, v in d.items()]  # noqa: E731
    cfg = load_config(path, gains_file=gains_file, seed=seed, terrain=terrain)
    sc = simulate.SimConfig()
    sim = {"plant": plant}
    spec = None
    if driver == "excite":
        excite = excite_parameters(excite_overrides)
        sim.update(initial_x=0.0, initial_y=0.0, initial_theta=0.0)
        spec = excite_driver(excite, over)
    per_node = node_parameters(cfg, sc, False, {"sim_node": sim})
    wall0 = time.monotonic()
    deadline = None if timeout is None else wall0 + timeout
    stack = SilStack(cfg, sc, per_node, can=False, executor="single", driver=spec,
                     recorder=lambda ctx: BagRecorderNode(context=ctx, parameter_overrides=over(dict(output=str(bag)))))
    try:
        if not stack.spin_until(stack.connected, wall0 + CONNECT_TIMEOUT, 0.01):
            raise TimeoutError(f"nodes did not connect within {CONNECT_TIMEOUT:g} s")
        finished = stack.drive(deadline, tail_steps=100, stall=stall)     # 1 s of zero after the end
        rec = stack.bag_recorder
        summary = dict(bag=str(bag), driver=driver, sim_time=stack.sim.steps / cfg.rate_hz,
                       wall_time=time.monotonic() - wall0,
                       finished=finished, received=rec.received,
                       stop_reason=getattr(stack.driver_node, "stop_reason", ""),
                       watch_events=list(getattr(stack.driver_node, "watch_events", [])))
        rec.stop()
    finally:
        stack.close()
    if not finished:
        why = (f"no sim step for {stall:g} s of wall time" if timeout is None or time.monotonic() < deadline
               else f"the wall-clock limit of {timeout:g} s")
        raise TimeoutError(f"the {driver} run into {bag} ended at {summary['sim_time']:.1f} s of sim time "
                           f"before its end ({why}): the recording is truncated")
    return summary


def excite_parameters(overrides: dict | None = None) -> dict:
    """excite_node's parameters: config/excite.yaml's, then ``overrides``, on sim time."""
    import yaml

    from crawler_sm_adrc.core.params import ros_parameters
    from crawler_sm_adrc.core.resources import config_path

    excite = ros_parameters(yaml.safe_load(config_path("excite.yaml").read_text()), "excite_node")
    # in this process: the node must not end it when the run ends
    excite.update(overrides or {}, use_sim_time=True, exit_when_done=False)
    return excite


def excite_driver(excite: dict, over):
    """excite_node as the run's driver (open loop in voltage mode: no controller behind it)."""
    from crawler_sm_adrc.nodes.excite_node import ExciteNode
    from crawler_sm_adrc.sil.run import Driver

    closed = excite.get("mode") != "voltage"
    return Driver("excite", lambda ctx: ExciteNode(context=ctx, parameter_overrides=over(excite)),
                  done=lambda node: node.state == "done", controller=closed, cmd_vel=closed)


def held_out_trials(plant: str, gains: dict[str, str], seeds: Sequence[int], path: str = "u",
                    terrain: str = "grass", latency: int = 0) -> dict[str, list[dict]]:
    """Core trials of each gain file on ``plant`` (:func:`~crawler_sm_adrc.tuning.transfer.run_rows`):
    lateral error over the whole run and after first convergence (core/metrics.py: from the
    first sample within 5 cm), mean and max, and whether the run finished; ``latency``: the
    loop's command latency (periods)."""
    from crawler_sm_adrc.tuning.transfer import run_rows

    return {label: run_rows(plant, file, seeds, path, terrain, latency=latency)
            for label, file in gains.items()}


def deployed_preset(preset: FilePath, latency: int) -> FilePath:
    """The identified plant as the nodes will run it in real time: ``latency`` periods more of
    command delay than the lock-step recordings showed (a period of loop latency is a period of
    delay, bit for bit: test/core/test_simulate.py), written beside it with its uncertainty."""
    import re

    if latency == 0:
        return preset
    text = preset.read_text()
    found = re.search(r"^delay_steps: (\d+)", text, flags=re.M)
    if found is None:
        raise ValueError(f"{preset}: no delay_steps line to add the deployment latency to")
    delay = int(found.group(1)) + latency
    out = preset.with_name(f"{preset.stem}_deployed.yaml")
    out.write_text(f"# {preset.name} with {latency} period(s) more delay: the nodes' real-time latency "
                   f"over the lock-step recordings (crawler_demo --field-loop --deploy-latency)\n"
                   + text[:found.start()] + f"delay_steps: {delay}" + text[found.end():])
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
    ap.add_argument("--plant-fitness", choices=("mean", "worst"), default="mean",
                    help="how the retune combines its plants (crawler_tune --plant-fitness; default mean)")
    ap.add_argument("--plant-widen", action=argparse.BooleanOptionalAction, default=True,
                    help="retune on the widened plant set (crawler_tune --plant-widen; default: on, "
                         "the retune that transferred to the stand-in robot, docs/identify.md)")
    ap.add_argument("--check-plants", type=int, default=13,
                    help="widened plants of the gate (default 13: the nominal, 6 edges, 6 draws)")
    ap.add_argument("--check-seeds", type=int, default=2, help="terrain seeds of the gate (default 2)")
    ap.add_argument("--deploy-latency", type=_latency, default=1, metavar="PERIODS",
                    help="control periods of latency the nodes add when they run in real time, over "
                         "the lock-step recordings (default 1): the retune and the gate run on the "
                         "identified plant with that much more delay, the held-out check runs the true "
                         "robot with it (0: judge the loop as it was recorded)")
    ap.add_argument("--reuse-recordings", action="store_true",
                    help="identify from the excite and u_trial bags already in --out (a run of the "
                         "same --robot) instead of recording them again: retune settings compared "
                         "on the same data")
    return ap


@dataclasses.dataclass
class Recordings:
    """Step 1: the excitation and the U trial, recorded through the nodes."""

    bags: list[str]
    summary: dict[str, dict]
    seconds: dict[str, float]


@dataclasses.dataclass
class Identified:
    """Step 2: the identified preset, its report, the recovered table and the trial's replay."""

    result: object             # identify.fit.FitResult
    preset: FilePath
    report: FilePath
    recovered: list[dict]
    validation: object         # identify.validate.Validation
    seconds: float


@dataclasses.dataclass
class Retuned:
    """Step 3: one retune per swarm seed, the lowest training fitness kept in ``file``."""

    file: FilePath
    runs: dict[int, FilePath]
    fitness: dict[int, float]
    kept: int
    argv: list[str]
    seconds: float


@dataclasses.dataclass
class Gate:
    """Step 4: the retune against the shipped gains on the identified plant, widened; the
    recommendation written (the retune, or the shipped gains kept) and its one line."""

    verdict: object            # tuning.transfer.Verdict
    cases: dict
    recommended: FilePath
    retune: FilePath           # where the retune is (aside when not recommended)
    line: str
    seconds: float


@dataclasses.dataclass
class HeldOut:
    """Step 5: every gain file on the TRUE robot, held-out seeds; the retune judged per seed."""

    trials: dict[str, list[dict]]
    stats: dict[str, dict]
    on_robot: object           # tuning.transfer.Verdict of the retune against the shipped gains
    seconds: float


def reused_recordings(out: FilePath) -> Recordings:
    """Step 1 skipped: the bags of an earlier run into ``out`` (and their summary, recordings.json)."""
    bags = [out / "excite", out / "u_trial"]
    missing = [str(b) for b in bags if not b.exists()]
    if missing:
        raise FileNotFoundError(f"--reuse-recordings: {', '.join(missing)} not found (run the loop "
                                f"into --out {out} once without it)")
    summary = out / "recordings.json"
    print(f"field loop: reusing the recordings in {out}", file=sys.stderr)
    return Recordings([str(b) for b in bags], json.loads(summary.read_text()) if summary.exists() else {}, {})


def record_step(out: FilePath, robot: str, excite_mode: str) -> Recordings:
    # --quick keeps the whole excitation: a shorter one leaves the U trial (biased: its commands
    # answer the ground) most of the data, and the identification would not be the loop's
    excite = {"mode": excite_mode}   # config/excite.yaml's sequence and limits, as crawler_excite runs it
    bags, summary, seconds = [], {}, {}
    for name, driver in (("excite", "excite"), ("u_trial", "guidance")):
        bag = out / name
        if bag.exists():
            shutil.rmtree(bag)
        summary[name] = sil_record(bag, driver, plant=robot, excite_overrides=excite)
        bags.append(str(bag))
        seconds[f"record {name}"] = summary[name]["wall_time"]
        print(f"field loop: recorded {bag} ({summary[name]['sim_time']:.0f} s sim, "
              f"{summary[name]['wall_time']:.0f} s wall)", file=sys.stderr)
    (out / "recordings.json").write_text(json.dumps(summary, indent=1))
    return Recordings(bags, summary, seconds)


def identify_step(out: FilePath, bags: Sequence[str], robot: str, trial: str) -> Identified:
    from crawler_sm_adrc.core.terrain import load_terrain_params
    from crawler_sm_adrc.identify import validate
    from crawler_sm_adrc.standin import StandinParams, load_robot_params
    from crawler_sm_adrc.tools import identify as identify_tool

    t = time.monotonic()
    result, preset, report = identify_tool.run(bags, out / "identified.yaml", report=out / "identify_report")
    truth = load_robot_params(robot)
    # a stand-in robot has no parameters of the identified family to compare (docs/standin.md)
    table = [] if isinstance(truth, StandinParams) else recovered_table(
        truth, result.params, load_terrain_params("grass").skid_mean)
    validation = validate.validate(trial, preset)      # the trial's own gains, from its bag
    validate.append_to_report(report, validation)
    print(f"field loop: {validation.line()}", file=sys.stderr)
    return Identified(result, preset, report, table, validation, time.monotonic() - t)


def retune_step(out: FilePath, preset: FilePath, args) -> Retuned | None:
    from crawler_sm_adrc.tools import tune as tune_tool

    t = time.monotonic()
    # from the controller's default gains: the retune can only keep or better them on the
    # identified plant (the swarm's first particle)
    argv = ["u", "--plant", str(preset), "--plant-samples", str(args.plant_samples),
            "--terrain-seeds", *map(str, args.terrain_seeds), "--start", DEFAULT,
            "--particles", str(args.particles), "--iterations", str(args.iterations),
            "--objective", args.objective, "--plant-fitness", args.plant_fitness,
            "--quiet"] + (["--plant-widen"] if args.plant_widen else []) + (
                ["--workers", str(args.workers)] if args.workers else [])
    # one retune per swarm seed; the lowest training fitness is kept (it ranks them as held-out
    # ground does, docs/identify.md), which the held-out check below never sees
    runs = {seed: out / f"u_retuned_seed{seed}.yaml" for seed in args.swarm_seeds}
    fitness = {}
    for seed, run in runs.items():
        if tune_tool.main(argv + ["--seed", str(seed), "--output", str(run), "--force"]) != 0:
            print("field loop: crawler_tune failed", file=sys.stderr)
            return None
        fitness[seed] = best_fitness(run.with_suffix(".csv"))
    kept = min(fitness, key=fitness.get)
    tuned = out / "u_retuned.yaml"
    shutil.copyfile(runs[kept], tuned)
    print(f"field loop: retuned for the {args.objective} error ({args.particles} particles x "
          f"{args.iterations} iterations, swarm seeds {args.swarm_seeds}) -> {tuned} (seed {kept})",
          file=sys.stderr)
    return Retuned(tuned, runs, fitness, kept, argv, time.monotonic() - t)


def gate_step(out: FilePath, retuned: Retuned, identified: Identified, deployed: FilePath, args) -> Gate:
    """The retune must beat the shipped gains on the identified plant widened (tuning/transfer.py),
    and the identified plant must reproduce the recorded trial, or the shipped gains are kept."""
    from crawler_sm_adrc.core.resources import config_path
    from crawler_sm_adrc.tuning import transfer

    t = time.monotonic()
    shipped = config_path("gains", "u_spsma_sim.yaml")
    verdict, cases = transfer.check_against(
        retuned.file, shipped, str(deployed), tuned_seeds=args.terrain_seeds, seed=1000,
        plants=args.check_plants, seeds=args.check_seeds, path="u")
    verdict.line = verdict.line.replace(str(shipped), SHIPPED)
    if verdict.recommend and not identified.validation.consistent:
        verdict.recommend = False
        verdict.reasons.append("the identified plant does not reproduce the recorded trial")
        verdict.line = (f"KEEPING {SHIPPED}: the identified plant does not reproduce the recorded trial "
                        f"(identify_report/identify.md, Validation), so the retune's win on it is not trusted")
    recommended = out / "u_recommended.yaml"
    where = transfer.recommend(verdict, retuned.file, shipped, recommended, aside=retuned.file)
    print(f"field loop: {verdict.line}", file=sys.stderr)
    return Gate(verdict, cases, recommended, where, verdict.line, time.monotonic() - t)


def held_out_step(robot: str, retuned: Retuned, gate: Gate, seeds: Sequence[int], latency: int = 0) -> HeldOut:
    from crawler_sm_adrc.core.resources import config_path, resolve
    from crawler_sm_adrc.tuning import transfer

    t = time.monotonic()
    gains = {f"default {FilePath(DEFAULT).stem}": str(resolve(DEFAULT)),
             "shipped u_spsma_sim": str(config_path("gains", "u_spsma_sim.yaml")),
             "pre-tuning u_sma": str(config_path("gains", "u_sma.yaml")), "retuned": str(retuned.file)}
    if len(retuned.runs) > 1:
        gains.update({f"retuned, swarm seed {seed}": str(run) for seed, run in retuned.runs.items()})
    trials = held_out_trials(robot, gains, seeds, latency=latency)
    # the recommendation is one of the two: its runs are theirs
    trials["recommended"] = trials["retuned" if gate.verdict.recommend else "shipped u_spsma_sim"]
    stats = {label: trial_stats(rows) for label, rows in trials.items()}
    on_robot = transfer.judge(transfer.seed_cases(trials["retuned"]),
                              transfer.seed_cases(trials["shipped u_spsma_sim"]),
                              where=f"held-out seeds of the true {robot}", incumbent_name=SHIPPED)
    return HeldOut(trials, stats, on_robot, time.monotonic() - t)


def summary_lines(args, rec: Recordings, ide: Identified, ret: Retuned, gate: Gate, held: HeldOut) -> list[str]:
    from crawler_sm_adrc.tuning import transfer

    md = [f"# Field loop on {args.robot}", "", gate.line, "", "## Recorded (SIL, real nodes, crawler_record)", ""]
    md += [f"- {k}: {v['sim_time']:.0f} s of sim time in {v['wall_time']:.0f} s, "
           f"{v['received']} messages{'; ' + v['stop_reason'] if v['stop_reason'] else ''}"
           for k, v in rec.summary.items()]
    result = ide.result
    md += ["", f"## Identified ({ide.preset.name}): held-out fit v {result.fit_held_out['v']:.1f} %, "
           f"omega {result.fit_held_out['omega']:.1f} %", "",
           "| quantity | truth | identified | error | tolerance | within |", "|---|---|---|---|---|---|"]
    if not ide.recovered:
        md[-2:] = [f"{args.robot} is a robot of another structure than the identified model "
                   "(docs/standin.md): no parameter of it to compare."]
    for r in ide.recovered:
        err = f"{r['error']:+.1%}" if r["relative"] else f"{r['error']:+.4g}"
        md.append(f"| {r['quantity']} | {r['truth']:.5g} | {r['identified']:.5g} | {err} | {r['tolerance']} | "
                  f"{'yes' if r['ok'] else 'NO'} |")
    md += [""] + ide.validation.markdown()[2:]
    md += ["", f"## Retuned ({ret.file.name}): crawler_tune {' '.join(ret.argv)} --seed SEED", "",
           f"The fitness: ITAE of the {args.objective} error (crawler_tune --objective {args.objective}). "
           "Best training fitness per swarm seed: " + ", ".join(f"{k}: {v:.6g}" for k, v in ret.fitness.items())
           + f"; kept: seed {ret.kept}."]
    md += ["", "## Gate: the retune against the shipped gains on the identified plant, widened", "",
           f"{gate.line}. Recommended: {gate.recommended.name}; the retune: {gate.retune.name}. Lateral error "
           "after convergence in cm, each plant over its terrain seeds (mean of means, largest max):", ""]
    md += transfer.case_table(gate.cases)
    base = held.stats[next(iter(held.stats))]
    md += ["", f"## Held-out terrain seeds {args.held_out} on the true robot (U path, grass, "
           f"{args.deploy_latency} period(s) of real-time command latency)", "",
           f"The retune against the shipped gains there, by the gate's rule per seed: {held.on_robot.line}.", "",
           "Lateral error in cm: whole run (the 20 cm start offset included), and after first "
           "convergence (from the first sample within 5 cm, core/metrics.py); max after convergence "
           "as the worst run (the mean of the runs' maxima). Change against the first row.", "",
           "| gains | whole mean | whole max | converged mean | converged max | finished | "
           "whole mean vs default | converged mean vs default |", "|---|---|---|---|---|---|---|---|"]
    for label, s in held.stats.items():
        md.append(f"| {label} | {100 * s['mean_lateral']:.3f} | {100 * s['max_lateral']:.1f} | "
                  f"{100 * s['conv_mean_lateral']:.3f} | {100 * s['conv_max_lateral']:.2f} "
                  f"({100 * s['conv_max_lateral_mean']:.2f}) | {s['finished']}/{s['runs']} | "
                  f"{s['mean_lateral'] / base['mean_lateral'] - 1:+.1%} | "
                  f"{s['conv_mean_lateral'] / base['conv_mean_lateral'] - 1:+.1%} |")
    return md


def _latency(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 10:
        raise argparse.ArgumentTypeError(f"a whole number of control periods 0-10, got {text!r}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    overlap = sorted(set(args.terrain_seeds) & set(args.held_out))
    if overlap:
        ap.error(f"--terrain-seeds {overlap} are also --held-out seeds: the check must be on ground "
                 "the retune never saw")
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.quick:
        args.particles, args.iterations, args.plant_samples, args.held_out = 4, 2, 2, args.held_out[:2]
        args.swarm_seeds, args.terrain_seeds = args.swarm_seeds[:1], args.terrain_seeds[:2]
        args.check_plants, args.check_seeds = 7, 1
    t0 = time.monotonic()
    rec = reused_recordings(out) if args.reuse_recordings else record_step(out, args.robot, args.excite_mode)
    ide = identify_step(out, rec.bags, args.robot, rec.bags[1])
    # the recordings ran in lock-step; the robot will run the nodes in real time
    deployed = deployed_preset(ide.preset, args.deploy_latency)
    ret = retune_step(out, deployed, args)
    if ret is None:
        return 1
    gate = gate_step(out, ret, ide, deployed, args)
    held = held_out_step(args.robot, ret, gate, args.held_out, latency=args.deploy_latency)
    times = {**rec.seconds, "identify and validate": ide.seconds, "retune": ret.seconds, "gate": gate.seconds,
             "held-out check": held.seconds, "total": time.monotonic() - t0}
    md = summary_lines(args, rec, ide, ret, gate, held)
    md += ["", "## Wall times (s)", ""] + [f"- {k}: {v:.0f}" for k, v in times.items()]
    (out / "field_loop.md").write_text("\n".join(md) + "\n")
    (out / "field_loop.json").write_text(json.dumps(dict(
        summary=rec.summary, recovered=ide.recovered, held_out=held.trials, retune_fitness=ret.fitness,
        kept_seed=ret.kept, stats=held.stats, times=times, fit=ide.result.fit_held_out,
        validation=dataclasses.asdict(ide.validation),
        gate=dict(recommend=gate.verdict.recommend, line=gate.line, reasons=gate.verdict.reasons,
                  mean_change=gate.verdict.mean_change, worst_case=gate.verdict.worst_case,
                  max_excess=gate.verdict.max_excess, cases=gate.cases),
        on_robot=dataclasses.asdict(held.on_robot)), indent=1, default=str))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
