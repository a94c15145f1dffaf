"""crawler_compare: the paper's comparison (Tables 3-6, Figs. 6, 9-12) reproduced in simulation.

For each path (U, V): tune the gains with classic PSO and with SPSO (same budget, same seeds,
both starting from the pre-optimisation gains of Tables 3/5; several repeated runs each,
interleaved so that their swarms share one batched simulation per iteration); then evaluate SMA (the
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
import dataclasses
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
from crawler_sm_adrc.trials import paper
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
    ap.add_argument("--particles", type=cli.positive_int, default=None,
                    help=f"swarm size per run (default {FULL['particles']})")
    ap.add_argument("--iterations", type=cli.positive_int, default=None,
                    help=f"iterations per run (default {FULL['iterations']})")
    ap.add_argument("--repeats", type=cli.positive_int, default=None,
                    help=f"tuning runs per algorithm, seeds seed..seed+repeats-1 (default {FULL['repeats']})")
    ap.add_argument("--seed", type=cli.non_negative_int, default=1, help="first swarm seed (default 1)")
    ap.add_argument("--held-out", type=cli.positive_int, default=None,
                    help=f"held-out terrain seeds for the table (default {FULL['held_out']})")
    ap.add_argument("--held-out-start", type=cli.non_negative_int, default=101,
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


@dataclasses.dataclass
class Setup:
    """A checked command line: the budget, the tuning problems, where everything goes."""

    args: argparse.Namespace
    budget: dict
    problems: dict                # path argument -> tuning Problem
    out: FilePath
    gains_dir: FilePath
    held_out: list[int]
    presets: dict
    command: str
    source: str


@dataclasses.dataclass
class Tuned:
    """Both algorithms' runs on one path, and the best gains of each."""

    grouped: dict                 # algorithm -> [Result] of its repeated runs
    gains: dict                   # method (PSMA, SPSMA) -> the best run's gains
    fitness_rows: list[str]       # the fitness table's rows
    seconds: float
    interrupted: bool


@dataclasses.dataclass
class Evaluated:
    """Every gain set's held-out trials on one path, summarised."""

    trials: dict
    whole: dict
    converged: dict
    seconds: float


