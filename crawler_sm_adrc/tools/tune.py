"""crawler_tune: tune the SM-ADRC gains with SPSO, classic PSO or CMA-ES on the batched simulator.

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
import shlex
import signal
import sys
import time
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from crawler_sm_adrc.core.metrics import csv_number
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.tuning.cluster import ClusterError
from crawler_sm_adrc.tuning.fitness import OBJECTIVES, FitnessWeights
from crawler_sm_adrc.tuning.problem import (evaluated_on, evaluator, header, make_problem, output_files,
                                            write_gains)

PROG = "crawler_tune"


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
    ap.add_argument("--terrain-seeds", type=cli.non_negative_int, nargs="+", default=list(default_seeds), metavar="SEED",
                    help="terrain (and sensor-noise) seeds of the fitness, which is the mean over them "
                         f"(default: {' '.join(map(str, default_seeds))})")
    ap.add_argument("--bounds", default=None, help="bounds YAML (default: config/tuning/bounds.yaml, "
                    "the paper's ranges)")
    ap.add_argument("--horizon", type=_horizon, default="auto",
                    help="seconds simulated per particle, or 'auto': until 2 s after the reference "
                         "point leaves the path's last turn (default)")
    if plants:
        ap.add_argument("--plant", nargs="+", type=_preset, default=["default"], metavar="PLANT",
                        help="plant presets under config/plant or YAML files (crawler_identify's "
                             "plant/<name>.yaml); with several the fitness "
                             "combines them (--plant-fitness) (default: default)")
        ap.add_argument("--plant-samples", type=cli.non_negative_int, default=0, metavar="N",
                        help="N plants per preset instead: its nominal and N-1 draws from the "
                             "uncertainty crawler_identify wrote in its header (default: 0, none)")
        ap.add_argument("--plant-fitness", choices=("mean", "worst"), default="mean",
                        help="how the plants' fitnesses combine: their mean or the worst (default: mean)")
        ap.add_argument("--plant-widen", action="store_true",
                        help="the --plant-samples plants widened for what a fit cannot see: delay ±1 "
                             "period, driver lag x0.5-2, drives ±20 %% (tuning/robust.py Widening)")
        ap.add_argument("--family", default=None, metavar="FAMILY",
                        help="tune over a plant family instead of --plant/--terrain: first_day "
                             "(config/tuning/first_day_family.yaml) or a YAML file (docs/tuning.md)")
        ap.add_argument("--family-samples", type=cli.int_at_least(3, "at least 3"), default=8, metavar="N",
                        help="--family: members tuned on, its nominal, slowest and liveliest corners "
                             "first (default: 8)")
        ap.add_argument("--no-step-penalty", action="store_true",
                        help="--family: no penalty on the members' v and omega step overshoot and ringing")
    else:
        ap.add_argument("--plant", type=_preset, default="default",
                        help="plant preset under config/plant or a YAML file (default: default)")
    ap.add_argument("--terrain", default="grass", help="terrain preset under config/terrain (default: grass)")
    ap.add_argument("--sensors", default="default",
                    help="sensor preset under config/sensors, e.g. rtk (10 Hz fixes, late, pose held "
                         "between fixes), or a YAML file (default: default)")
    ap.add_argument("--workers", type=cli.positive_int, default=None,
                    help="worker processes (default: all cores; 1 evaluates in this process)")
    ap.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="evaluate on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT) "
                         "instead of local processes; needs the 'cluster' extra (docs/cluster.md)")
    ap.add_argument("--objective", choices=OBJECTIVES, default=FitnessWeights().objective,
                    help="the tracking error whose ITAE is the fitness: position, hypot(lateral, "
                         "longitudinal) (the paper's, default), or lateral, the cross-track error alone "
                         "(docs/tuning.md)")
    ap.add_argument("--engine", choices=("auto", "numpy", "compiled"), default="auto",
                    help="how the swarm is simulated: guidance, controller and plant compiled by numba "
                         "(the 'fast' extra), numpy, or auto: compiled where numba is installed "
                         "(default; docs/compiled.md)")


def _preset(value: str) -> str:
    """A preset name as given; a YAML file in the current directory (crawler_identify writes
    plant/<name>.yaml there) as its absolute path, since presets resolve against the share."""
    given = FilePath(value).expanduser()
    if ("/" in value or given.suffix in (".yaml", ".yml")) and given.is_file():
        return str(given.resolve())
    return value


def _start_file(value: str) -> FilePath:
    """``--start``: a path as given, or relative to the package share (a node's gains_file)."""
    from crawler_sm_adrc.core.resources import resolve
    given = FilePath(value).expanduser()
    for candidate in (given, resolve(given)):
        if candidate.is_file():
            return candidate
    raise argparse.ArgumentTypeError(f"no file '{value}' (neither in the current directory nor "
                                     f"in the package share)")


def build_parser() -> argparse.ArgumentParser:
    ap = cli.parser(PROG, __doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", help="'u', 'v' (the paper's trial paths) or a waypoint file (CSV/YAML)")
    ap.add_argument("--algorithm", choices=("spso", "pso", "cmaes"), default="spso",
                    help="spso: the paper's improved PSO; pso: classic PSO, Clerc's constants; cmaes: "
                         "CMA-ES, --particles candidates per generation (the 'cmaes' extra; "
                         "docs/tuning.md) (default: spso)")
    ap.add_argument("--particles", type=cli.positive_int, default=100, help="swarm size (default: 100)")
    ap.add_argument("--iterations", type=cli.positive_int, default=200,
                    help="iterations (CMA-ES: generations) (default: 200)")
    ap.add_argument("--seed", type=cli.non_negative_int, default=1, help="the swarm's random seed (default: 1)")
    ap.add_argument("--start", type=_start_file, default=None, metavar="FILE",
                    help="gains of the first particle and of every untuned field: a gains file, "
                         "e.g. controller_node's gains_file on the robot (relative: the current "
                         "directory, else the package share, as the node reads it), or a `ros2 param dump` "
                         "of controller_node (default: the path's pre-optimisation gains, "
                         "config/gains/<u|v>_sma.yaml; u_sma for a file)")
    ap.add_argument("--output", default=None,
                    help="gains YAML to write (default: out/tune/<path>_<algorithm>.yaml); the CSV of "
                         "best fitness per iteration and its figure go beside it")
    ap.add_argument("--force", action="store_true", help="overwrite existing output files")
    ap.add_argument("--no-plot", action="store_true", help="no fitness figure (no matplotlib needed)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--against", default=None, metavar="GAINS",
                    help="after tuning, judge the retune against these gains on widened plants of the "
                         "first --plant (tuning/transfer.py); when it does not beat them, --output holds "
                         "GAINS (its header says why) and the retune goes beside it, "
                         "<output>_retune_not_better.yaml")
    ap.add_argument("--against-plants", type=cli.positive_int, default=None, metavar="N",
                    help="plants of the --against check: the nominal, the widening's edges and draws "
                         "(default 13)")
    ap.add_argument("--no-early-stop", dest="early_stop", action="store_false",
                    help="simulate every particle to the end of the horizon (by default a particle's "
                         "run stops once it cannot beat its personal best: the same result, bitwise, "
                         "for less work; not with --cluster; docs/tuning.md)")
    add_problem_arguments(ap, plants=True)
    return ap


class ProgressLog:
    """Callback: a CSV row per iteration (flushed: nothing is lost) and the tqdm bar.

    With early stopping, ``lower_bound_particles`` counts the particles whose value is a lower
    bound (stopped once they could not beat their personal best; the median is then a lower
    bound too) and ``robot_steps_saved`` is the fraction of the iteration's simulation saved;
    both are empty without it.
    """

    FIELDS = ("iteration", "best_fitness", "swarm_median_fitness", "penalised_particles", "elapsed_s",
              "lower_bound_particles", "robot_steps_saved")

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
                              f"{time.monotonic() - self.t0:.3f}",
                              "" if state.lower_bound is None else int(state.lower_bound.sum()),
                              "" if state.steps_saved is None else f"{state.steps_saved:.4f}"])
        self.file.flush()
        if self.bar is not None:
            self.bar.set_postfix(best=f"{state.best_fitness:.4g}", refresh=False)
            self.bar.update(1)
        return False

    def close(self):
        if self.bar is not None:
            self.bar.close()
        self.file.close()


def _signal_name(signum) -> str:
    return "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run(PROG, lambda: _main(argv))


def _main(argv) -> int:
    argv = cli.ignore_ros_args(PROG, sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    args = ap.parse_args(argv)
    from crawler_sm_adrc.tuning import StopOnInterrupt, optimise
    from crawler_sm_adrc.tuning.evolution import optimise_cmaes

    pool = None
    try:
        if not args.quiet:
            cli.require(PROG, "tqdm")
        if args.algorithm == "cmaes":
            cli.require(PROG, "cmaes")
            if args.particles < 2:
                raise ParameterError("--algorithm cmaes needs --particles of at least 2")
        plots = None if args.no_plot else cli.require(PROG, "crawler_sm_adrc.trials.plots", "matplotlib")
        problem = make_problem(args.path, bounds=args.bounds, start=args.start,
                               terrain_seeds=args.terrain_seeds, horizon=args.horizon, plant=args.plant,
                               terrain=args.terrain, sensors=args.sensors, workers=args.workers,
                               plant_samples=args.plant_samples, plant_fitness=args.plant_fitness,
                               seed=args.seed, cluster=args.cluster, engine=args.engine,
                               objective=args.objective, plant_widen=args.plant_widen, family=args.family,
                               family_samples=args.family_samples, step_penalty=not args.no_step_penalty)
        if args.against is not None:
            from crawler_sm_adrc.core.gainfile import load_gains_file

            load_gains_file(args.against)        # an unreadable file refused before any tuning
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
        # CMA-ES ranks a whole generation: no exact early stopping (tuning/evolution.py)
        early_stop = args.early_stop and args.cluster is None and args.algorithm != "cmaes"
        evaluate, pool = evaluator(problem, args.particles,       # --cluster: connected and checked here
                                   early_stop=early_stop)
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
            common = dict(evaluate=evaluate, callback=stop, particles=args.particles,
                          iterations=args.iterations, seed=args.seed, init=problem.init,
                          penalty=2.0 * problem.fitness.penalty)
            if args.algorithm == "cmaes":
                result = optimise_cmaes(None, problem.space.bounds, **common)
            else:
                result = optimise(None, problem.space.bounds, algorithm=args.algorithm,
                                  early_stop=early_stop, **common)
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
                         + f", {problem.fitness.engine} engine"
                         + (f", early stopping saved {result.steps_saved:.1%} of the robot-steps"
                            if result.steps_saved is not None else "")
                         + (f"; INTERRUPTED ({_signal_name(stop.signal)}): best so far" if interrupted else "")])
    write_gains(problem, output, result.best_position, head)
    written = [output, files[1]]
    if plots is not None and len(result.history):
        written.append(plots.fitness_curves(
            {args.algorithm.upper(): [np.asarray(result.history)]}, files[2],
            title=f"{PROG} {problem.path_label}: best fitness per iteration (seed {args.seed}, "
                  f"{args.particles} particles)"))
    print(f"{PROG}: best fitness {result.best_fitness:.6g} after {result.iterations} iterations "
          f"({elapsed:.1f} s"
          + (f", {result.steps_saved:.1%} of robot-steps saved by early stopping"
             if result.steps_saved is not None else "")
          + f"){' - interrupted' if interrupted else ''}; wrote "
          f"{', '.join(map(str, written))}", file=sys.stderr)
    if args.against is not None and not interrupted:
        from crawler_sm_adrc.tuning import transfer

        verdict, _ = transfer.check_against(output, args.against, args.plant[0], tuned_seeds=args.terrain_seeds,
                                            seed=args.seed + 1000, plants=args.against_plants or transfer.CHECK_PLANTS,
                                            path=args.path, terrain=args.terrain, sensors=args.sensors)
        transfer.recommend(verdict, output, args.against, output)
        print(f"{PROG}: {verdict.line}", file=sys.stderr)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
