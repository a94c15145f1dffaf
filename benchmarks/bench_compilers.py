"""Which compiler for the swarm: numba or JAX, on the core's own channel functions (docs/compiled.md).

One SM-ADRC channel per row closes the loop on a first-order plant ``dy/dt = a y + b u`` for
1837 periods (the tuner's U horizon) over 200 rows (100 particles x 2 channels). Every engine
runs the SAME functions of core/smadrc.py, ``channel_period`` (eq. 24, 25, 30, 34, 35) and
``channel_commit`` (eq. 25's integral, anti-windup), with the command clamped between them:
  - numpy: ``xp = numpy`` on arrays (200,), one call per equation per period;
  - numba: ``xp = SCALAR`` compiled by core/compiled.py, a loop over rows and periods in one call;
  - JAX: ``xp = jax.numpy`` on arrays (200,), ``jit`` of ``lax.scan`` over the periods (float64).
Prints the first call (compile + run) and the best of 3 runs, and the largest difference of the
commands to numpy's. JAX is not a dependency of the package: without it its row is skipped.

    PYTHONPATH=benchmarks python benchmarks/bench_compilers.py
"""

from __future__ import annotations

import time

import numpy as np

from bench_tuning import machine_speed   # this folder's scripts: the same speed loop

from crawler_sm_adrc.core import smadrc

ROWS, STEPS, DT, U = 200, 1837, 0.01, 24.0
A, B = -32.0, 3.4
N_SUB = 4.0
REF_A = DT / (0.05 + DT)


def gains(rows=ROWS):
    """(rows, 16) gains in GAIN_NAMES order around the defaults, each row its own."""
    base = np.array([getattr(smadrc.ChannelGains(), k) for k in smadrc.GAIN_NAMES])
    spread = 1.0 + 0.2 * np.random.default_rng(0).random((rows, base.size))
    g = base * spread
    g[:, smadrc.GAIN_NAMES.index("gamma")] = 0.5
    g[:, smadrc.GAIN_NAMES.index("alpha1")], g[:, smadrc.GAIN_NAMES.index("alpha2")] = 0.5, 0.25
    return g


def reference(k):
    return 0.5 + 0.2 * np.sin(0.01 * k)


def run_numpy(G):
    xp = np
    g = tuple(G[:, j] for j in range(G.shape[1]))
    n = G.shape[0]
    z1 = z2 = z3 = I = u_prev = y_prev = y_ref_prev = np.zeros(n)
    y, out = np.zeros(n), np.empty((STEPS, n))
    for k in range(STEPS):
        fresh, have_ref = (np.ones(n, bool), False) if k == 0 else (False, True)
        z1, z2, z3, e, y_ref, ydot_ref, rate, u = smadrc.channel_period(
            xp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, np.full(n, reference(k)),
            g, N_SUB, DT / N_SUB, None, False, REF_A, DT)
        applied = np.clip(u, -U, U)
        I, u_prev, y_prev, y_ref_prev = smadrc.channel_commit(
            xp, True, y, y_ref, rate, u, applied, I, u_prev, y_prev, y_ref_prev, DT, 0.0)
        out[k] = applied
        y = y + DT * (A * y + B * applied)
    return out


def numba_runner():
    import numba

    from crawler_sm_adrc.core import compiled

    period, commit, SCALAR = compiled.channel_period, compiled.channel_commit, compiled.SCALAR

    @numba.njit
    def run(G, refs, out):
        for r in range(G.shape[0]):
            g = (G[r, 0], G[r, 1], G[r, 2], G[r, 3], G[r, 4], G[r, 5], G[r, 6], G[r, 7],
                 G[r, 8], G[r, 9], G[r, 10], G[r, 11], G[r, 12], G[r, 13], G[r, 14], G[r, 15])
            z1 = z2 = z3 = I = u_prev = y_prev = y_ref_prev = y = 0.0
            for k in range(refs.shape[0]):
                fresh, have_ref = k == 0, k > 0
                z1, z2, z3, e, y_ref, ydot_ref, rate, u = period(
                    SCALAR, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, refs[k],
                    g, N_SUB, DT / N_SUB, None, False, REF_A, DT)
                applied = min(max(u, -U), U)
                I, u_prev, y_prev, y_ref_prev = commit(SCALAR, True, y, y_ref, rate, u, applied, I,
                                                       u_prev, y_prev, y_ref_prev, DT, 0.0)
                out[k, r] = applied
                y = y + DT * (A * y + B * applied)
        return out

    return lambda G: run(G, reference(np.arange(STEPS)), np.empty((STEPS, G.shape[0])))


