"""The compiled engine (numba, core/compiled.py) against the numpy path, in the same process.

Prints, with the machine-speed loop beside each figure (the machine's speed drifts 3x; the two
engines are timed interleaved, A B A B, and the medians compared):
  - numba's compile time of a cold first run (empty cache) and of a cached one, in fresh
    processes: import to the first compiled swarm step (guidance, controller, plant) of both ESO
    orders;
  - the batched controller step (100 robots), numpy vs compiled, and the compiled loop's
    variants (numba's prange over the robots on the cores, fastmath) beside the one it uses;
  - one paper-size swarm evaluation (100 particles, U path, automatic horizon), numpy vs
    compiled, extrapolated to 200 iterations (said so), and to the 16-scenario robust run
    (16 such evaluations per iteration);
  - the same evaluation particle by particle (single-robot runs), and the batched/single ratio;
  - where a compiled evaluation's time goes (cProfile, own time by function), and the time
    inside the compiled loops alone: the floor that compiling the whole horizon as one call
    could reach, beside the cost of one compiled pow + tanh (libm, one value at a time);
  - the compiled evaluation on a pool of 2 local worker processes (crawler_tune --workers 2);
  - the node's single-robot control step (guidance + both channels, floats: the path the node
    runs; the compiled path does not serve it);
  - with --full, a real 100 x 200 tuning run end to end on each engine, one after the other.

    PYTHONPATH=benchmarks python benchmarks/bench_compiled.py [--repeats 3] [--full]
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import pstats
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench_tuning import machine_speed, swarm   # this folder's scripts: the same speed loop

from crawler_sm_adrc.core import compiled, simulate
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.guidance import Guidance
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import VelocityController, stack_gains
from crawler_sm_adrc.tuning.problem import evaluator, make_problem
from crawler_sm_adrc.tuning import ChunkedPoolEvaluator, optimise

if compiled.AVAILABLE:
    import numba

_COMPILE = """
import time
t0 = time.perf_counter()
from crawler_sm_adrc.core import compiled, simulate
for order in (2, 3):
    sc = simulate.make_scenario("u", controller=dict(eso_order=order), sim=dict(t_max=0.03))
    simulate.run_batch(sc, None, None, 2, engine="compiled")
print(time.perf_counter() - t0)
"""


def compile_times() -> tuple[float, float]:
    """(cold, cached) seconds from import to the first compiled swarm step of both ESO orders, each in
    a fresh process with its own numba cache directory (cold: empty; cached: the cold run's)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = [float(subprocess.run([sys.executable, "-c", _COMPILE], env=env, check=True,
                                    capture_output=True, text=True).stdout) for _ in range(2)]
    return out[0], out[1]


def ab(fns: dict, repeats: int) -> dict:
    """Median seconds of each callable, timed interleaved (A B A B ...)."""
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def controller_steps(n: int = 100, steps: int = 1000, repeats: int = 5) -> dict:
    lin, ang = load_gains_file(config_path("gains", "u_sma.yaml"))
    gl, ga = stack_gains([lin] * n), stack_gains([ang] * n)
    rng = np.random.default_rng(0)
    inputs = [tuple(0.1 * rng.normal(size=n) + c for c in (0.5, 0.0, 0.5, 0.1)) for _ in range(steps)]
    ctrls = {"numpy": VelocityController(gl, ga, shape=(n,)),
             "compiled": compiled.CompiledController(gl, ga, shape=(n,))}

    def run(c):
        def go():
            for u in inputs:
                c.step(*u)
        return go
    t = ab({k: run(c) for k, c in ctrls.items()}, repeats)
    return {k: v / steps for k, v in t.items()}


def kernel_variants(n: int = 100, steps: int = 300, repeats: int = 5) -> dict:
    """Seconds per controller step of the compiled loop as used (serial, IEEE arithmetic) and of
    the same loop compiled with prange over the robots (numba's threads) and with fastmath."""
    import numba

    fn = compiled._controller_step.py_func
    variants = {"serial (used)": compiled._controller_step,
                "prange, parallel=True": numba.njit(fn, parallel=True),
                "fastmath=True": numba.njit(fn, fastmath=True)}
    c = compiled.CompiledController(shape=(n,))
    rng = np.random.default_rng(1)
    inputs = [np.stack([0.1 * rng.normal(size=n) + m for m in (0.5, 0.0, 0.5, 0.1)]) for _ in range(steps)]

    out = np.empty((4, n))

    def run(kernel):
        def go():
            c.reset()
            for u in inputs:
                kernel(c._order3, c._G, c._SUB, c._state, u, c.limit, c._ref_a, c._dt, c.active,
                       out)
        return go
    for k in variants.values():
        run(k)()                                        # compile outside the timing
    t = ab({name: run(k) for name, k in variants.items()}, repeats)
    return {k: v / steps for k, v in t.items()}


