"""A tuning problem, checked before any simulation: the path, the gain space, the fitness over
one plant or several, where the swarm is evaluated, and the gains file it ends in.

``crawler_tune``, ``crawler_compare``, the field loop and the benchmarks build their runs with
:func:`make_problem` and :func:`evaluator`; the file's header (:func:`header`) records how the
gains were found.
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import os
from pathlib import Path as FilePath
from typing import Any, Sequence

import numpy as np

from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tuning.cluster import check_address

TUNER = "crawler_tune"   # the tool a gains file's header names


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
                 cluster=None, engine="auto", objective=None, plant_widen: bool = False, family=None,
                 family_samples: int = 8, step_penalty: bool = True) -> Problem:
    """Build and check everything (raises ParameterError / ValueError before any work).

    ``plant``: a preset, or a list of them: several (or ``plant_samples``) make the fitness a
    :class:`~crawler_sm_adrc.tuning.robust.RobustFitness` (``plant_fitness``: mean or worst).
    ``engine``: how the swarm is simulated (:func:`~crawler_sm_adrc.tuning.fitness.resolve_engine`).
    ``objective``: the error the fitness integrates, 'position' or 'lateral'
    (:attr:`~crawler_sm_adrc.tuning.fitness.FitnessWeights.objective`; None: its default).
    ``plant_widen``: the ``plant_samples`` widened (:class:`~crawler_sm_adrc.tuning.robust.Widening`).
    ``family``: a plant family (:mod:`~crawler_sm_adrc.tuning.family`; ``plant`` and ``terrain``
    are then its own): ``family_samples`` members, ``plant_fitness`` over them, and with
    ``step_penalty`` the penalty on their steps' overshoot and ringing.
    """
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.core.gainfile import load_running_gains
    from crawler_sm_adrc.core.params import validate
    from crawler_sm_adrc.tuning.fitness import FitnessWeights, GainFitness, default_bounds_file, load_bounds

    weights = validate(FitnessWeights, {} if objective is None else {"objective": objective},
                       where="fitness")
    check_path(path_arg)
    label = path_label(path_arg)
    if start is None:
        start = config_path("gains", f"{label if label in ('u', 'v') else 'u'}_sma.yaml")
    start = FilePath(start)
    start_gains = load_running_gains(start)      # a gains file or a node's `ros2 param dump`
    bounds_file = FilePath(bounds) if bounds is not None else default_bounds_file()
    space = load_bounds(bounds_file, base=start_gains)
    plants = list(plant) if isinstance(plant, (list, tuple)) else [plant]
    if family is not None:
        from crawler_sm_adrc.tuning import family as families

        fam = families.load_family(family)
        fitness = families.family_fitness(
            path_arg, space, fam, family_samples, terrain_seeds=terrain_seeds, horizon=horizon,
            weights=weights, engine=engine, combine=plant_fitness, sensors=sensors,
            limits=families.StepLimits() if step_penalty else None)
        plant, terrain = f"family {fam.name} ({family_samples} members)", ", ".join(fam.terrains)
    elif len(plants) == 1 and not plant_samples:
        plant = plants[0]
        scenario = simulate.make_scenario(path_arg, plant=plant, terrain=terrain, sensors=sensors)
        fitness = GainFitness(scenario, space, seeds=terrain_seeds, horizon=horizon, weights=weights,
                              engine=engine)
    else:
        from crawler_sm_adrc.tuning.robust import RobustFitness, Widening, plant_set

        labelled = plant_set(plants, plant_samples, seed, Widening() if plant_widen else None)
        fitness = RobustFitness(
            [GainFitness(simulate.make_scenario(path_arg, plant=p, terrain=terrain, sensors=sensors), space,
                         seeds=terrain_seeds, horizon=horizon, weights=weights, engine=engine)
             for _, p in labelled],
            [label for label, _ in labelled], plant_fitness)
        plant = ", ".join(str(p) for p in plants) + (
            f" ({plant_samples} {'widened ' if plant_widen else ''}samples each)" if plant_samples else "")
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


def evaluator(problem: Problem, rows: int, early_stop: bool = False):
    """The evaluation of ``rows`` particles per call: ``(callable, pool or None)``.

    Tasks are (seed, chunk) pairs over a process pool, chunks of at least MIN_CHUNK particles;
    with one worker, or a single task, the swarm is evaluated in this process. With
    ``problem.cluster`` the tasks go to that Dask cluster (connected and checked here: raises
    ClusterError), chunked over its worker threads. ``early_stop``: the callable has the
    ``bounded`` method of exact early stopping (:mod:`~crawler_sm_adrc.tuning.early`); over a
    pool, each worker runs a group of the terms (not on a cluster).
    """
    from crawler_sm_adrc.tuning import ChunkedPoolEvaluator

    from crawler_sm_adrc.tuning.robust import RobustFitness, RobustPoolEvaluator

    terms = problem.fitness.terms()
    if problem.cluster is not None:
        from crawler_sm_adrc.tuning.cluster import ClusterEvaluator

        if early_stop:
            raise ParameterError("early stopping runs in this process or a local pool, not on a "
                                 "cluster (use --no-early-stop with --cluster)")

        combine = problem.fitness.combine if isinstance(problem.fitness, RobustFitness) else None
        pool = ClusterEvaluator(terms, problem.cluster, min_chunk=MIN_CHUNK, combine=combine)
        return pool, pool
    per_term = max(1, math.ceil(problem.workers / len(terms)))
    chunk = max(MIN_CHUNK, math.ceil(rows / per_term))
    if problem.workers == 1 or len(terms) * math.ceil(rows / chunk) == 1:
        return problem.fitness, None
    if isinstance(problem.fitness, RobustFitness) or early_stop:   # plants: mean or worst, not a mean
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
        f"SM-ADRC gains tuned in simulation by {TUNER} (crawler_sm_adrc): NOT the paper's values.",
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


def evaluated_on(problem: Problem, pool) -> str:
    """Where the swarm was evaluated, as the header says it."""
    if pool is None:
        return "in one process"
    if problem.cluster is not None:
        return pool.describe()
    return f"pool of {problem.workers} workers"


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
