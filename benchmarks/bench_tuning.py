"""Cost of the gain tuning: the paper's size (100 particles x 200 iterations, 14 gains, U path).

Prints, for the swarm fitness (one batched simulation per swarm and seed):
  - wall time per iteration (100 particles), in this process and over a pool of workers,
    measured over a few iterations and extrapolated to 200 (said so in the output);
  - the same work evaluated particle by particle (simulate.run on floats, one robot at a time),
    timed on a few particles and extrapolated, and the ratio;
  - time per control step of the batched loop and where it goes (profile by module), for whoever
    optimises core/simulate.py;
  - with --full, a real 100 x 200 crawler_tune-equivalent run, timed end to end;
  - with --end-to-end K, SPSO 100 x K as crawler_tune runs it, numpy, compiled, and compiled with
    early stopping, in alternating order (--rounds), each beside the machine-speed loop, with the
    fraction of robot-steps early stopping saved and a check that all three give the same history;
  - with --field-day K, the field-day robust retune (8 plant samples x 2 terrain seeds, lateral,
    benchmarks/bench_budget.py's identified plant) per iteration over K iterations, with and
    without early stopping, in this process and over the pool.

    PYTHONPATH=. python benchmarks/bench_tuning.py [--iterations 3] [--workers 2] [--full]
    PYTHONPATH=. python benchmarks/bench_tuning.py --end-to-end 200 --rounds 2 --skip-basic
    PYTHONPATH=. python benchmarks/bench_tuning.py --field-day 20 --skip-basic
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

import numpy as np

from crawler_sm_adrc.tuning.problem import evaluator, make_problem
from crawler_sm_adrc.tuning import ChunkedPoolEvaluator, optimise


def machine_speed() -> float:
    """Seconds for a fixed pure-Python loop (best of 3): this shared machine's speed drifts by
    +-30 % from minute to minute, so timings are printed beside it (0.15 s when it is quiet)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        sum(range(10_000_000))
        best = min(best, time.perf_counter() - t0)
    return best


def swarm(problem, particles, seed=0):
    b = problem.space.bounds
    rng = np.random.default_rng(seed)
    x = b.lower + rng.random((particles, b.dim)) * b.span
    x[0] = problem.init
    return x


def time_calls(fn, x, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), times


def profile_by_module(problem, x):
    prof = cProfile.Profile()
    prof.enable()
    problem.fitness(x)
    prof.disable()
    st = pstats.Stats(prof)
    total = max(st.total_tt, 1e-12)
    groups: dict[str, float] = {}
    for (file, _line, _name), (_cc, _nc, tt, _ct, _callers) in st.stats.items():
        if "crawler_sm_adrc" in file:
            key = file.split("crawler_sm_adrc/")[-1]
        elif "numpy" in file:
            key = "numpy (Python wrappers: clip, where, broadcast...)"
        elif file == "~":
            key = "builtins / numpy C calls"
        else:
            key = "other"
        groups[key] = groups.get(key, 0.0) + tt
    funcs = sorted(((tt, f"{file.split('crawler_sm_adrc/')[-1]}:{name}") for (file, _l, name), (_c, _n, tt, _ct, _cl)
                    in st.stats.items()), reverse=True)[:8]
    return total, sorted(groups.items(), key=lambda kv: -kv[1]), funcs


def timed_run(problem, particles, iterations, early_stop, evaluate=None):
    """(seconds, Result) of one SPSO run as crawler_tune runs it (seed 1, the start particle)."""
    t0 = time.perf_counter()
    res = optimise(None, problem.space.bounds, evaluate=evaluate or problem.fitness, algorithm="spso",
                   particles=particles, iterations=iterations, seed=1, init=problem.init,
                   penalty=2.0 * problem.fitness.penalty, early_stop=early_stop)
    return time.perf_counter() - t0, res


