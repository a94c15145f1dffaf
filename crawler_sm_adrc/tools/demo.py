"""The main job: the paper's U and V trials in simulation, with each gain set, as tables and plots.

``crawler_demo`` runs, for each path and each gain set under ``config/gains/`` (the paper's SMA,
PSMA, SPSMA and, once ``crawler_compare`` has run, this package's own tuned sets), one trial from
the paper's start (at rest, 20 cm off the path) on the same seeded uneven ground, prints the
paper's Tables 4/6 (whole run and after first convergence) and writes the figures.

``--backend nodes`` (the default) runs the real ROS 2 nodes (sim_node + guidance_node +
controller_node over DDS on loopback, sim time faster than real time) and computes the table
from what they published; ``--backend core`` runs the same loop in the pure core, no ROS.

Beside the tables: what the track commands did (share of the time at the limit, total
variation), the paper's own Tables 4/6, why a run did not finish, and whether two tuned sets
are one tuning; and the paper's Fig. 6, the fitness of PSO and SPSO per iteration, from a
small tuning of each path (``--fitness-budget``; ``crawler_compare`` runs the full one).

``crawler_demo --field-loop`` runs the identification loop instead (tools/field_loop.py,
docs/identify.md): excite and record, identify, retune, check on a plant never tuned on.
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import functools
import os
import sys
import time
from pathlib import Path as FilePath

import numpy as np

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.trials import commands, paper

PATHS = ("u", "v")
LABELS = {"sma": "SMA", "psma": "PSMA", "spsma": "SPSMA"}


def available(path_name: str) -> list[str]:
    """The gain-set keys of a path: the stems of config/gains/<path>_<key>.yaml."""
    return sorted(f.stem[len(path_name) + 1:] for f in config_path("gains").glob(f"{path_name}_*.yaml"))


def gain_sets(path_name: str, which: list[str] | None = None) -> dict[str, FilePath]:
    """{label: file} of the gain files for a path, in the order of ``which`` (its first is the
    eq. 47 baseline); without ``which``: all, the paper's first (SMA, the baseline), then this
    package's. An unknown key is a ValueError that lists the valid ones."""
    keys = available(path_name)
    if which:
        unknown = [k for k in which if k.lower() not in keys]
        if unknown:
            raise ValueError(f"unknown gain set(s) {', '.join(unknown)} for path '{path_name}': "
                             f"choose from {', '.join(keys) or 'none (no config/gains/' + path_name + '_*.yaml)'}")
        chosen = list(dict.fromkeys(k.lower() for k in which))
    else:
        paper = list(LABELS)   # the paper's order, SMA (the baseline of eq. 47) first
        chosen = sorted(keys, key=lambda k: (paper.index(k) if k in paper else len(paper), k))
    return {label(k): config_path("gains", f"{path_name}_{k}.yaml") for k in chosen}


def label(key: str) -> str:
    return LABELS.get(key, key.upper().replace("_SIM", " (sim-tuned)"))


def core_backend(path_name: str, gains_file: FilePath, seed: int, terrain: str) -> dict:
    """One trial in the pure core, from the same config/params.yaml as the nodes."""
    from crawler_sm_adrc.sil.reference import core_trial

    return core_trial(path_name, gains_file=gains_file, seed=seed, terrain=terrain)


def nodes_backend(path_name: str, gains_file: FilePath, seed: int, terrain: str, can: bool = False) -> dict:
    """One trial through the nodes over DDS (:func:`crawler_sm_adrc.sil.run_demo_trial`)."""
    from crawler_sm_adrc.sil.run import run_demo_trial

    return run_demo_trial(path_name, gains_file=gains_file, seed=seed, terrain=terrain, can=can)


DNF = "did not finish"


