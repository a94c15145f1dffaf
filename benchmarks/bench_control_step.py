"""Microseconds per control step of one robot: guidance + both SM-ADRC channels.

Target: median under 50 us on the development machine (the TX2 is several times slower, shares
its cores with localisation, and the loop runs at 100 Hz = 10 000 us per period). The inputs are
a recorded closed-loop run, so every branch (saturation, fal's linear and power regions) occurs.
Also prints the batched step (N = 100 robots) that the tuner uses, per robot.
"""

from __future__ import annotations

import time

import numpy as np

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.guidance import Guidance
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import VelocityController, stack_gains
from crawler_sm_adrc.core.gainfile import load_gains_file

from bench_tuning import machine_speed   # this folder's scripts: the same speed loop beside each figure


def main() -> None:
    print(f"machine speed {machine_speed():.3f} s (fixed Python loop; 0.15 s quiet)")
    lin, ang = load_gains_file(config_path("gains", "u_sma.yaml"))
    sc = simulate.make_scenario("u")
    rec = simulate.run(sc, lin, ang, terrain_seed=1, sensor_seed=1)
    s = rec.series
    n = len(rec.t)
    guidance, ctrl = Guidance(sc.path, sc.guidance), VelocityController(lin, ang, sc.controller)
    xs, ys, ths, vs, ws = (s[k].tolist() for k in ("x_meas", "y_meas", "theta_meas", "v_meas", "omega_meas"))
    dt = sc.controller.dt
    per_step = []
    for _ in range(3):
        guidance.reset()
        ctrl.reset()
        for k in range(n):
            t0 = time.perf_counter_ns()
            g = guidance.step(xs[k], ys[k], ths[k], vs[k], dt)
            ctrl.step(vs[k], ws[k], g.v_d, g.omega_d)
            per_step.append(time.perf_counter_ns() - t0)
    us = np.asarray(per_step) / 1e3
    print(f"one robot, guidance + both channels: median {np.median(us):.1f} us, "
          f"p99 {np.percentile(us, 99):.1f} us, max {us.max():.1f} us over {len(us)} steps "
          f"(target median < 50 us)")
    split = ([], [])                  # the two parts, in a pass of their own (one more clock read)
    guidance.reset()
    ctrl.reset()
    for k in range(n):
        t0 = time.perf_counter_ns()
        g = guidance.step(xs[k], ys[k], ths[k], vs[k], dt)
        t1 = time.perf_counter_ns()
        ctrl.step(vs[k], ws[k], g.v_d, g.omega_d)
        split[0].append(t1 - t0)
        split[1].append(time.perf_counter_ns() - t1)
    print(f"  of which guidance (nearest point included) median {np.median(split[0]) / 1e3:.1f} us, "
          f"both channels {np.median(split[1]) / 1e3:.1f} us")

    N = 100
    gl, ga = stack_gains([lin] * N), stack_gains([ang] * N)
    ctrl_b = VelocityController(gl, ga, sc.controller, shape=(N,))
    guid_b = Guidance(sc.path, sc.guidance)
    guid_b.reset(np.zeros(N))
    noise = np.random.default_rng(0).normal(0, 0.01, N)
    t0 = time.perf_counter()
    steps = min(n, 1500)
    for k in range(steps):
        g = guid_b.step(xs[k] + noise, ys[k] + noise, ths[k] + noise, vs[k] + noise, dt)
        ctrl_b.step(vs[k] + noise, ws[k] + noise, g.v_d, g.omega_d)
    per = (time.perf_counter() - t0) / steps
    print(f"batched N={N}: {per * 1e6:.0f} us per step = {per * 1e6 / N:.2f} us per robot-step")
    print(f"machine speed after: {machine_speed():.3f} s")


if __name__ == "__main__":
    main()