def _main(argv) -> int:
    argv = cli.ignore_ros_args(PROG, sys.argv[1:] if argv is None else argv)
    if "--step-response" in argv:     # its own options: a check of gain sets, not a comparison
        from crawler_sm_adrc.tools import step_response

        return step_response._main([a for a in argv if a != "--step-response"])
    try:
        setup = prepare(build_parser().parse_args(argv), argv)
    except (ParameterError, ValueError, OSError, ClusterError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    report = [report_head(setup)]
    t_all = time.monotonic()
    interrupted = False
    for problem in setup.problems.values():
        tuned = tune(problem, setup)
        evaluated = evaluate(problem, setup, tuned)
        section = path_section(problem, setup, tuned, evaluated)
        print(section, flush=True)
        report.append(section)
        write_path_files(problem, setup, tuned, evaluated, section)
        if tuned.interrupted:
            interrupted = True
            break
    report.append(f"\ntotal {time.monotonic() - t_all:.0f} s; gains in {setup.gains_dir}; figures in {setup.out}\n")
    (setup.out / "summary.md").write_text("".join(report))
    print(f"{PROG}: wrote {setup.out / 'summary.md'}, figures and CSV in {setup.out}, gains in {setup.gains_dir}"
          f"{' - interrupted' if interrupted else ''}", file=sys.stderr)
    return 130 if interrupted else 0


def prepare(args: argparse.Namespace, argv: Sequence[str]) -> Setup:
    """The budget, the problems and the output directories, every check before any work
    (ParameterError / ValueError / OSError / ClusterError naming the problem)."""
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
    source = tuning_problem.source_revision()   # at the start: others may commit while this runs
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
    return Setup(args=args, budget=budget, problems=problems, out=out, gains_dir=gains_dir,
                 held_out=held_out, presets=presets, command=shlex.join([PROG, *argv]), source=source)


def report_head(setup: Setup) -> str:
    b, a, h = setup.budget, setup.args, setup.held_out
    return (f"# {PROG}: the paper's comparison in simulation\n\n"
            f"command: `{setup.command}`  \nsource: {setup.source}  \n"
            f"date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}  \n"
            f"budget per tuning run: {b['particles']} particles x {b['iterations']} iterations, "
            f"{b['repeats']} runs per algorithm (swarm seeds {a.seed}..{a.seed + b['repeats'] - 1}), "
            f"tuning terrain seeds {a.terrain_seeds}; held-out terrain seeds {h[0]}..{h[-1]}\n")


def tune(problem, setup: Setup) -> Tuned:
    """PSO and SPSO, ``repeats`` runs each; the best run's gains of each written to
    ``<gains_dir>/<path>_{psma,spsma}_sim.yaml``."""
    label, budget = problem.path_label, setup.budget
    t0 = time.monotonic()
    grouped, interrupted = tune_path(problem, budget, setup.args.seed, quiet=False)
    gains, rows = {}, []
    for alg, method in ALGORITHMS:
        runs = grouped[alg]
        best = min(runs, key=lambda r: r.best_fitness)
        gains[method] = problem.space.gains(best.best_position)
        finals = np.array([r.best_fitness for r in runs])
        rows.append(f"| {alg.upper()} | {np.median(finals):.4g} | {finals.min():.4g} - {finals.max():.4g} | "
                    f"{int(np.median([levels_off(r.history) for r in runs]))} | {best.seed} |")
        head = tuning_problem.header(problem, algorithm=alg, seed=best.seed, particles=budget["particles"],
                                     result=best, command=setup.command,
                                     extra=[f"best of {len(runs)} {alg.upper()} runs (seeds {[r.seed for r in runs]}) "
                                            f"of {PROG}; held-out terrain seeds {setup.held_out[0]}..{setup.held_out[-1]} "
                                            f"(table: {label}_table.md of its output, docs/tuning.md)"],
                                     source=setup.source)
        tuning_problem.write_gains(problem, setup.gains_dir / f"{label}_{method.lower()}_sim.yaml",
                                   best.best_position, head)
    return Tuned(grouped=grouped, gains=gains, fitness_rows=rows, seconds=time.monotonic() - t0,
                 interrupted=interrupted)


def evaluate(problem, setup: Setup, tuned: Tuned) -> Evaluated:
    """SMA, PSMA, SPSMA and the paper's own PSMA/SPSMA on the held-out seeds, whole path."""
    from crawler_sm_adrc.core.gainfile import load_gains_file

    sets = {"SMA": problem.start, "PSMA": tuned.gains["PSMA"], "SPSMA": tuned.gains["SPSMA"]}
    for method in ("PSMA", "SPSMA"):
        paper_file = config_path("gains", f"{problem.path_label}_{method.lower()}.yaml")
        if paper_file.is_file():
            sets[f"paper {method}"] = load_gains_file(paper_file)
    t0 = time.monotonic()
    trials = evaluate_sets(problem.path_arg, setup.presets, sets, setup.held_out, problem.workers,
                           problem.cluster)
    return Evaluated(trials=trials, whole={k: summarise(v) for k, v in trials.items()},
                     converged={k: summarise(v, "converged") for k, v in trials.items()},
                     seconds=time.monotonic() - t0)


PAIRS = [("SMA", "PSMA"), ("SMA", "SPSMA"), ("PSMA", "SPSMA")]


def path_section(problem, setup: Setup, tuned: Tuned, ev: Evaluated) -> str:
    """The path's Markdown: fitness table, held-out tables, eq. 47, the paper's own table."""
    n = len(setup.held_out)
    label = problem.path_label
    fit_tab = ("| algorithm | median final fitness | min - max | median iteration within 1 % of final | "
               "seed of best run |\n|---|---|---|---|---|\n" + "\n".join(tuned.fitness_rows) + "\n")
    papers = paper.beside(metrics.format_table([], "whole"), label)
    return (f"\n## {label.upper()} path\n\ntuning: {tuned.seconds:.0f} s, held-out evaluation {ev.seconds:.0f} s; "
            f"fitness: {problem.fitness.describe()}\n\n{fit_tab}\n"
            f"held-out seeds (whole path, mean ± std over {n} seeds; cm, yaw in rad):\n\n"
            f"{table(ev.whole, n)}\nimprovement of the means (eq. 47; > 0: the second is better):\n\n"
            f"{improvements(ev.whole, PAIRS)}\n"
            f"after first convergence (|lateral| < 5 cm; the start offset excluded):\n\n{table(ev.converged, n)}\n"
            f"{improvements(ev.converged, PAIRS)}\n"
            f"the paper's own Table {paper.table_number(label)} (field trials on its robot and ground):\n\n"
            f"{papers}")


def fitness_figure(grouped: dict, file, title: str):
    """Fig. 6 of tuning runs grouped by algorithm: their best fitness per iteration (the
    iterations every run reached)."""
    from crawler_sm_adrc.trials import plots

    n_it = min(len(r.history) for runs in grouped.values() for r in runs)
    curves = {alg.upper(): [r.history[:n_it] for r in grouped[alg]] for alg, _ in ALGORITHMS}
    return plots.fitness_curves(curves, file, title=title)


def write_path_files(problem, setup: Setup, tuned: Tuned, ev: Evaluated, section: str) -> None:
    """The path's table, CSV and figures (fitness, trajectories and errors on the first
    held-out seed)."""
    from crawler_sm_adrc.trials import plots

    label, out, held_out = problem.path_label, setup.out, setup.held_out
    (out / f"{label}_table.md").write_text(section)
    csv_rows = [(f"{lab} seed {seed}", tr["metrics"] if tr["done"] else "did not finish")
                for lab, trs in ev.trials.items() for seed, tr in zip(held_out, trs)]
    metrics.metrics_to_csv(csv_rows, out / f"{label}_metrics.csv")
    fitness_figure(tuned.grouped, out / f"{label}_fitness.png",
                   f"{label.upper()} path: best fitness, median and range of {setup.budget['repeats']} runs")
    shown = {k: ev.trials[k][0]["series"] for k in ("SMA", "PSMA", "SPSMA")}
    finished = {k: ev.trials[k][0]["done"] for k in shown}
    path = problem.fitness.scenario.path
    plots.trajectories((path.x, path.y), {k: (v["x"], v["y"]) for k, v in shown.items()},
                       out / f"{label}_trajectory.png",
                       title=f"{label.upper()} path, held-out terrain seed {held_out[0]}", finished=finished)
    plots.errors(shown, out / f"{label}_errors.png", title=f"{label.upper()} path, held-out seed {held_out[0]}",
                 finished=finished)


if __name__ == "__main__":
    sys.exit(main())
