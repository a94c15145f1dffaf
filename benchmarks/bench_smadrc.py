"""Time one VelocityController.step: scalar (one robot) and batched (N particles).

Usage: python benchmarks/bench_smadrc.py [--steps 20000] [--n 100]
Prints median and p99 microseconds per step for the default configuration, the paper's tuned
gains (Table 3, more observer sub-steps are not needed below beta1 = 400) and eso_order 3.
The controller runs in closed loop on a small first-order plant so the numbers include the
usual branches (no saturation, no rejection). Numbers only: no timing is asserted anywhere.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from crawler_sm_adrc.core.smadrc import ChannelGains, ControllerConfig, VelocityController

TUNED_V = ChannelGains(k1=263.7, k2=175.5, k3=109.8, b0=28.6, beta1=218.3, beta2=880.12, beta3=4800.0)
TUNED_W = ChannelGains(k1=262.9, k2=218.8, k3=123.1, b0=28.5, beta1=216.9, beta2=785.3, beta3=4935.2)


def time_steps(ctrl: VelocityController, steps: int, shape=None) -> np.ndarray:
    """Per-step wall times (s) of ``ctrl.step`` on a plant dv/dt = -32 v + 3.4 u_v,
    domega/dt = -40 omega + 17 u_w (explicit Euler at dt)."""
    zero = 0.0 if shape is None else np.zeros(shape)
    v, w = zero, zero
    dt = ctrl.config.dt
    out = np.empty(steps)
    clock = time.perf_counter
    for k in range(steps):
        v_d = 0.5 + 0.1 * ((k // 200) % 2)
        w_d = 0.2 - 0.4 * ((k // 300) % 2)
        t0 = clock()
        u_l, u_r = ctrl.step(v, w, v_d, w_d)
        out[k] = clock() - t0
        v = v + dt * (-32.0 * v + 3.4 * (u_l + u_r) / 2)
        w = w + dt * (-40.0 * w + 17.0 * (u_r - u_l) / 2)
    return out


def report(label: str, times: np.ndarray, per: int = 1) -> None:
    us = times[len(times) // 10:] * 1e6          # drop the first 10 %: warm-up
    print(f"{label:<44} median {np.median(us):8.2f} us   p99 {np.percentile(us, 99):8.2f} us"
          + (f"   ({np.median(us) / per:.3f} us per particle)" if per > 1 else ""))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--n", type=int, default=100)
    args = ap.parse_args()
    cases = [("default (eso_order 2, untuned gains)", None, None, ControllerConfig()),
             ("eso_order 2, Table 3 tuned gains", TUNED_V, TUNED_W, ControllerConfig()),
             ("eso_order 3, Table 3 tuned gains", TUNED_V, TUNED_W, ControllerConfig(eso_order=3))]
    print(f"VelocityController.step, {args.steps} steps each")
    for label, lin, ang, cfg in cases:
        ctrl = VelocityController(lin, ang, cfg)
        report(f"scalar, {label} [substeps {ctrl.linear.substeps}]", time_steps(ctrl, args.steps))
    n = args.n
    for label, lin, ang, cfg in cases:
        ctrl = VelocityController(lin, ang, cfg, shape=(n,))
        report(f"batched N={n}, {label}", time_steps(ctrl, max(args.steps // 10, 200), (n,)), per=n)


if __name__ == "__main__":
    main()