#: The compiled loops one swarm period calls (core/compiled.py), timed by kernel_floor.
KERNELS = ("_guidance_step", "_controller_step", "_plant_step", "_unicycle_many")


def kernel_floor(problem, x) -> tuple[float, dict]:
    """(s per evaluation, {loop: s}) of one compiled swarm evaluation, with the time inside each
    compiled loop: their sum is what a horizon compiled as one call could not go below (the
    equations' arithmetic and libm, without the Python loop, the sensors, the localisation
    filter's update or the hand-over)."""
    spent = dict.fromkeys(KERNELS, 0.0)
    originals = {k: getattr(compiled, k) for k in KERNELS}

    def timed(name, fn):
        def call(*a):
            t0 = time.perf_counter()
            fn(*a)
            spent[name] += time.perf_counter() - t0
        return call

    try:
        for k, fn in originals.items():
            setattr(compiled, k, timed(k, fn))
        t0 = time.perf_counter()
        problem.fitness(x)
        total = time.perf_counter() - t0
    finally:
        for k, fn in originals.items():
            setattr(compiled, k, fn)
    return total, spent


@numba.njit(cache=False) if compiled.AVAILABLE else (lambda f: f)
def _libm_sum(x, a):
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] ** a + math.tanh(x[i])
    return s


def libm_call() -> float:
    """ns per compiled ``pow`` + ``tanh`` pair (libm, one value at a time: no SVML here)."""
    x = np.random.default_rng(0).uniform(0.01, 3.0, 1_000_000)
    _libm_sum(x[:10], -0.5)
    t0 = time.perf_counter()
    _libm_sum(x, -0.5)
    return (time.perf_counter() - t0) / x.shape[0] * 1e9


