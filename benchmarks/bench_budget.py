"""Which optimiser reaches the best held-out tracking soonest: SPSO, PSO and CMA-ES on the package's
own tuning problems (the U path, the V path, the field-day robust set).

For each problem, algorithm and swarm seed, one crawler_tune-equivalent run (the problem's fitness,
its start and box, early stopping for the swarms) records the best fitness after every iteration
against the evaluations and the seconds spent; its result is then scored on held-out scenarios:
terrain seeds the run never saw (and, for the field-day set, other plant draws). Writes a CSV of
every iteration, a Markdown table (median over seeds) and a figure (best fitness against
evaluations and against seconds, one panel per problem).

    PYTHONPATH=. python benchmarks/bench_budget.py --out out/budget [--seeds 1 2 3] \
        [--particles 50] [--iterations 20] [--field-iterations 10] [--field-samples 8]
    PYTHONPATH=. python benchmarks/bench_budget.py --out out/budget --report   # table + figure only

The field-day set is 8 samples of an identified plant (``field_robot_slow`` with the uncertainty
a crawler_identify header gives, written by :func:`field_day_preset`) x terrain seeds 1 2,
objective lateral, as the README's retune row runs it.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tuning import optimise
from crawler_sm_adrc.tuning.evolution import optimise_cmaes
from crawler_sm_adrc.tuning.problem import evaluator, make_problem

ALGORITHMS = ("spso", "pso", "cmaes")
#: The identified plant's relative uncertainty (the rel_std lines crawler_identify writes).
FIELD_UNCERTAINTY = {"m": 0.05, "drive_left": 0.06, "drive_right": 0.06, "tau": 0.2, "f": 0.15, "mu": 0.1}
HELD_OUT_SEEDS = (11, 12, 13)


def machine_speed() -> float:
    t0 = time.perf_counter()
    sum(range(10_000_000))
    return time.perf_counter() - t0


def field_day_preset(folder: Path) -> Path:
    """``field_robot_slow`` with rel_std header lines, as an identified preset."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / "field_day_robot.yaml"
    head = "".join(f"#   rel_std {k} {v}\n" for k, v in FIELD_UNCERTAINTY.items())
    out.write_text("# identified (benchmark stand-in)\n" + head
                   + config_path("plant", "field_robot_slow.yaml").read_text())
    return out


def problems(folder: Path, samples: int) -> dict:
    """name -> (training problem kwargs, held-out problem kwargs)."""
    robot = str(field_day_preset(folder))
    field = dict(plant=[robot], plant_samples=samples, objective="lateral")
    return {
        "u": (dict(terrain_seeds=(1,)), dict(terrain_seeds=HELD_OUT_SEEDS)),
        "v": (dict(terrain_seeds=(1,)), dict(terrain_seeds=HELD_OUT_SEEDS)),
        "field": (dict(field, terrain_seeds=(1, 2)),
                  dict(field, terrain_seeds=HELD_OUT_SEEDS, seed=99)),   # other plant draws
    }