def jax_runner():
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    def run(G):
        g = tuple(G[:, j] for j in range(G.shape[1]))
        n = G.shape[0]
        zero = jnp.zeros(n)

        def body(state, k):
            z1, z2, z3, I, u_prev, y_prev, y_ref_prev, y = state
            z1, z2, z3, e, y_ref, ydot_ref, rate, u = smadrc.channel_period(
                jnp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, False, True, y,
                zero + 0.5 + 0.2 * jnp.sin(0.01 * k), g, N_SUB, DT / N_SUB, None, False, REF_A, DT)
            applied = jnp.clip(u, -U, U)
            I, u_prev, y_prev, y_ref_prev = smadrc.channel_commit(
                jnp, True, y, y_ref, rate, u, applied, I, u_prev, y_prev, y_ref_prev, DT, 0.0)
            return (z1, z2, z3, I, u_prev, y_prev, y_ref_prev, y + DT * (A * y + B * applied)), applied

        # the first period as numpy's (fresh observer, no previous reference), then the scan
        y0 = zero
        first = smadrc.channel_period(jnp, zero, zero, zero, zero, zero, zero, zero, True, False,
                                      y0, zero + reference(0), g, N_SUB, DT / N_SUB, None, False,
                                      REF_A, DT)
        z1, z2, z3, e, y_ref, ydot_ref, rate, u = first
        applied = jnp.clip(u, -U, U)
        I, u_prev, y_prev, y_ref_prev = smadrc.channel_commit(
            jnp, True, y0, y_ref, rate, u, applied, zero, zero, zero, zero, DT, 0.0)
        state = (z1, z2, z3, I, u_prev, y_prev, y_ref_prev, y0 + DT * (A * y0 + B * applied))
        _, rest = jax.lax.scan(body, state, jnp.arange(1, STEPS, dtype=jnp.float64))
        return jnp.concatenate([applied[None], rest])

    jitted = jax.jit(run)
    return lambda G: np.asarray(jitted(jnp.asarray(G)).block_until_ready()), jax.__version__


def timed(fn, G):
    t0 = time.perf_counter()
    out = fn(G)
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        fn(G)
        best = min(best, time.perf_counter() - t0)
    return first, best, out


def main() -> None:
    G = gains()
    print(f"{ROWS} rows x {STEPS} periods, the core's channel_period and channel_commit; machine "
          f"speed {machine_speed():.3f} s (fixed Python loop; 0.15 s quiet)\n")
    rows = [("numpy (xp = numpy)", run_numpy)]
    try:
        rows.append(("numba, serial (xp = SCALAR)", numba_runner()))
    except ImportError:
        print("numba not installed: its row is skipped")
    try:
        fn, version = jax_runner()
        rows.append((f"JAX {version} jit + lax.scan (xp = jax.numpy)", fn))
    except ImportError:
        print("JAX not installed: its row is skipped")
    results = [(name, *timed(fn, G)) for name, fn in rows]
    ref = results[0][3]
    print("| engine | first call (compile + run), s | run, ms (best of 3) | vs numpy | max |u - u_numpy|, V |")
    print("|---|---|---|---|---|")
    for name, first, best, out in results:
        print(f"| {name} | {first:.2f} | {best * 1e3:.1f} | {results[0][2] / best:.1f}x "
              f"| {np.max(np.abs(out - ref)):.1e} |")
    print(f"\nmachine speed after: {machine_speed():.3f} s")


if __name__ == "__main__":
    main()