def build_parser():
    ap = cli.parser("crawler_demo", __doc__.split("\n\n")[0])
    ap.add_argument("--backend", choices=("nodes", "core"), default="nodes")
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=PATHS, help="u, v (default both)")
    ap.add_argument("--gains", nargs="+", default=None,
                    help="gain set keys to run, in this order, the first the eq. 47 baseline "
                         "(sma psma spsma ...; default all found, SMA first)")
    ap.add_argument("--seed", type=int, default=1, help="terrain and sensor seed")
    ap.add_argument("--terrain", default="grass", help="terrain preset under config/terrain")
    ap.add_argument("--out", default="out/demo", help="directory for the PNG figures and CSV")
    ap.add_argument("--verbose", action="store_true", help="keep the nodes' INFO log lines")
    ap.add_argument("--can", action="store_true",
                    help="nodes backend: route the commands through can_bridge_node, a virtual CAN "
                         "bus and the simulated M8 board")
    ap.add_argument("--fitness-budget", type=int, nargs=3, default=list(FITNESS_BUDGET),
                    metavar=("PARTICLES", "ITERATIONS", "REPEATS"),
                    help="the small PSO and SPSO tuning of each path drawn as the paper's Fig. 6 "
                         "(<path>_fitness.png; default %(default)s; crawler_compare: 50 120 3)")
    ap.add_argument("--no-fitness", action="store_true", help="no fitness figure (no tuning)")
    ap.add_argument("--field-loop", action="store_true",
                    help="instead: the identification loop (excite, record, identify, retune, "
                         "check; docs/identify.md); its own options: crawler_demo --field-loop --help")
    return ap


#: The demo's tuning for Fig. 6: particles, iterations, runs per algorithm (a few minutes).
FITNESS_BUDGET = (10, 20, 2)
#: A command whose total variation per second exceeds this many limits chatters (the shipped
#: sets stay under 5 limits/s; the paper's V SPSMA gains on this plant: about 200).
CHATTER = 20.0


def quiet_nodes(verbose: bool) -> None:
    """The nodes' INFO lines (start, goal reached, final zero) would bury the tables; warnings
    and errors still show. Every node of this process logs through the root logger's level."""
    if not verbose:
        import rclpy.logging

        rclpy.logging.set_logger_level("", rclpy.logging.LoggingSeverity.WARN)


def command_limit() -> float:
    """The controller's per-track limit as config/params.yaml sets it (the nodes' file)."""
    from crawler_sm_adrc.trials.analysis import controller_limit

    return controller_limit(None, "V")


def run_commands(run: dict, limit: float) -> commands.CommandStats | None:
    """Saturation and total variation of a run's track commands (to the goal if reached)."""
    t = np.asarray(run["t"], dtype=float)
    goal = run["metrics"].get("goal_time") if run.get("done") and run.get("metrics") else None
    return commands.command_stats(t, run["u_left"], run["u_right"], limit, "V", t_start=float(t[0]),
                                  t_end=None if goal is None else float(t[0]) + goal)


def why_not_finished(stats: commands.CommandStats | None) -> str:
    """The reason a run did not reach the end, from its commands: chatter, the limit, or neither."""
    if stats is None:
        return "no track commands to tell why"
    rate = max(stats.tv_rate(k) for k in commands.TRACKS)
    sat = max(stats.saturated.values())
    said = f"TV {rate:.0f} V/s, at the ±{stats.limit:g} V limit {100 * sat:.0f} % of the time"
    if rate > CHATTER * stats.limit:
        return (f"its track commands chatter between the limits ({said}): gains that do not suit "
                f"this plant (docs/tuning.md)")
    if sat > 0.5:
        return f"its track commands sat at the limit ({said})"
    return f"not chatter nor the limit ({said}): see the trajectory and errors figures"


def main(argv=None) -> int:
    return cli.run("crawler_demo", lambda: _main(argv))


