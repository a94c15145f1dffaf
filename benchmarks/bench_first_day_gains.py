"""Two directories of *_sim gain files, A against B: path tracking on held-out ground and steps.

For each gain file name present in both directories: the whole U and V paths on held-out terrain
seeds (101.. by default) on a plant preset (default: default.yaml), the mean lateral and position
error after first convergence (tuning.comparison.summarise 'converged') and over the whole run,
and the change B against A; then each set's worst v and omega step over the first-day family's
corners (tuning.family.corners). The numbers of docs/tuning.md, "The shipped gains", come from

    PYTHONPATH=. python benchmarks/bench_first_day_gains.py OLD_DIR config/gains --seeds 10
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.smadrc import stack_gains
from crawler_sm_adrc.core.terrain import load_terrain_params
from crawler_sm_adrc.tuning.comparison import evaluate_sets, summarise
from crawler_sm_adrc.tuning.family import corners, load_family
from crawler_sm_adrc.tuning.step_response import CHANNEL_STEPS, step_check

NAMES = ("u_psma_sim", "u_spsma_sim", "v_psma_sim", "v_spsma_sim")


def machine_speed() -> float:
    t = time.perf_counter()
    sum(range(10_000_000))
    return time.perf_counter() - t


def tracking(dirs, plant: str, seeds, workers: int, names=NAMES):
    print(f"\n## Tracking on plant '{plant}', terrain grass, held-out seeds {seeds[0]}..{seeds[-1]} "
          "(cm, mean over seeds; B vs A in %)\n")
    print("| path | gains | A avg lat conv | B avg lat conv | change | A avg pos conv | B avg pos conv | change "
          "| A avg lat whole | B avg lat whole | change | B reached end |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for path in ("u", "v"):
        sets = {f"{tag}:{n}": load_gains_file(d / f"{n}.yaml") for tag, d in zip("AB", dirs) for n in names}
        trials = evaluate_sets(path, dict(plant=plant), sets, seeds, workers)
        for n in names:
            a, b = summarise(trials[f"A:{n}"], "converged"), summarise(trials[f"B:{n}"], "converged")
            aw, bw = summarise(trials[f"A:{n}"]), summarise(trials[f"B:{n}"])
            cells = []
            for x, y in ((a["mean_lateral"][0], b["mean_lateral"][0]), (a["mean_position"][0], b["mean_position"][0]),
                         (aw["mean_lateral"][0], bw["mean_lateral"][0])):
                cells += [f"{100 * x:.2f}", f"{100 * y:.2f}", f"{100 * (y / x - 1):+.1f} %"]
            print(f"| {path.upper()} | {n} | " + " | ".join(cells) + f" | {bw['done']}/{len(seeds)} |")


def steps(dirs, names=NAMES):
    print("\n## Worst step over the first-day family's corners (% of the step)\n")
    print("| gains | set | v overshoot | v 2nd peak | omega overshoot | omega 2nd peak |")
    print("|---|---|---|---|---|---|")
    cases = corners(load_family("first_day"))
    for tag, d in zip("AB", dirs):
        sets = [load_gains_file(d / f"{n}.yaml") for n in names]
        lin, ang = stack_gains([s[0] for s in sets]), stack_gains([s[1] for s in sets])
        worst = {ch: np.zeros((2, len(names))) for ch in CHANNEL_STEPS}
        for _, plant, terrain in cases:
            for ch, m in step_check(plant, lin, ang, terrain=load_terrain_params(terrain), shape=len(names),
                                    engine="compiled").items():
                worst[ch] = np.maximum(worst[ch], [m.overshoot, m.ringing])
        for j, n in enumerate(names):
            print(f"| {n} | {tag} | " + " | ".join(f"{100 * worst[ch][k, j]:.1f}" for ch in CHANNEL_STEPS
                                                   for k in (0, 1)) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path, help="directory of the A gain files")
    ap.add_argument("b", type=Path, help="directory of the B gain files")
    ap.add_argument("--plant", nargs="+", default=["default"], help="plant presets of the tracking runs")
    ap.add_argument("--seeds", type=int, default=10, help="held-out terrain seeds (default 10)")
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-steps", action="store_true")
    ap.add_argument("--names", nargs="+", default=list(NAMES), choices=NAMES, metavar="NAME",
                    help=f"gain files compared (default: all of {', '.join(NAMES)})")
    args = ap.parse_args()
    print(f"machine speed (sum(range(10_000_000))): {machine_speed():.3f} s")
    t0 = time.perf_counter()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    for plant in args.plant:
        tracking((args.a, args.b), plant, seeds, args.workers, args.names)
    if not args.no_steps:
        steps((args.a, args.b), args.names)
    print(f"\n{time.perf_counter() - t0:.0f} s; machine speed at the end: {machine_speed():.3f} s")


if __name__ == "__main__":
    main()
