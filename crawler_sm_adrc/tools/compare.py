"""crawler_compare: the paper's comparison (Tables 3-6, Figs. 6, 9-12) reproduced in simulation.

For each path (U, V): tune the gains with classic PSO and with SPSO (same budget, same seeds,
both starting from the pre-optimisation gains of Tables 3/5; several repeated runs each, run in
lockstep so their swarms share one batched simulation per iteration); then evaluate SMA (the
untuned gains), PSMA (PSO-tuned) and SPSMA (SPSO-tuned), and for reference the paper's own PSMA
and SPSMA gains, on held-out terrain seeds never used in tuning, over the whole path. Prints the
paper's table (mean ± standard deviation over the held-out seeds) and the improvements of
eq. 47, writes the tuned gains to ``<out>/gains/<path>_{psma,spsma}_sim.yaml`` (never over the
package's shipped ``config/gains``: copy them there to make them the demo's and the node's) and
the figures (fitness band over the repeated runs, trajectories, errors) to ``--out``. Existing
gain files and an earlier comparison's summary are kept unless ``--force``.

    crawler_compare                    # the real comparison (~10 min on 2 cores), into out/compare
    crawler_compare --quick --out /tmp/cmp   # a tiny budget, for tests
    crawler_compare --step-response --help   # v and omega steps of gain sets (tools/step_response.py)
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import datetime
import shlex
import sys
import time
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tools import tune as tune_tool
from crawler_sm_adrc.tuning import problem as tuning_problem
from crawler_sm_adrc.tuning.cluster import Cluster, ClusterError
from crawler_sm_adrc.tuning.comparison import (ALGORITHMS, evaluate_sets, improvements, levels_off,
                                               summarise, table, tune_path)

PROG = "crawler_compare"
#: The real run's budget (per tuning run; `repeats` runs per algorithm and path).
FULL = dict(particles=50, iterations=120, repeats=3, held_out=10, horizon="auto")
#: --quick: enough to exercise every step in seconds (NOT a comparison: too small a budget).
QUICK = dict(particles=6, iterations=3, repeats=2, held_out=2, horizon=2.0)


def build_parser() -> argparse.ArgumentParser:
    ap = cli.parser(PROG, __doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--paths", nargs="+", default=["u", "v"], help="paths to compare (default: u v)")
    ap.add_argument("--quick", action="store_true", help="tiny budget for tests: "
                    + ", ".join(f"{k} {v}" for k, v in QUICK.items()))
    ap.add_argument("--particles", type=tune_tool._positive_int, default=None,
                    help=f"swarm size per run (default {FULL['particles']})")
    ap.add_argument("--iterations", type=tune_tool._positive_int, default=None,
                    help=f"iterations per run (default {FULL['iterations']})")
    ap.add_argument("--repeats", type=tune_tool._positive_int, default=None,
                    help=f"tuning runs per algorithm, seeds seed..seed+repeats-1 (default {FULL['repeats']})")
    ap.add_argument("--seed", type=tune_tool._seed, default=1, help="first swarm seed (default 1)")
    ap.add_argument("--held-out", type=tune_tool._positive_int, default=None,
                    help=f"held-out terrain seeds for the table (default {FULL['held_out']})")
    ap.add_argument("--held-out-start", type=tune_tool._seed, default=101,
                    help="first held-out seed (default 101); must not overlap --terrain-seeds")
    ap.add_argument("--out", default="out/compare", help="figures, tables, CSV (default out/compare)")
    ap.add_argument("--gains-dir", default=None,
                    help="where the tuned gain files go (default: <out>/gains)")
    ap.add_argument("--force", action="store_true",
                    help="overwrite existing gain files and an earlier comparison in --out")
    ap.add_argument("--step-response", action="store_true",
                    help="instead: the v and omega step responses of gain files (--step-response --help)")
    tune_tool.add_problem_arguments(ap, default_seeds=(1, 2))   # compare: tune on two grounds
    ap.set_defaults(horizon=None)   # None: the budget's (auto; 2 s with --quick)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run(PROG, lambda: _main(argv))


def _main(argv) -> int:
    argv = cli.ignore_ros_args(PROG, sys.argv[1:] if argv is None else argv)
    if "--step-response" in argv:     # its own options: a check of gain sets, not a comparison
        from crawler_sm_adrc.tools import step_response

        return step_response._main([a for a in argv if a != "--step-response"])
    args = build_parser().parse_args(argv)
    budget = dict(QUICK if args.quick else FULL)
    for key in ("particles", "iterations", "repeats", "held_out"):
        if getattr(args, key) is not None:
            budget[key] = getattr(args, key)
    if args.horizon is not None:
        budget["horizon"] = args.horizon
    out = FilePath(args.out)
    gains_dir = FilePath(args.gains_dir) if args.gains_dir else out / "gains"
    held_out = list(range(args.held_out_start, args.held_out_start + budget["held_out"]))
    presets = dict(plant=args.plant, terrain=args.terrain, sensors=args.sensors)
    command = shlex.join([PROG, *argv])
    source = tuning_problem.source_revision()   # at the start: others may commit while this runs
    try:
        overlap = sorted(set(held_out) & set(args.terrain_seeds))
        if overlap:
            raise ParameterError(f"held-out seeds {overlap} are also tuning seeds: choose --held-out-start "
                                 f"past {max(args.terrain_seeds)}")
        problems = {p: tuning_problem.make_problem(p, bounds=args.bounds, terrain_seeds=args.terrain_seeds,
                                                   horizon=budget["horizon"], workers=args.workers,
                                                   cluster=args.cluster, engine=args.engine,
                                                   objective=args.objective, **presets)
                    for p in args.paths}
        for p in problems.values():
            if p.path_label not in ("u", "v"):
                raise ParameterError(f"crawler_compare compares the paper's paths 'u' and 'v', got '{p.path_arg}'")
        cli.check_new_file(out / "summary.md", args.force, "an earlier comparison")
        for p in problems.values():
            for _, method in ALGORITHMS:
                cli.check_new_file(gains_dir / f"{p.path_label}_{method.lower()}_sim.yaml", args.force, "gain file")
        cli.require(PROG, "tqdm", "matplotlib")   # before the tuning, not after it
        if args.cluster is not None:
            Cluster(args.cluster).close()   # reachable, with workers that run this code: before any work
        out.mkdir(parents=True, exist_ok=True)
        gains_dir.mkdir(parents=True, exist_ok=True)
    except (ParameterError, ValueError, OSError, ClusterError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2

    from crawler_sm_adrc.core.gainfile import load_gains_file
    from crawler_sm_adrc.trials import plots

    report = [f"# {PROG}: the paper's comparison in simulation\n",
              f"command: `{command}`  \nsource: {source}  \ndate: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}  \n"
              f"budget per tuning run: {budget['particles']} particles x {budget['iterations']} iterations, "
              f"{budget['repeats']} runs per algorithm (swarm seeds {args.seed}..{args.seed + budget['repeats'] - 1}), "
              f"tuning terrain seeds {args.terrain_seeds}; held-out terrain seeds {held_out[0]}..{held_out[-1]}\n"]
    t_all = time.monotonic()
    interrupted = False
    for name, problem in problems.items():
        label = problem.path_label
        t0 = time.monotonic()
        grouped, interrupted = tune_path(problem, budget, args.seed, quiet=False)
        t_tune = time.monotonic() - t0
        tuned, lines = {}, []
        for alg, method in ALGORITHMS:
            runs = grouped[alg]
            best = min(runs, key=lambda r: r.best_fitness)
            tuned[method] = problem.space.gains(best.best_position)
            finals = np.array([r.best_fitness for r in runs])
            lines.append(f"| {alg.upper()} | {np.median(finals):.4g} | {finals.min():.4g} - {finals.max():.4g} | "
                         f"{int(np.median([levels_off(r.history) for r in runs]))} | {best.seed} |")
            head = tuning_problem.header(problem, algorithm=alg, seed=best.seed, particles=budget["particles"],
                                    result=best, command=command,
                                    extra=[f"best of {len(runs)} {alg.upper()} runs (seeds {[r.seed for r in runs]}) "
                                           f"of {PROG}; held-out terrain seeds {held_out[0]}..{held_out[-1]} "
                                           f"(table: {label}_table.md of its output, docs/tuning.md)"],
                                    source=source)
            tuning_problem.write_gains(problem, gains_dir / f"{label}_{method.lower()}_sim.yaml", best.best_position, head)
        # held-out evaluation over the whole path
        sets = {"SMA": problem.start, "PSMA": tuned["PSMA"], "SPSMA": tuned["SPSMA"]}
        for method in ("PSMA", "SPSMA"):
            paper = config_path("gains", f"{label}_{method.lower()}.yaml")
            if paper.is_file():
                sets[f"paper {method}"] = load_gains_file(paper)
        t1 = time.monotonic()
        trials = evaluate_sets(problem.path_arg, presets, sets, held_out, problem.workers, problem.cluster)
        summaries = {k: summarise(v) for k, v in trials.items()}
        conv = {k: summarise(v, "converged") for k, v in trials.items()}
        t_eval = time.monotonic() - t1
        tab = table(summaries, len(held_out))
        tab_conv = table(conv, len(held_out))
        imp = improvements(summaries, [("SMA", "PSMA"), ("SMA", "SPSMA"), ("PSMA", "SPSMA")])
        fit_tab = ("| algorithm | median final fitness | min - max | median iteration within 1 % of final | "
                   "seed of best run |\n|---|---|---|---|---|\n" + "\n".join(lines) + "\n")
        section = (f"\n## {label.upper()} path\n\ntuning: {t_tune:.0f} s, held-out evaluation {t_eval:.0f} s; "
                   f"fitness: {problem.fitness.describe()}\n\n{fit_tab}\n"
                   f"held-out seeds (whole path, mean ± std over {len(held_out)} seeds; cm, yaw in rad):\n\n"
                   f"{tab}\nimprovement of the means (eq. 47; > 0: the second is better):\n\n{imp}\n"
                   f"after first convergence (|lateral| < 5 cm; the start offset excluded):\n\n{tab_conv}\n"
                   f"{improvements(conv, [('SMA', 'PSMA'), ('SMA', 'SPSMA'), ('PSMA', 'SPSMA')])}")
        print(section, flush=True)
        report.append(section)
        (out / f"{label}_table.md").write_text(section)
        csv_rows = [(f"{lab} seed {seed}", tr["metrics"] if tr["done"] else "did not finish")
                    for lab, trs in trials.items() for seed, tr in zip(held_out, trs)]
        metrics.metrics_to_csv(csv_rows, out / f"{label}_metrics.csv")
        # figures
        n_it = min(len(r.history) for runs in grouped.values() for r in runs)
        curves = {alg.upper(): [r.history[:n_it] for r in grouped[alg]] for alg, _ in ALGORITHMS}
        plots.fitness_curves(curves, out / f"{label}_fitness.png",
                             title=f"{label.upper()} path: best fitness, median and range of {budget['repeats']} runs")
        shown = {k: trials[k][0]["series"] for k in ("SMA", "PSMA", "SPSMA")}
        finished = {k: trials[k][0]["done"] for k in shown}
        path = problems[name].fitness.scenario.path
        plots.trajectories((path.x, path.y), {k: (v["x"], v["y"]) for k, v in shown.items()},
                           out / f"{label}_trajectory.png",
                           title=f"{label.upper()} path, held-out terrain seed {held_out[0]}", finished=finished)
        plots.errors(shown, out / f"{label}_errors.png", title=f"{label.upper()} path, held-out seed {held_out[0]}",
                     finished=finished)
        if interrupted:
            break
    report.append(f"\ntotal {time.monotonic() - t_all:.0f} s; gains in {gains_dir}; figures in {out}\n")
    (out / "summary.md").write_text("".join(report))
    print(f"{PROG}: wrote {out / 'summary.md'}, figures and CSV in {out}, gains in {gains_dir}"
          f"{' - interrupted' if interrupted else ''}", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