def _main(argv) -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--field-loop" in argv:      # excite, identify, retune, check: docs/identify.md
        from crawler_sm_adrc.tools import field_loop

        rest = [a for a in argv if a not in ("--field-loop", "--verbose")]
        if "-h" not in rest and "--help" not in rest:
            cli.require("crawler_demo --field-loop", "rclpy")
            quiet_nodes("--verbose" in argv)
        return field_loop.main(rest)
    ap = build_parser()
    args = ap.parse_args(cli.ignore_ros_args("crawler_demo", argv))
    if args.can and args.backend != "nodes":
        ap.error("--can needs --backend nodes")
    try:
        sets_per_path = {p: gain_sets(p, args.gains) for p in args.paths}
    except ValueError as exc:
        print(f"crawler_demo: error: {exc}", file=sys.stderr)
        return 2
    plots = cli.require("crawler_demo", "crawler_sm_adrc.trials.plots", "matplotlib")  # before any run
    runner = nodes_backend if args.backend == "nodes" else core_backend
    if args.can:
        runner = functools.partial(nodes_backend, can=True)
    if args.backend == "nodes":
        cli.require("crawler_demo", "rclpy")   # ROS from apt or the venv's wheels; else --backend core
    if args.backend == "nodes":
        quiet_nodes(args.verbose)
    if any(n < 1 for n in args.fitness_budget):
        ap.error(f"--fitness-budget must be three positive integers, got {args.fitness_budget}")
    limit = command_limit()
    backend = args.backend + (" via CAN" if args.can else "")
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    for path_name, sets in sets_per_path.items():
        runs, stats = {}, {}
        for name, file in sets.items():
            t0 = time.monotonic()
            runs[name] = r = runner(path_name, file, args.seed, args.terrain)
            stats[name] = run_commands(r, limit)
            status = "reached the end" if r["done"] else "did NOT reach the end"
            why = "" if r["done"] else f": {why_not_finished(stats[name])}"
            print(f"[{path_name.upper()} {name}] {status} in {r['t'][-1]:.1f} s sim "
                  f"({time.monotonic() - t0:.1f} s wall, {backend}){why}", flush=True)
        # A run that did not finish is a "did not finish" row, not its numbers (918 cm, -14387 %).
        rows = {name: r["metrics"] if r["done"] else DNF for name, r in runs.items()}
        title = f"{path_name.upper()} path, {backend} backend, terrain '{args.terrain}' seed {args.seed}"
        print(f"\n## {title}: whole run\n")
        print(paper.beside(metrics.format_table(rows, "whole"), path_name))
        print(paper.caption(path_name))
        for line in same_tuning_lines(sets, rows):
            print(line)
        print("\n## after first convergence (|lateral| < 5 cm)\n")
        print(metrics.format_table(rows, "converged"))
        print("\n## track commands (start to goal; a run that did not finish: all of it)\n")
        print(commands.format_table(stats.items()))
        print(improvement_lines(rows), end="")
        (out / f"{path_name}_metrics.csv").write_text(metrics.metrics_to_csv(rows))
        path = next(iter(runs.values()))["path"]
        pxy = (path.x, path.y)
        finished = {k: bool(r["done"]) for k, r in runs.items()}
        plots.trajectories(pxy, {k: (r["x"], r["y"]) for k, r in runs.items()},
                           out / f"{path_name}_trajectory.png", title=f"{title}: trajectory",
                           finished=finished)
        plots.errors(runs, out / f"{path_name}_errors.png", title=f"{title}: errors", finished=finished)
        plots.tracks(runs, out / f"{path_name}_tracks.png", title=f"{title}: tracks", finished=finished)
        plots.disturbance(runs, out / f"{path_name}_disturbance.png", title=f"{title}: ESO z3",
                          finished=finished)
        if not args.no_fitness:
            fitness_figure(path_name, args.fitness_budget, args.terrain, out / f"{path_name}_fitness.png")
        print(f"\nfigures and CSV in {out}/ ({path_name}_*.png, {path_name}_metrics.csv)\n", flush=True)
    print(f"done in {time.monotonic() - t_start:.1f} s")
    return 0


def fitness_figure(path_name: str, budget, terrain: str, file: FilePath) -> FilePath:
    """The paper's Fig. 6 for a path: PSO and SPSO from the pre-optimisation gains, ``budget``
    (particles, iterations, runs per algorithm), the fitness crawler_compare uses; the tuned
    gains are not kept (crawler_compare makes the package's)."""
    from crawler_sm_adrc.tools.compare import fitness_figure as draw
    from crawler_sm_adrc.tuning import problem as tuning_problem
    from crawler_sm_adrc.tuning.comparison import tune_path

    particles, iterations, repeats = budget
    t0 = time.monotonic()
    problem = tuning_problem.make_problem(path_name, terrain=terrain, terrain_seeds=(1,))
    grouped, _ = tune_path(problem, dict(particles=particles, iterations=iterations, repeats=repeats), 1,
                           quiet=True)
    best = {alg: min(r.best_fitness for r in runs) for alg, runs in grouped.items()}
    f = draw(grouped, file, f"{path_name.upper()} path (Fig. 6): best fitness, median and range of "
                            f"{repeats} runs, {particles} particles x {iterations} iterations")
    print(f"[{path_name.upper()} fitness] PSO {best['pso']:.4g}, SPSO {best['spso']:.4g} after "
          f"{iterations} iterations of {particles} particles, {repeats} runs each "
          f"({time.monotonic() - t0:.0f} s wall): {f}", flush=True)
    return f