def end_to_end(path, particles, iterations, rounds):
    """Paper-size end to end, three ways, alternating; the machine-speed loop beside each."""
    ways = (("numpy", "numpy", False), ("compiled", "compiled", False),
            ("compiled + early stopping", "compiled", True))
    problems = {engine: make_problem(path, engine=engine, workers=1) for _, engine, _ in ways}
    for p in problems.values():
        p.fitness(np.stack([p.init, p.init]))          # compile / warm outside the timing
    histories = {}
    print(f"\nend to end: SPSO {particles} x {iterations}, path {path}, one process")
    print("| round | engine | s | s / iteration | robot-steps saved | machine speed (s) | load average (1 min) |")
    print("|---|---|---|---|---|---|---|")
    for r in range(1, rounds + 1):
        for name, engine, early in (ways if r % 2 else ways[::-1]):
            speed = machine_speed()
            el, res = timed_run(problems[engine], particles, iterations, early)
            histories.setdefault(name, res.history)
            saved = "-" if res.steps_saved is None else f"{res.steps_saved:.1%}"
            print(f"| {r} | {name} | {el:.1f} | {el / iterations:.3f} | {saved} | {speed:.3f} | "
                  f"{os.getloadavg()[0]:.1f} |", flush=True)
    same = all(np.array_equal(histories["compiled"], h) for k, h in histories.items() if k != "numpy")
    print(f"compiled with and without early stopping: same history bitwise: {same}")