def node_step() -> float:
    """Median microseconds of the node's step (guidance + both channels, floats)."""
    lin, ang = load_gains_file(config_path("gains", "u_sma.yaml"))
    sc = simulate.make_scenario("u")
    rec = simulate.run(sc, lin, ang, terrain_seed=1, sensor_seed=1)
    s = rec.series
    xs, ys, ths, vs, ws = (s[k].tolist() for k in ("x_meas", "y_meas", "theta_meas", "v_meas", "omega_meas"))
    guidance, ctrl = Guidance(sc.path, sc.guidance), VelocityController(lin, ang, sc.controller)
    per = []
    for _ in range(3):
        guidance.reset()
        ctrl.reset()
        for k in range(len(xs)):
            t0 = time.perf_counter_ns()
            g = guidance.step(xs[k], ys[k], ths[k], vs[k], sc.controller.dt)
            ctrl.step(vs[k], ws[k], g.v_d, g.omega_d)
            per.append(time.perf_counter_ns() - t0)
    return float(np.median(per)) / 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="swarm evaluations timed per engine")
    ap.add_argument("--single", type=int, default=2, help="particles timed one by one (extrapolated)")
    ap.add_argument("--full", action="store_true", help="also run the real 100 x 200 tuning on each engine")
    args = ap.parse_args(argv)
    if not compiled.AVAILABLE:
        print("numba is not installed (pip install '.[fast]'): nothing to compare")
        return
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"machine speed {machine_speed():.3f} s (fixed Python loop; 0.15 s quiet)")

    cold, cached = compile_times()
    print(f"\ncompile, import to the first compiled swarm step of both ESO orders: cold {cold:.1f} s, cached {cached:.1f} s "
          f"(machine speed {machine_speed():.3f} s)")

    c = controller_steps()
    print(f"controller step, 100 robots: numpy {c['numpy'] * 1e6:.0f} us, compiled "
          f"{c['compiled'] * 1e6:.0f} us ({c['numpy'] / c['compiled']:.1f}x; machine speed "
          f"{machine_speed():.3f} s)")

    kv = kernel_variants()
    print("compiled controller loop, 100 robots, variants timed interleaved: " + ", ".join(
        f"{k} {v * 1e6:.0f} us" for k, v in kv.items()) + f" (machine speed {machine_speed():.3f} s)")

    problems = {e: make_problem("u", engine=e) for e in ("numpy", "compiled")}
    f = problems["numpy"].fitness
    steps = round(f.horizon / f.scenario.controller.dt)
    x = swarm(problems["numpy"], 100)
    for p in problems.values():
        p.fitness(x[:2])                  # warm: terrain grid, imports, compilation
    t = ab({e: (lambda p=p: p.fitness(x)) for e, p in problems.items()}, args.repeats)
    speed = machine_speed()
    ts = {}
    for e, p in problems.items():
        t0 = time.perf_counter()
        for i in range(args.single):
            p.fitness.single(x[i])
        ts[e] = (time.perf_counter() - t0) / args.single * 100
    print(f"\nU path, 14 gains, 100 particles, horizon {f.horizon:.2f} s ({steps} steps); median of "
          f"{args.repeats} swarm evaluations per engine, interleaved; particle by particle: "
          f"{args.single} single runs x 100; all extrapolated to 200 iterations; machine speed "
          f"{speed:.3f} s\n")
    print("| engine | s / evaluation | us / robot-step | paper size, 200 it. (extrap.) "
          "| 16 scenarios (extrap.) | batched vs particle by particle |")
    print("|---|---|---|---|---|---|")
    for e in problems:
        print(f"| {e} | {t[e]:.2f} | {t[e] / steps / 100 * 1e6:.2f} | {t[e] * 200:.0f} s "
              f"| {t[e] * 200 * 16 / 60:.1f} min | {ts['numpy'] / t[e]:.1f}x |")
    print(f"| particle by particle (floats) | {ts['numpy']:.2f} | "
          f"{ts['numpy'] / steps / 100 * 1e6:.2f} | {ts['numpy'] * 200:.0f} s | | 1x |")
    print(f"\ncompiled vs numpy, same process: {t['numpy'] / t['compiled']:.2f}x")

    prof = cProfile.Profile()
    prof.enable()
    problems["compiled"].fitness(x)
    prof.disable()
    st = pstats.Stats(prof)
    total = max(st.total_tt, 1e-12)
    top = sorted(((tt, f"{file.split('crawler_sm_adrc/')[-1]}:{name}")
                  for (file, _l, name), (_c, _n, tt, _ct, _cl) in st.stats.items()), reverse=True)[:10]
    print(f"\nprofile of one compiled evaluation ({total:.2f} s under cProfile), own time:")
    for tt, name in top:
        print(f"  {100 * tt / total:5.1f} %  {name}")

    total, spent = kernel_floor(problems["compiled"], x)
    inside = sum(spent.values())
    print(f"\ninside the compiled loops, one evaluation: {inside:.3f} s of {total:.3f} s "
          f"({100 * inside / total:.0f} %): " + ", ".join(
              f"{k.strip('_')} {v / steps / 100 * 1e6:.3f}" for k, v in spent.items())
          + f" us per robot-step; a horizon compiled as one call could not go below {inside * 200:.0f} s "
          f"for the paper size; a compiled pow + tanh pair {libm_call():.1f} ns (machine speed "
          f"{machine_speed():.3f} s)")

    with ChunkedPoolEvaluator(problems["compiled"].fitness.terms(), workers=2, chunk_size=50) as pool:
        pool(x)                           # start the workers (each loads the compiled cache)
        tp = ab({"pool": lambda: pool(x)}, args.repeats)["pool"]
    print(f"\ncompiled on a pool of 2 local worker processes (2 chunks of 50): "
          f"{tp:.2f} s per evaluation, {tp / steps / 100 * 1e6:.2f} us per robot-step, paper size "
          f"{tp * 200:.0f} s (extrapolated), 16 scenarios {tp * 200 * 16 / 60:.1f} min (extrapolated); "
          f"machine speed {machine_speed():.3f} s")

    print(f"\nthe node's step (guidance + both channels, floats; not compiled): median "
          f"{node_step():.1f} us (machine speed {machine_speed():.3f} s)")

    if args.full:             # as crawler_tune runs it, in one process, one engine after the other
        for engine in ("numpy", "compiled"):
            p = make_problem("u", engine=engine, workers=1)
            evaluate, _ = evaluator(p, 100)
            speed = machine_speed()
            t0 = time.perf_counter()
            res = optimise(None, p.space.bounds, evaluate=evaluate, algorithm="spso", particles=100,
                           iterations=200, seed=1, init=p.init)
            el = time.perf_counter() - t0
            print(f"full run, {engine}, one process: SPSO 100 x 200 in {el:.0f} s, best fitness "
                  f"{res.best_fitness:.6g}; machine speed before {speed:.3f} s, after "
                  f"{machine_speed():.3f} s")

if __name__ == "__main__":
    main()
