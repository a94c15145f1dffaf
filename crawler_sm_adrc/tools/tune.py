"""crawler_tune: tune the SM-ADRC gains with SPSO or classic PSO on the batched simulator.

Every particle is a closed-loop simulated trial (guidance + SM-ADRC + plant + seeded terrain +
sensors) from the paper's start; its fitness is ITAE-based (``tuning.fitness``). The best gains
are written as a ROS parameter file for controller_node (``--params-file`` or ``gains_file``),
with a header recording how they were found, and a CSV of the best fitness per iteration beside
it, and a figure of the best fitness per iteration (``<output>_fitness.png``). Existing files are
kept unless ``--force``. Ctrl-C stops after the current iteration and still writes them all
(exit code 130).

    crawler_tune u --algorithm spso --particles 100 --iterations 200 --seed 1 --output u_spsma.yaml
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import csv
import dataclasses
import datetime
import math
import os
import shlex
import signal
import sys
import time
from pathlib import Path as FilePath
from typing import Any, Sequence

import numpy as np

from crawler_sm_adrc.core.metrics import csv_number
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tuning.cluster import ClusterError, check_address

PROG = "crawler_tune"


def _int_at_least(lo: int, what: str):
    """An argparse type: an integer >= ``lo``, with a message naming what was expected."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what} integer, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be a {what} integer, got {value}")
        return value
    return parse


_positive_int = _int_at_least(1, "positive")
_seed = _int_at_least(0, "non-negative")


def _horizon(text: str):
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or 'auto', got {text!r}") from None


def add_problem_arguments(ap: argparse.ArgumentParser, default_seeds: Sequence[int] = (1,),
                          plants: bool = False) -> None:
    """Options shared with crawler_compare: what is simulated and how a particle is scored."""
    ap.add_argument("--terrain-seeds", type=_seed, nargs="+", default=list(default_seeds), metavar="SEED",
                    help="terrain (and sensor-noise) seeds of the fitness, which is the mean over them "
                         f"(default: {' '.join(map(str, default_seeds))})")
    ap.add_argument("--bounds", default=None, help="bounds YAML (default: config/tuning/bounds.yaml, "
                    "the paper's ranges)")
    ap.add_argument("--horizon", type=_horizon, default="auto",
                    help="seconds simulated per particle, or 'auto': until 2 s after the reference "
                         "point leaves the path's last turn (default)")
    if plants:
        ap.add_argument("--plant", nargs="+", default=["default"], metavar="PLANT",
                        help="plant presets under config/plant or YAML files; with several the fitness "
                             "combines them (--plant-fitness) (default: default)")
        ap.add_argument("--plant-samples", type=_int_at_least(0, "non-negative"), default=0, metavar="N",
                        help="N plants per preset instead: its nominal and N-1 draws from the "
                             "uncertainty crawler_identify wrote in its header (default: 0, none)")
        ap.add_argument("--plant-fitness", choices=("mean", "worst"), default="mean",
                        help="how the plants' fitnesses combine: their mean or the worst (default: mean)")
    else:
        ap.add_argument("--plant", default="default", help="plant preset under config/plant (default: default)")
    ap.add_argument("--terrain", default="grass", help="terrain preset under config/terrain (default: grass)")
    ap.add_argument("--sensors", default="default",
                    help="sensor preset under config/sensors, e.g. rtk (10 Hz fixes, late, pose held "
                         "between fixes), or a YAML file (default: default)")
    ap.add_argument("--workers", type=_positive_int, default=None,
                    help="worker processes (default: all cores; 1 evaluates in this process)")
    ap.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="evaluate on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT) "
                         "instead of local processes; needs the 'cluster' extra (docs/cluster.md)")


