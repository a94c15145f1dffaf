"""SPSO vs classic PSO vs pyswarms' GlobalBestPSO on the standard test functions.

Five functions (Sphere, Rosenbrock, Rastrigin, Ackley, Griewank) in 10 and 30 dimensions, 30
seeds, every optimiser with 40 particles and the same number of iterations, so the same number
of evaluations: 10 000 in 10-D (250 iterations), 30 000 in 30-D (750 iterations). Printed as a
Markdown table: median and interquartile range of the best value, median iterations to reach
the function's threshold (crawler_sm_adrc.tuning.testfunctions; '-' when fewer than half the
runs reach it), how many runs reached it, and the mean wall time per run.

    PYTHONPATH=. python benchmarks/bench_optimisers.py            # full: about 2 min on 1 core
    PYTHONPATH=. python benchmarks/bench_optimisers.py --quick    # 5 seeds, 1/5 of the budget
    PYTHONPATH=. python benchmarks/bench_optimisers.py --workers 2

pyswarms is a benchmark/test dependency only; it is imported here and nowhere in the package.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from crawler_sm_adrc.tuning import SPSO, Bounds, optimise
from crawler_sm_adrc.tuning.testfunctions import PROBLEMS

PARTICLES = 40
ITERATIONS = {10: 250, 30: 750}
V_FRACTION = 0.2  # our default velocity limit, also given to "pyswarms (matched)"
CLERC = dict(w=0.729, c1=1.494, c2=1.494)

OURS = {
    "SPSO (p_switch 0.5)": SPSO(),
    "SPSO (p_switch 0)": SPSO(p_switch=0.0),
    "PSO (Clerc, constant)": "pso",
    "PSO (inertia 0.9->0.4)": "pso-ldiw",
}
PYSWARMS = ("pyswarms (matched)", "pyswarms (defaults)")
NAMES = tuple(OURS) + PYSWARMS


def _quiet_pyswarms() -> None:
    # pyswarms' Reporter writes report.log in the working directory unless LOG_CFG names a config.
    if "LOG_CFG" not in os.environ:
        path = os.path.join(tempfile.mkdtemp(prefix="bench_pso_"), "log.yaml")
        with open(path, "w") as f:
            f.write("version: 1\ndisable_existing_loggers: false\n"
                    "loggers: {pyswarms: {level: WARNING}}\n")
        os.environ["LOG_CFG"] = path


def _run_pyswarms(name, problem, dim, iterations, seed):
    from pyswarms.single import GlobalBestPSO

    lo, hi = np.full(dim, problem.lower), np.full(dim, problem.upper)
    kwargs = {}
    if name == "pyswarms (matched)":  # same velocity limit, clamp to the wall like ours
        vmax = V_FRACTION * (problem.upper - problem.lower)
        kwargs = dict(velocity_clamp=(-vmax, vmax), bh_strategy="nearest")
    np.random.seed(seed)  # pyswarms draws from numpy's global generator
    opt = GlobalBestPSO(PARTICLES, dim, options=dict(CLERC), bounds=(lo, hi), **kwargs)
    best, _ = opt.optimize(problem, iters=iterations, verbose=False)
    return float(best), np.asarray(opt.cost_history, dtype=float)


def run_one(task):
    """(optimiser, function, D, iterations, seed) -> best value, first iteration at threshold, s."""
    name, fname, dim, iterations, seed = task
    problem = PROBLEMS[fname]
    t0 = time.perf_counter()
    if name in OURS:
        bounds = Bounds(np.full(dim, problem.lower), np.full(dim, problem.upper))
        res = optimise(problem, bounds, algorithm=OURS[name], particles=PARTICLES,
                       iterations=iterations, seed=seed)
        best, history = res.best_fitness, res.history
    else:
        _quiet_pyswarms()
        best, history = _run_pyswarms(name, problem, dim, iterations, seed)
    elapsed = time.perf_counter() - t0
    hit = np.flatnonzero(history <= problem.threshold)
    return best, (int(hit[0]) + 1 if hit.size else np.inf), elapsed


def _fmt(x: float) -> str:
    return "-" if not np.isfinite(x) else (f"{x:.3g}" if x != 0 else "0")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 seeds and 1/5 of the iterations")
    ap.add_argument("--seeds", type=int, default=None, help="number of seeds (default 30)")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    args = ap.parse_args(argv)
    seeds = args.seeds or (5 if args.quick else 30)
    iters = {d: (n // 5 if args.quick else n) for d, n in ITERATIONS.items()}
    _quiet_pyswarms()
    tasks = [(name, f, d, iters[d], s) for d in iters for f in PROBLEMS for name in NAMES
             for s in range(seeds)]
    t0 = time.perf_counter()
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(run_one, tasks, chunksize=seeds))
    else:
        results = [run_one(t) for t in tasks]
    wall = time.perf_counter() - t0
    print(f"{PARTICLES} particles; iterations {iters} (evaluations "
          f"{ {d: PARTICLES * n for d, n in iters.items()} }); {seeds} seeds; "
          f"thresholds { {f: p.threshold for f, p in PROBLEMS.items()} }; wall {wall:.0f} s\n")
    print("| function | D | optimiser | median best | IQR (q25 - q75) | median iters to threshold "
          "| reached | ms/run |")
    print("|---|---|---|---|---|---|---|---|")
    for i in range(0, len(tasks), seeds):
        name, f, d, _, _ = tasks[i]
        best = np.array([r[0] for r in results[i:i + seeds]])
        first = np.array([r[1] for r in results[i:i + seeds]])
        ms = 1e3 * np.mean([r[2] for r in results[i:i + seeds]])
        q25, q50, q75 = np.percentile(best, [25, 50, 75])
        med_first = np.median(first)  # inf (printed '-') when half or more never reach it
        print(f"| {f} | {d} | {name} | {_fmt(q50)} | {_fmt(q25)} - {_fmt(q75)} | "
              f"{_fmt(med_first)} | {int(np.isfinite(first).sum())}/{seeds} | {ms:.0f} |")


if __name__ == "__main__":
    main()
