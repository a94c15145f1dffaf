"""The paper's comparison in simulation (Tables 3-6): PSO against SPSO tuning interleaved, and
gain sets evaluated on held-out terrain seeds, summarised as the paper's tables and eq. 47.

``crawler_compare`` is the command over these; the field loop evaluates its gains with
:func:`evaluate_sets` and :func:`summarise` too.
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor
from typing import Sequence

import numpy as np

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.kinematics import channel_commands
from crawler_sm_adrc.tuning.cluster import Cluster
from crawler_sm_adrc.tuning.problem import evaluator

ALGORITHMS = (("pso", "PSMA"), ("spso", "SPSMA"))
COLUMNS = metrics.TABLE_COLUMNS


def held_out_trial(task):
    """One held-out trial (module level: runs in a worker process)."""
    from crawler_sm_adrc.core import simulate

    path_arg, presets, linear, angular, seed = task
    sc = simulate.make_scenario(path_arg, **presets)
    res = simulate.run(sc, linear, angular, terrain_seed=seed, sensor_seed=seed)
    s = res.series
    _, u_w = channel_commands(s["u_left"], s["u_right"])                # eq. 10
    dur = max(float(res.t[-1]), sc.controller.dt)
    keep = ("t", "x", "y", "lateral", "longitudinal", "heading")
    return dict(metrics=res.metrics, done=bool(res.done), diverged=bool(res.diverged),
                tv_w=float(np.sum(np.abs(np.diff(u_w)))) / dur, duration=dur,
                series={k: (res.t if k == "t" else s[k]) for k in keep})


def evaluate_sets(path_arg, presets, sets: dict, seeds: Sequence[int], workers: int,
                  cluster: str | None = None) -> dict:
    """{label: [trial per seed]} for every gain set on every held-out seed (one task per trial:
    over ``workers`` local processes, or on the Dask cluster at ``cluster``; results in order)."""
    tasks = [(path_arg, presets, lin, ang, s) for (lin, ang) in sets.values() for s in seeds]
    if cluster is not None:
        with Cluster(cluster) as c:
            out = c.map(held_out_trial, tasks)
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
            out = list(ex.map(held_out_trial, tasks))
    else:
        out = [held_out_trial(t) for t in tasks]
    n = len(seeds)
    return {label: out[i * n:(i + 1) * n] for i, label in enumerate(sets)}


def summarise(trials: list, section: str = "whole") -> dict:
    """Mean and std (over seeds) of every table column, the trials reaching the end, TV.

    section 'converged': the samples after the first |lateral| < 5 cm (metrics.tracking_metrics);
    trials that never converge are left out of the means and counted in 'converged'. Trials
    that did not finish the path are left out of the means too (a time-out's 9 m error is not
    a tracking error) and counted in 'done'.
    """
    out = {}
    stats = [tr["metrics"][section] for tr in trials if tr["done"] and tr["metrics"][section] is not None]
    for key, _, _ in COLUMNS:
        vals = np.array([st[key] for st in stats]) if stats else np.array([np.nan])
        out[key] = (float(np.mean(vals)), float(np.std(vals)))
    out["converged"] = len(stats)
    out["done"] = sum(tr["done"] for tr in trials)
    out["diverged"] = sum(tr["diverged"] for tr in trials)
    out["tv_w"] = (float(np.mean([tr["tv_w"] for tr in trials])), float(np.std([tr["tv_w"] for tr in trials])))
    return out


def table(summaries: dict, n: int) -> str:
    head = ["Controller"] + [h for _, h, _ in COLUMNS] + [f"converged / reached end (of {n})", "TV u_w (V/s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for label, sm in summaries.items():
        if sm["converged"] == 0:    # no trial to average: say why instead of NaN
            why = "did not finish" if sm["done"] == 0 else "not converged"
            cells = [why] + [""] * (len(COLUMNS) - 1)
        else:
            cells = [f"{sm[k][0] * sc:.2f} ± {sm[k][1] * sc:.2f}" for k, _, sc in COLUMNS]
        cells += [f"{sm['converged']} / {sm['done']}", f"{sm['tv_w'][0]:.0f}"]
        lines.append("| " + " | ".join([label] + cells) + " |")
    return "\n".join(lines) + "\n"


def improvements(summaries: dict, pairs) -> str:
    """eq. 47 on the means of each column, for (baseline, new) pairs."""
    head = ["eq. 47: (N1 - N2) / N1"] + [h for _, h, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for base, new in pairs:
        cells = []
        for key, _, _ in COLUMNS:
            try:
                cells.append(f"{metrics.improvement(summaries[base][key][0], summaries[new][key][0]):+.1f} %")
            except ValueError:   # a baseline of 0, or no converged trial (NaN)
                cells.append("n/a")
        lines.append("| " + " | ".join([f"{new} vs {base}"] + cells) + " |")
    return "\n".join(lines) + "\n"


def levels_off(history: np.ndarray, tol: float = 0.01) -> int:
    """First iteration (1-based) whose best fitness is within tol (relative) of the final best."""
    h = np.asarray(history, dtype=float)
    return int(np.argmax(h <= h[-1] * (1.0 + tol))) + 1


# ---------------------------------------------------------------------------------- tuning

def tune_path(problem, budget: dict, seed: int, quiet: bool):
    """Both algorithms, `repeats` runs each, interleaved. Returns ({alg: [Result]}, interrupted)."""
    from crawler_sm_adrc.tuning import StopOnInterrupt
    from crawler_sm_adrc.tuning.interleaved import optimise_interleaved

    runs, keys = [], []
    for alg, _ in ALGORITHMS:
        for r in range(budget["repeats"]):
            runs.append(dict(bounds=problem.space.bounds, algorithm=alg, particles=budget["particles"],
                             iterations=budget["iterations"], seed=seed + r, init=problem.init,
                             penalty=2.0 * problem.fitness.penalty))
            keys.append(alg)
    best = {alg: math.inf for alg, _ in ALGORITHMS}
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=budget["iterations"], desc=f"tune {problem.path_label}", unit="it", dynamic_ncols=True)
    evaluate, pool = evaluator(problem, sum(r["particles"] for r in runs))
    try:
        with StopOnInterrupt(signals=(signal.SIGINT, signal.SIGTERM)) as stop:
            def callback(i, state):
                best[keys[i]] = min(best[keys[i]], state.best_fitness)
                if bar is not None and i == 0:   # run 0 paces the bar
                    bar.set_postfix({a.upper(): f"{best[a]:.4g}" for a, _ in ALGORITHMS}, refresh=False)
                    bar.update(1)
                return stop.interrupted
            results = optimise_interleaved(evaluate, runs, callback)
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.close()
    grouped = {alg: [res for res, k in zip(results, keys) if k == alg] for alg, _ in ALGORITHMS}
    return grouped, stop.interrupted