def build_parser() -> argparse.ArgumentParser:
    ap = cli.parser(PROG, __doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", help="'u', 'v' (the paper's trial paths) or a waypoint file (CSV/YAML)")
    ap.add_argument("--algorithm", choices=("spso", "pso"), default="spso",
                    help="spso: the paper's improved PSO; pso: classic PSO, Clerc's constants (default: spso)")
    ap.add_argument("--particles", type=_positive_int, default=100, help="swarm size (default: 100)")
    ap.add_argument("--iterations", type=_positive_int, default=200, help="iterations (default: 200)")
    ap.add_argument("--seed", type=_seed, default=1, help="the swarm's random seed (default: 1)")
    ap.add_argument("--start", default=None,
                    help="gains file of the first particle and of every untuned field (default: the "
                         "path's pre-optimisation gains, config/gains/<u|v>_sma.yaml; u_sma for a file)")
    ap.add_argument("--output", default=None,
                    help="gains YAML to write (default: out/tune/<path>_<algorithm>.yaml); the CSV of "
                         "best fitness per iteration and its figure go beside it")
    ap.add_argument("--force", action="store_true", help="overwrite existing output files")
    ap.add_argument("--no-plot", action="store_true", help="no fitness figure (no matplotlib needed)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    add_problem_arguments(ap, plants=True)
    return ap


@dataclasses.dataclass
class Problem:
    """What a tuning run needs, all checked before any simulation."""

    path_arg: str
    path_label: str
    fitness: Any            # tuning.fitness.GainFitness
    space: Any              # tuning.fitness.GainSpace
    start_file: FilePath
    start: tuple            # (linear, angular) ChannelGains of the start file
    init: np.ndarray        # the start gains as a particle, clipped into the box
    bounds_file: FilePath
    workers: int
    presets: dict           # plant / terrain / sensors preset names
    cluster: str | None = None   # address of a Dask scheduler (--cluster), or None: local


def path_label(path_arg: str) -> str:
    return path_arg.lower() if path_arg.lower() in ("u", "v") else FilePath(path_arg).stem


def check_path(path_arg: str) -> None:
    if path_arg.lower() in ("u", "v"):
        return
    p = FilePath(path_arg)
    if not p.is_file():
        raise ParameterError(f"unknown path '{path_arg}': expected 'u', 'v' or an existing waypoint "
                             "file (.csv, .yaml)")


def make_problem(path_arg: str, *, bounds=None, start=None, terrain_seeds=(1,), horizon="auto",
                 plant="default", terrain="grass", sensors="default", workers=None,
                 plant_samples: int = 0, plant_fitness: str = "mean", seed: int = 1,
                 cluster=None) -> Problem:
    """Build and check everything (raises ParameterError / ValueError before any work).

    ``plant``: a preset, or a list of them: several (or ``plant_samples``) make the fitness a
    :class:`~crawler_sm_adrc.tuning.robust.RobustFitness` (``plant_fitness``: mean or worst).
    """
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.core.gainfile import load_gains_file
    from crawler_sm_adrc.tuning.fitness import GainFitness, default_bounds_file, load_bounds

    check_path(path_arg)
    label = path_label(path_arg)
    if start is None:
        start = config_path("gains", f"{label if label in ('u', 'v') else 'u'}_sma.yaml")
    start = FilePath(start)
    start_gains = load_gains_file(start)
    bounds_file = FilePath(bounds) if bounds is not None else default_bounds_file()
    space = load_bounds(bounds_file, base=start_gains)
    plants = list(plant) if isinstance(plant, (list, tuple)) else [plant]
    if len(plants) == 1 and not plant_samples:
        plant = plants[0]
        scenario = simulate.make_scenario(path_arg, plant=plant, terrain=terrain, sensors=sensors)
        fitness = GainFitness(scenario, space, seeds=terrain_seeds, horizon=horizon)
    else:
        from crawler_sm_adrc.tuning.robust import RobustFitness, plant_set

        labelled = plant_set(plants, plant_samples, seed)
        fitness = RobustFitness(
            [GainFitness(simulate.make_scenario(path_arg, plant=p, terrain=terrain, sensors=sensors), space,
                         seeds=terrain_seeds, horizon=horizon) for _, p in labelled],
            [label for label, _ in labelled], plant_fitness)
        plant = ", ".join(str(p) for p in plants) + (f" ({plant_samples} samples each)" if plant_samples else "")
    init = np.clip(space.vector(*start_gains), space.bounds.lower, space.bounds.upper)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    if cluster is not None:
        cluster = check_address(cluster)   # the form only; evaluator() connects
    return Problem(path_arg, label, fitness, space, start, start_gains, init, bounds_file,
                   workers or os.cpu_count() or 1, dict(plant=plant, terrain=terrain, sensors=sensors),
                   cluster)


#: Smallest chunk of particles worth a task of its own: a batched step costs about the same for
#: 25 to 100 robots (numpy's per-call overhead), so splitting a 100-particle swarm over two
#: workers gains nothing (benchmarks/bench_tuning.py); terrain seeds split well.
MIN_CHUNK = 100


def evaluator(problem: Problem, rows: int):
    """The evaluation of ``rows`` particles per call: ``(callable, pool or None)``.

    Tasks are (seed, chunk) pairs over a process pool, chunks of at least MIN_CHUNK particles;
    with one worker, or a single task, the swarm is evaluated in this process. With
    ``problem.cluster`` the tasks go to that Dask cluster (connected and checked here: raises
    ClusterError), chunked over its worker threads.
    """
    from crawler_sm_adrc.tuning import ChunkedPoolEvaluator

    from crawler_sm_adrc.tuning.robust import RobustFitness, RobustPoolEvaluator

    terms = problem.fitness.terms()
    if problem.cluster is not None:
        from crawler_sm_adrc.tuning.cluster import ClusterEvaluator

        combine = problem.fitness.combine if isinstance(problem.fitness, RobustFitness) else None
        pool = ClusterEvaluator(terms, problem.cluster, min_chunk=MIN_CHUNK, combine=combine)
        return pool, pool
    per_term = max(1, math.ceil(problem.workers / len(terms)))
    chunk = max(MIN_CHUNK, math.ceil(rows / per_term))
    if problem.workers == 1 or len(terms) * math.ceil(rows / chunk) == 1:
        return problem.fitness, None
    if isinstance(problem.fitness, RobustFitness):     # plants combine by mean or worst, not a mean of terms
        pool = RobustPoolEvaluator(problem.fitness, problem.workers, chunk)
        return pool, pool
    pool = ChunkedPoolEvaluator(terms, workers=problem.workers, chunk_size=chunk)
    return pool, pool


def shown_path(path) -> str:
    """A path as a header shows it: relative to the package's share directory when inside it."""
    from crawler_sm_adrc.core.resources import share_dir

    path = FilePath(path).resolve()
    try:
        return str(path.relative_to(share_dir().resolve()))
    except ValueError:
        return str(path)


def header(problem: Problem, *, algorithm: str, seed: int, particles: int, result, command: str,
           extra: Sequence[str] = (), source: str | None = None) -> str:
    f = problem.fitness
    lines = [
        f"SM-ADRC gains tuned in simulation by {PROG} (crawler_sm_adrc): NOT the paper's values.",
        f"algorithm: {algorithm}; seed: {seed}; particles: {particles}; iterations: "
        f"{result.iterations} (stopped: {result.reason}); evaluations: {result.evaluations}",
        f"best fitness: {result.best_fitness!r}",
        f"fitness: {f.describe()}",
        f"path: {problem.path_arg}; presets: " + ", ".join(f"{k} '{v}'" for k, v in problem.presets.items()),
        *([f"plants tuned on ({len(f.labels)}, {f.combine_mode} fitness): " + "; ".join(f.labels)]
          if hasattr(f, "labels") else []),
        f"tuned: {', '.join(problem.space.names)}",
        f"bounds: {shown_path(problem.bounds_file)}; start and untuned fields: {shown_path(problem.start_file)}",
        *extra,
        f"source: {source or source_revision()}",
        f"date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"command: {command}",
        "Format: ROS parameters (--params-file, ros2 param load, controller_node/reload_gains).",
    ]
    return "\n".join(lines)


class ProgressLog:
    """Callback: a CSV row per iteration (flushed: nothing is lost) and the tqdm bar."""

    FIELDS = ("iteration", "best_fitness", "swarm_median_fitness", "penalised_particles", "elapsed_s")

    def __init__(self, csv_file: FilePath, total: int, desc: str, quiet: bool = False):
        self.file = open(csv_file, "w", newline="")
        self.writer = csv.writer(self.file, lineterminator="\n")
        self.writer.writerow(self.FIELDS)
        self.file.flush()
        self.t0 = time.monotonic()
        self.bar = None
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="it", dynamic_ncols=True)

    def __call__(self, state) -> bool:
        self.writer.writerow([state.iteration, csv_number(state.best_fitness),
                              csv_number(float(np.median(state.fitness))), state.penalised,
                              f"{time.monotonic() - self.t0:.3f}"])
        self.file.flush()
        if self.bar is not None:
            self.bar.set_postfix(best=f"{state.best_fitness:.4g}", refresh=False)
            self.bar.update(1)
        return False

    def close(self):
        if self.bar is not None:
            self.bar.close()
        self.file.close()


def evaluated_on(problem: Problem, pool) -> str:
    """Where the swarm was evaluated, as the header says it."""
    if pool is None:
        return "in one process"
    if problem.cluster is not None:
        return pool.describe()
    return f"pool of {problem.workers} workers"


def _signal_name(signum) -> str:
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


def source_revision() -> str:
    """The git commit of the package's source tree (and whether core/ or config/ differ from it)."""
    import subprocess

    top = FilePath(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(top), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(top), "status", "--porcelain", "--", "crawler_sm_adrc/core",
                                "config/plant", "config/terrain", "config/sensors"], capture_output=True,
                               text=True, timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"git {rev}" + (" (core or presets modified)" if dirty else "")


def write_gains(problem: Problem, file: FilePath, position, head: str) -> FilePath:
    from crawler_sm_adrc.core.gainfile import write_gains_file

    linear, angular = problem.space.gains(position)
    return write_gains_file(file, linear, angular, header=head)


def output_files(output: FilePath) -> tuple[FilePath, FilePath, FilePath]:
    """(gains YAML, fitness CSV, fitness figure) of a tuning run."""
    return output, output.with_suffix(".csv"), output.with_name(output.stem + "_fitness.png")


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run(PROG, lambda: _main(argv))


def _main(argv) -> int:
    argv = cli.ignore_ros_args(PROG, sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    args = ap.parse_args(argv)
    from crawler_sm_adrc.tuning import StopOnInterrupt, optimise

    pool = None
    try:
        if not args.quiet:
            cli.require(PROG, "tqdm")
        plots = None if args.no_plot else cli.require(PROG, "crawler_sm_adrc.trials.plots", "matplotlib")
        problem = make_problem(args.path, bounds=args.bounds, start=args.start,
                               terrain_seeds=args.terrain_seeds, horizon=args.horizon, plant=args.plant,
                               terrain=args.terrain, sensors=args.sensors, workers=args.workers,
                               plant_samples=args.plant_samples, plant_fitness=args.plant_fitness,
                               seed=args.seed, cluster=args.cluster)
        output = FilePath(args.output) if args.output else FilePath("out", "tune",
                                                                      f"{problem.path_label}_{args.algorithm}.yaml")
        if output.suffix.lower() not in (".yaml", ".yml"):
            raise ParameterError(f"--output must be a .yaml file, got '{output}'")
        files = output_files(output)
        for f in files[:2] if args.no_plot else files:
            cli.check_new_file(f, args.force)
        output.parent.mkdir(parents=True, exist_ok=True)
        if not args.quiet:
            print(f"{PROG}: {problem.fitness.describe()}; {problem.space.dim} gains; {args.particles} "
                  f"particles x {args.iterations} iterations", file=sys.stderr)
        evaluate, pool = evaluator(problem, args.particles)   # --cluster: connected and checked here
        log = ProgressLog(files[1], args.iterations, f"{args.algorithm} {problem.path_label}", quiet=args.quiet)
    except (ParameterError, ValueError, OSError, ClusterError) as exc:
        if pool is not None:
            pool.close()
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    command = shlex.join([PROG, *argv])
    t0 = time.monotonic()
    try:
        with StopOnInterrupt(inner=log, signals=(signal.SIGINT, signal.SIGTERM)) as stop:
            result = optimise(None, problem.space.bounds, evaluate=evaluate, callback=stop,
                              algorithm=args.algorithm, particles=args.particles,
                              iterations=args.iterations, seed=args.seed, init=problem.init,
                              penalty=2.0 * problem.fitness.penalty)
    finally:
        log.close()
        if pool is not None:
            pool.close()
    elapsed = time.monotonic() - t0
    interrupted = stop.interrupted and result.reason == "callback"
    head = header(problem, algorithm=args.algorithm, seed=args.seed, particles=args.particles,
                  result=result, command=command,
                  extra=[f"wall time: {elapsed:.1f} s, "
                         + (evaluated_on(problem, pool))
                         + (f"; INTERRUPTED ({_signal_name(stop.signal)}): best so far" if interrupted else "")])
    write_gains(problem, output, result.best_position, head)
    written = [output, files[1]]
    if plots is not None and len(result.history):
        written.append(plots.fitness_curves(
            {args.algorithm.upper(): [np.asarray(result.history)]}, files[2],
            title=f"{PROG} {problem.path_label}: best fitness per iteration (seed {args.seed}, "
                  f"{args.particles} particles)"))
    print(f"{PROG}: best fitness {result.best_fitness:.6g} after {result.iterations} iterations "
          f"({elapsed:.1f} s){' - interrupted' if interrupted else ''}; wrote "
          f"{', '.join(map(str, written))}", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
