"""Tuning on a Dask cluster (`crawler_tune --cluster`) against this process, measured here.

Prints, with the machine-speed loop beside every row:
  - time per robot-step (one control step of one simulated robot) of a swarm evaluation, U path,
    100 particles, for 1, 2 and 16 scenarios (terrain seeds: the tasks of a robust retuning over
    plants x seeds are the same shape), in this process and on a cluster of 2 workers;
  - the paper-size run (SPSO, 100 particles x 200 iterations, 14 gains, U) in this process and on
    the cluster, as crawler_tune runs it: timed over --iterations and extrapolated, or with --full
    end to end; both must end at the same best fitness, bitwise.

The cluster is two worker processes on 127.0.0.1 started here (tuning.cluster.LocalCluster:
the `dask scheduler` / `dask worker` commands a cluster of machines runs), or --cluster ADDRESS.
On this 2-core machine 2 workers can at best halve the wall time of work that splits in 2 tasks.

    PYTHONPATH=. python benchmarks/bench_cluster.py [--iterations 5] [--full] [--cluster ADDRESS]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from crawler_sm_adrc.tuning.problem import MIN_CHUNK, evaluator, make_problem  # noqa: E402
from crawler_sm_adrc.tuning import optimise  # noqa: E402
from crawler_sm_adrc.tuning.cluster import ClusterEvaluator, LocalCluster  # noqa: E402

from bench_tuning import machine_speed, swarm  # noqa: E402 (this folder's: one speed loop, one swarm)


def interleaved(fns, x, repeats):
    """Median seconds per call of each fn, timed in rounds (one call of each per round), and the
    median machine speed of the rounds: the machine's drift then falls on every row alike."""
    for fn in fns:
        fn(x)   # warm: a worker's first evaluation imports and fills caches (~1 s)
    times, speeds = [[] for _ in fns], []
    for _ in range(repeats):
        speeds.append(machine_speed())
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn(x)
            times[i].append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in times], float(np.median(speeds))


def paper_run(problem, iterations, particles=100):
    """SPSO as crawler_tune runs it; (wall s, Result)."""
    evaluate, pool = evaluator(problem, particles)
    try:
        t0 = time.perf_counter()
        res = optimise(None, problem.space.bounds, evaluate=evaluate, algorithm="spso", particles=particles,
                       iterations=iterations, seed=1, init=problem.init, penalty=2.0 * problem.fitness.penalty)
        return time.perf_counter() - t0, res
    finally:
        if pool is not None:
            pool.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3, help="rounds timed, one evaluation of each row per round")
    ap.add_argument("--iterations", type=int, default=5, help="iterations of the paper-size run timed, "
                    "then extrapolated to 200 (--full: all 200)")
    ap.add_argument("--full", action="store_true", help="run the paper-size runs end to end (200 iterations)")
    ap.add_argument("--scenarios", type=int, nargs="+", default=[1, 2, 16])
    ap.add_argument("--cluster", default=None, help="a running scheduler's address (default: start 2 "
                    "local workers)")
    args = ap.parse_args(argv)
    P, N = args.particles, 200
    print(f"machine speed (sum(range(1e7)), best of 3): {machine_speed():.3f} s (0.15 s quiet); "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    local = None
    t0 = time.perf_counter()
    if args.cluster is None:
        local = LocalCluster(workers=2)
        address = local.address
        print(f"local cluster: scheduler and 2 workers on 127.0.0.1 up in {time.perf_counter() - t0:.1f} s")
    else:
        address = args.cluster
    try:
        print(f"\n| scenarios x particles | where | s / evaluation | us / robot-step | machine speed, median of the rounds (s) |")
        print("|---|---|---|---|---|")
        for n in args.scenarios:
            problem = make_problem("u", terrain_seeds=tuple(range(1, n + 1)), workers=1)
            f = problem.fitness
            x = swarm(problem, P)
            robot_steps = n * P * round(f.horizon / f.scenario.controller.dt)
            rows = [("this process", f)]
            cl = ClusterEvaluator(f.terms(), address, min_chunk=MIN_CHUNK)   # as crawler_tune --cluster
            rows.append((f"cluster, {cl.workers} workers, {len(cl.tasks(x)[1])} tasks", cl))
            if n == 1:
                half = ClusterEvaluator(f.terms(), cl.cluster, chunk_size=P // 2)
                rows.append((f"cluster, {cl.workers} workers, swarm in 2 chunks of {P // 2}", half))
            times, speed = interleaved([fn for _, fn in rows], x, args.repeats)
            for (where, _), t in zip(rows, times):
                print(f"| {n} x {P} | {where} | {t:.2f} | {t / robot_steps * 1e6:.2f} | {speed:.3f} |", flush=True)
            if n == 1:
                half.close()
            cl.close()

        iters = N if args.full else args.iterations
        what = "end to end" if args.full else f"{iters} iterations timed, x {N / iters:g} for {N}"
        print(f"\npaper-size run, SPSO {P} x {N}, U, 1 terrain seed ({what}):\n")
        print("| where | wall time for 200 iterations (s) | best fitness | machine speed before / after (s) |")
        print("|---|---|---|---|")
        best = {}
        for where, cluster in (("this process (crawler_tune)", None), ("cluster, 2 workers (crawler_tune --cluster)", address)):
            problem = make_problem("u", workers=1, cluster=cluster)
            s0 = machine_speed()
            el, res = paper_run(problem, iters, P)
            best[where] = (res.best_fitness, tuple(res.history))
            print(f"| {where} | {el * N / iters:.0f} | {res.best_fitness!r} | {s0:.3f} / {machine_speed():.3f} |",
                  flush=True)
        same = len(set(best.values())) == 1
        print(f"\nbest fitness and history bitwise equal in both: {'yes' if same else 'NO'}")
        return 0 if same else 1
    finally:
        if local is not None:
            local.close()


if __name__ == "__main__":
    sys.exit(main())