def field_day(particles, iterations, workers):
    """The field-day robust retune per iteration, with and without early stopping."""
    import tempfile
    from pathlib import Path

    from bench_budget import field_day_preset

    robot = str(field_day_preset(Path(tempfile.mkdtemp())))
    problem = make_problem("u", plant=[robot], plant_samples=8, terrain_seeds=(1, 2),
                           objective="lateral", workers=workers)
    problem.fitness(np.stack([problem.init, problem.init]))
    print(f"\nfield-day retune: SPSO {particles} x {iterations}, 8 plant samples x 2 terrain seeds, "
          f"{problem.fitness.engine} engine")
    print(f"every plant of a terrain seed in one batch: "
          f"{getattr(problem.fitness, 'stacked', lambda: False)()}")
    print("| evaluation | s | s / iteration | robot-steps saved | machine speed (s) | load average (1 min) |")
    print("|---|---|---|---|---|---|")
    one = make_problem("u", plant=[robot], plant_samples=8, terrain_seeds=(1, 2), objective="lateral",
                       workers=1)
    cases = [("1 process", one, False), ("1 process, early stopping", one, True)]
    if workers > 1:
        cases += [(f"{workers} workers", problem, False), (f"{workers} workers, early stopping", problem, True)]
    for name, prob, early in cases:
        evaluate, pool = evaluator(prob, particles, early_stop=early)
        try:
            speed = machine_speed()
            el, res = timed_run(prob, particles, iterations, early, evaluate)
        finally:
            if pool is not None:
                pool.close()
        saved = "-" if res.steps_saved is None else f"{res.steps_saved:.1%}"
        print(f"| {name} | {el:.1f} | {el / iterations:.2f} | {saved} | {speed:.3f} | "
              f"{os.getloadavg()[0]:.1f} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--path", default="u")
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=3, help="iterations timed (then extrapolated)")
    ap.add_argument("--target-iterations", type=int, default=200)
    ap.add_argument("--single", type=int, default=4, help="particles timed one by one (extrapolated)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--horizon", default="auto", help="'auto' (start correction + turn) or seconds")
    ap.add_argument("--full", action="store_true", help="also run the real 100 x 200 optimisation")
    ap.add_argument("--end-to-end", type=int, default=0, metavar="K",
                    help="SPSO 100 x K end to end: numpy, compiled, compiled + early stopping")
    ap.add_argument("--rounds", type=int, default=1, help="alternating rounds of --end-to-end")
    ap.add_argument("--field-day", type=int, default=0, metavar="K",
                    help="the field-day robust retune per iteration, K iterations")
    ap.add_argument("--skip-basic", action="store_true", help="only --end-to-end / --field-day")
    args = ap.parse_args(argv)
    if args.end_to_end:
        end_to_end(args.path, args.particles, args.end_to_end, args.rounds)
    if args.field_day:
        field_day(args.particles, args.field_day, args.workers)
    if args.skip_basic:
        return
    horizon = args.horizon if args.horizon == "auto" else float(args.horizon)
    problem = make_problem(args.path, horizon=horizon)
    f = problem.fitness
    P, N = args.particles, args.target_iterations
    steps = round(f.horizon / f.scenario.controller.dt)
    x = swarm(problem, P)
    print(f"path {args.path}, {problem.space.dim} gains, {P} particles, horizon {f.horizon:.2f} s "
          f"({steps} control steps), path length {f.scenario.path.length:.2f} m, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, "
          f"machine speed {machine_speed():.3f} s (fixed Python loop; 0.15 s quiet)")

    rows = []
    f(x[:2])  # warm caches (terrain grid, imports)
    t1, _ = time_calls(f, x, args.iterations)
    rows.append(("1 seed, batched, 1 process (crawler_tune's choice)", t1))
    if args.workers > 1:
        with ChunkedPoolEvaluator(f.terms(), workers=args.workers) as pool:
            pool(x)  # start the workers
            tw, _ = time_calls(pool, x, args.iterations)
        rows.append((f"1 seed, swarm split over {args.workers} workers ({len(pool.chunks(x)[0])} each)", tw))
        f2 = make_problem(args.path, horizon=horizon, terrain_seeds=(1, 2)).fitness
        t2, _ = time_calls(f2, x, args.iterations)
        rows.append(("2 seeds, batched, 1 process", t2))
        with ChunkedPoolEvaluator(f2.terms(), workers=args.workers, chunk_size=P) as pool:
            pool(x)
            t2w, _ = time_calls(pool, x, args.iterations)
        rows.append((f"2 seeds, {args.workers} workers (one seed each)", t2w))
    ts = []
    for i in range(args.single):
        t0 = time.perf_counter()
        f.single(x[i])
        ts.append(time.perf_counter() - t0)
    t_single = float(np.mean(ts)) * P
    rows.append(("particle by particle (floats), 1 process", t_single))

    print(f"\nmeasured: median of {args.iterations} swarm evaluations; particle by particle: mean of "
          f"{args.single} single runs x {P}; both extrapolated to {N} iterations\n")
    print(f"| evaluation | s / iteration | {N} iterations (extrapolated) | vs particle by particle (1 seed) |")
    print("|---|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.2f} | {t * N:.0f} s ({t * N / 60:.1f} min) | {t_single / t:.1f}x |")
    print(f"\nbatched step: {t1 / steps * 1e3:.3f} ms per control step for {P} robots "
          f"({t1 / steps / P * 1e6:.1f} us per robot-step); single robot: "
          f"{np.mean(ts) / steps * 1e6:.1f} us per step")
    for n in (25, 50, 200):
        tn, _ = time_calls(f, swarm(problem, n, seed=1), 1)
        print(f"  {n:4d} robots: {tn / steps * 1e3:.3f} ms per step")

    total, groups, funcs = profile_by_module(problem, x)
    print(f"\nprofile of one {P}-particle evaluation ({total:.2f} s under cProfile), own time by module:")
    for key, tt in groups[:10]:
        print(f"  {100 * tt / total:5.1f} %  {key}")
    print("top functions (own time):")
    for tt, name in funcs:
        print(f"  {100 * tt / total:5.1f} %  {name}")

    if args.full:   # as crawler_tune evaluates (one process for one seed, see tools/tune.py)
        run_problem = make_problem(args.path, horizon=horizon, workers=args.workers)
        evaluate, pool = evaluator(run_problem, P)
        where = "in one process" if pool is None else f"on {args.workers} workers"
        try:
            t0 = time.perf_counter()
            res = optimise(None, problem.space.bounds, evaluate=evaluate, algorithm="spso",
                           particles=P, iterations=N, seed=1, init=problem.init)
            el = time.perf_counter() - t0
        finally:
            if pool is not None:
                pool.close()
        print(f"\nfull run: SPSO {P} x {N} {where}: {el:.0f} s ({el / 60:.1f} min), "
              f"best fitness {res.best_fitness:.4g}; machine speed after: {machine_speed():.3f} s")


if __name__ == "__main__":
    main()
