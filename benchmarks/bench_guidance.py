"""Guidance timing and the k_theta sweep behind its default. Prints numbers; asserts nothing.

    PYTHONPATH=. python benchmarks/bench_guidance.py [--quick]

1. microseconds per scalar guidance step (nearest point included) and per batched step;
2. nearest-point cost against path length (10^3 .. 10^6 samples): flat, the search is windowed;
3. closed-loop sweep of k_theta on the U and V paths from a 20 cm offset, with the velocity loop
   ideal and with a first-order lag plus a two-period delay (docs/guidance.md explains the pick).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time
import timeit

import numpy as np

from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.core.metrics import tracking_metrics
from crawler_sm_adrc.core.paths import Path, project, u_path, v_path


def best_us(fn, number, repeat=7):
    """Best of ``repeat`` runs, in CPU time of this thread: on a shared machine wall-clock time
    also counts the time other processes hold the core."""
    return min(timeit.repeat(fn, number=number, repeat=repeat, timer=time.thread_time)) / number * 1e6


def timing(quick: bool):
    n = 2000 if quick else 20000
    path = u_path()
    g = Guidance(path)
    g.step(1.0, 0.05, 0.0, 0.5, 0.02)
    print("scalar, one robot on the U path (best of 7):")
    print(f"  guidance step (nearest point + eq. 18/19/23): {best_us(lambda: g.step(1.0, 0.05, 0.0, 0.5, 0.02), n):6.2f} us")
    print(f"  project() alone:                              {best_us(lambda: project(path, 1.0, 0.05, 1.0, 0.5, 1.0), n):6.2f} us")
    for swarm in (10, 100, 1000):
        gb = Guidance(path)
        x, y, z = np.full(swarm, 1.0), np.full(swarm, 0.05), np.zeros(swarm)
        gb.step(x, y, z, z + 0.5, 0.02)
        us = best_us(lambda gb=gb, x=x, y=y, z=z: gb.step(x, y, z, z + 0.5, 0.02), max(20, n // (10 * swarm) * 10))
        print(f"  batched step, N = {swarm:4d}: {us:8.1f} us ({us / swarm:5.2f} us per robot)")


def flat_in_length(quick: bool):
    print("nearest point vs path length (1 cm samples, robot 0.3 m off, window -0.5/+1.0 m):")
    sizes = (10**3, 10**4, 10**5) if quick else (10**3, 10**4, 10**5, 10**6)
    rng = np.random.default_rng(0)
    for k in sizes:
        length = (k - 1) * 0.01
        s = np.linspace(0.0, length, 2000)
        path = Path(np.stack([s, 0.5 * np.sin(s / 3.0)], axis=1))
        s0 = 0.77 * path.length
        x, y = path.point_at(s0)
        one = best_us(lambda p=path, x=x, y=y, s0=s0: project(p, x, y + 0.3, s0, 0.5, 1.0),
                      2000 if quick else 10000)
        hint = rng.uniform(0.0, path.length, 100)
        bx, by = path.point_at(hint)
        many = best_us(lambda p=path, bx=bx, by=by, h=hint: project(p, bx, by + 0.3, h, 0.5, 1.0),
                       50 if quick else 200)
        print(f"  {len(path):8d} samples ({path.length:8.1f} m): scalar {one:6.2f} us, "
              f"batch of 100 {many:7.1f} us")


def closed_loop(path, k_theta, tau=0.0, delay=0, dt=0.02, y0=0.2):
    """Unicycle driven by guidance; velocity loop ideal or first-order lag ``tau`` + delay."""
    p = dataclasses.replace(GuidanceParams(), k_theta=k_theta)
    g = Guidance(path, p)
    x, y, th, v, w = 0.0, y0, 0.0, 0.0, 0.0
    queue = [(0.0, 0.0)] * delay
    t, rec = 0.0, []
    while t < 3 * path.length / p.v0:
        o = g.step(x, y, th, v, dt)
        rec.append((t, o.lateral, o.longitudinal, o.heading))
        if o.done:
            break
        queue.append((o.v_d, o.omega_d))
        vc, wc = queue.pop(0)
        a = 1.0 if tau == 0.0 else dt / tau
        v, w = v + (vc - v) * a, w + (wc - w) * a
        x, y, th, t = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt, t + dt
    t_, lat, lon, hdg = np.array(rec).T
    m = tracking_metrics(t_, lat, lon, hdg)
    return m["whole"]["itae"], np.abs(lat[t_ > 5.0]).max(), bool(o.done)


def sweep(quick: bool):
    gains = (3.0, 6.0, 10.0) if quick else (2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0)
    loops = ((0.0, 0), (0.15, 2), (0.3, 2))
    paths = (("U", u_path()), ("V", v_path()))
    print("k_theta sweep, 20 cm start offset, 50 Hz: ITAE of position error (m s^2) / max |lateral| "
          "after 5 s (cm)")
    print("  k_theta  " + "  ".join(f"{name} tau={tau:.2f} d={d}".ljust(20) for tau, d in loops for name, _ in paths))
    for k in gains:
        cells = []
        for tau, d in loops:
            for _, path in paths:
                j, lat, done = closed_loop(path, k, tau, d)
                cells.append(f"{j:8.3f} / {lat * 100:5.2f}{'' if done else '!'}".ljust(20))
        print(f"  {k:7.1f}  " + "  ".join(cells))
    print("  ('!' = did not reach the end)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and sizes")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; times are thread CPU time")
    timing(args.quick)
    flat_in_length(args.quick)
    sweep(args.quick)


if __name__ == "__main__":
    main()