def same_tuning_lines(sets: dict, rows: dict) -> list[str]:
    """Whether the sim-tuned sets of a path are one tuning or two: identical gains are said to
    be; different gains, with how far apart their tuning fitnesses and whole-run rows are."""
    from crawler_sm_adrc.core.gainfile import load_gains_file

    tuned = {k: f for k, f in sets.items() if k.endswith("(sim-tuned)")}
    names = list(tuned)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ga, gb = load_gains_file(tuned[a]), load_gains_file(tuned[b])
            if ga == gb:
                out.append(f"\n{a} and {b} have identical gains ({tuned[a].name}, {tuned[b].name}): "
                           f"the two swarms found the same point, so their rows are one tuning.")
                continue
            fa, fb = _best_fitness(tuned[a]), _best_fitness(tuned[b])
            diff = _largest_difference(ga, gb)
            agree = (f"their tuning fitnesses {fa:.5g} and {fb:.5g} differ by "
                     f"{100 * abs(fa - fb) / min(fa, fb):.2g} %" if fa and fb else "")
            apart = _row_difference(rows.get(a), rows.get(b))
            out.append(f"\n{a} and {b} are two tunings with different gains (most apart: {diff})"
                       + (f"; {agree}" if agree else "")
                       + (f"; their whole-run rows differ by at most {apart:.2f} (cm, rad)"
                          if apart is not None else "")
                       + ": where the numbers agree, both swarms ended in the same valley of the fitness.")
    return out


def _row_difference(a, b) -> float | None:
    """The largest difference of two runs' whole-run table cells, in the table's units."""
    if not isinstance(a, dict) or not isinstance(b, dict):
        return None
    return max(abs(a["whole"][k] - b["whole"][k]) * scale for k, _, scale in metrics.TABLE_COLUMNS)


def _best_fitness(file: FilePath) -> float | None:
    """The ``# best fitness:`` of a tuned gains file's header (None without one)."""
    for line in file.read_text().splitlines():
        if line.startswith("# best fitness:"):
            try:
                return float(line.split(":", 1)[1])
            except ValueError:
                return None
    return None


def _largest_difference(ga, gb) -> str:
    import dataclasses

    diffs = []
    for ch, a, b in zip(("linear", "angular"), ga, gb):
        for f in dataclasses.fields(a):
            x, y = getattr(a, f.name), getattr(b, f.name)
            if x != y:
                diffs.append((abs(x - y) / max(abs(x), abs(y)), f"{ch}.{f.name} {x:.4g} vs {y:.4g}"))
    return ", ".join(d for _, d in sorted(diffs, reverse=True)[:2])


def improvement_lines(rows: dict) -> str:
    """Eq. 47 of every finished run over the first (the baseline); '' when there is none."""
    baseline = next(iter(rows))
    others = [k for k in rows if k != baseline]
    if not others:
        return ""
    if isinstance(rows[baseline], str):
        return f"\nImprovement over {baseline} (eq. 47): n/a, the baseline {rows[baseline]}\n"
    lines = [f"\nImprovement over {baseline} (eq. 47), whole run:"]
    for name in others:
        m = rows[name]
        if isinstance(m, str):
            lines.append(f"  {name}: {m}")
            continue
        parts = []
        for key in ("max_position", "mean_position", "max_yaw"):
            try:
                parts.append(f"{key} {metrics.improvement(rows[baseline]['whole'][key], m['whole'][key]):+.1f} %")
            except ValueError:
                parts.append(f"{key} n/a")
        lines.append(f"  {name}: " + ", ".join(parts))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