def run_one(name, train, held, algorithm, seed, particles, iterations, workers):
    path = "u" if name == "field" else name
    problem = make_problem(path, workers=workers, **train, **({"seed": seed} if name == "field" else {}))
    evaluate, pool = evaluator(problem, particles, early_stop=algorithm != "cmaes")
    rows, t0 = [], time.perf_counter()

    def log(state):
        rows.append((state.iteration, state.evaluations, time.perf_counter() - t0, state.best_fitness,
                     state.steps_saved))
    try:
        common = dict(evaluate=evaluate, callback=log, particles=particles, iterations=iterations,
                      seed=seed, init=problem.init, penalty=2.0 * problem.fitness.penalty)
        if algorithm == "cmaes":
            result = optimise_cmaes(None, problem.space.bounds, **common)
        else:
            result = optimise(None, problem.space.bounds, algorithm=algorithm, early_stop=True, **common)
    finally:
        if pool is not None:
            pool.close()
    held_problem = make_problem(path, workers=1, **held)
    x = np.stack([result.best_position, result.best_position])     # two rows: the batch's sums
    held_fit = float(held_problem.fitness(x)[0])
    return rows, held_fit, result


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--particles", type=int, default=50)
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--field-iterations", type=int, default=10)
    ap.add_argument("--field-samples", type=int, default=8)
    ap.add_argument("--problems", nargs="+", default=["u", "v", "field"])
    ap.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--report", action="store_true", help="only the table and figure of --out")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = args.out / "runs.csv"
    if not args.report:
        specs = problems(args.out, args.field_samples)
        new = not runs.exists()
        with open(runs, "a", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            if new:
                w.writerow(("problem", "algorithm", "seed", "iteration", "evaluations", "seconds",
                            "best_fitness", "steps_saved", "held_out_fitness", "machine_speed_s"))
            for name in args.problems:
                train, held = specs[name]
                its = args.field_iterations if name == "field" else args.iterations
                for seed in args.seeds:
                    for alg in args.algorithms:
                        speed = machine_speed()
                        rows, held_fit, result = run_one(name, train, held, alg, seed, args.particles,
                                                         its, args.workers)
                        for it, ev, sec, best, saved in rows:
                            w.writerow((name, alg, seed, it, ev, f"{sec:.3f}", repr(best),
                                        "" if saved is None else f"{saved:.4f}",
                                        repr(held_fit) if it == rows[-1][0] else "", f"{speed:.3f}"))
                        f.flush()
                        print(f"{name} {alg} seed {seed}: best {result.best_fitness:.4g}, held-out "
                              f"{held_fit:.4g}, {rows[-1][2]:.0f} s (loop {speed:.3f} s)"
                              + (f", {result.steps_saved:.0%} robot-steps saved"
                                 if result.steps_saved is not None else ""), flush=True)
    report(runs, args.out)


def report(runs: Path, out: Path) -> None:
    with open(runs) as f:
        rows = list(csv.DictReader(f))
    table = ["| problem | algorithm | runs | best fitness (median [min, max]) | held-out fitness "
             "(median [min, max]) | s per run (median) | robot-steps saved |",
             "|---|---|---|---|---|---|---|"]
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({r["problem"] for r in rows}, key=["u", "v", "field"].index)
    fig, axes = plt.subplots(2, len(names), figsize=(4.5 * len(names), 7), squeeze=False)
    colours = dict(spso="C0", pso="C1", cmaes="C2")
    for c, name in enumerate(names):
        for alg in ALGORITHMS:
            mine = [r for r in rows if r["problem"] == name and r["algorithm"] == alg]
            if not mine:
                continue
            seeds = sorted({r["seed"] for r in mine})
            last = [[r for r in mine if r["seed"] == s][-1] for s in seeds]
            best = [float(r["best_fitness"]) for r in last]
            held = [float(r["held_out_fitness"]) for r in last if r["held_out_fitness"]]
            secs = [float(r["seconds"]) for r in last]
            saved = [float(r["steps_saved"]) for r in mine if r["steps_saved"]]
            fmt = lambda v: f"{np.median(v):.4g} [{min(v):.4g}, {max(v):.4g}]"  # noqa: E731
            table.append(f"| {name} | {alg} | {len(seeds)} | {fmt(best)} | {fmt(held) if held else '-'} | "
                         f"{np.median(secs):.0f} | {np.mean(saved):.0%} |" if saved else
                         f"| {name} | {alg} | {len(seeds)} | {fmt(best)} | {fmt(held) if held else '-'} | "
                         f"{np.median(secs):.0f} | - |")
            for s in seeds:
                run = [r for r in mine if r["seed"] == s]
                ev = [int(r["evaluations"]) for r in run]
                sec = [float(r["seconds"]) for r in run]
                b = [float(r["best_fitness"]) for r in run]
                label = alg.upper() if s == seeds[0] else None
                axes[0, c].plot(ev, b, color=colours[alg], alpha=0.7, label=label)
                axes[1, c].plot(sec, b, color=colours[alg], alpha=0.7, label=label)
        axes[0, c].set_title({"u": "U path", "v": "V path", "field": "field-day robust set"}[name])
        axes[0, c].set_xlabel("evaluations")
        axes[1, c].set_xlabel("seconds (this machine, shared)")
        for r in (0, 1):
            axes[r, c].set_yscale("log")
            axes[r, c].set_ylabel("best fitness")
            axes[r, c].legend()
    fig.tight_layout()
    fig.savefig(out / "budget.png", dpi=90)
    (out / "budget.md").write_text("\n".join(table) + "\n")
    print("\n".join(table))


if __name__ == "__main__":
    main()
