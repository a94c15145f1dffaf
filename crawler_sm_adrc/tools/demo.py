"""The main job: the paper's U and V trials in simulation, with each gain set, as tables and plots.

``crawler_demo`` runs, for each path and each gain set under ``config/gains/`` (the paper's SMA,
PSMA, SPSMA and, once ``crawler_compare`` has run, this package's own tuned sets), one trial from
the paper's start (at rest, 20 cm off the path) on the same seeded uneven ground, prints the
paper's Tables 4/6 (whole run and after first convergence) and writes the figures.

``--backend nodes`` (the default) runs the real ROS 2 nodes (sim_node + guidance_node +
controller_node over DDS on loopback, sim time faster than real time) and computes the table
from what they published; ``--backend core`` runs the same loop in the pure core, no ROS.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path as FilePath

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.resources import config_path

PATHS = ("u", "v")
LABELS = {"sma": "SMA", "psma": "PSMA", "spsma": "SPSMA"}


def gain_sets(path_name: str, which: list[str] | None = None) -> dict[str, FilePath]:
    """{label: file} of the gain files for a path: the paper's first, then this package's."""
    found = {}
    for file in sorted(config_path("gains").glob(f"{path_name}_*.yaml")):
        key = file.stem[len(path_name) + 1:]
        if which and key not in which:
            continue
        found[LABELS.get(key, key.upper().replace("_SIM", " (sim-tuned)"))] = file
    paper = list(LABELS.values())  # the paper's order, SMA (the baseline of eq. 47) first
    order = sorted(found, key=lambda k: (paper.index(k) if k in paper else len(paper), k))
    return {k: found[k] for k in order}


def core_backend(path_name: str, gains_file: FilePath, seed: int, terrain: str) -> dict:
    """One trial in the pure core, from the same config/params.yaml as the nodes."""
    from crawler_sm_adrc.sil.reference import core_trial

    return core_trial(path_name, gains_file=gains_file, seed=seed, terrain=terrain)


def nodes_backend(path_name: str, gains_file: FilePath, seed: int, terrain: str, can: bool = False) -> dict:
    """One trial through the nodes over DDS (:func:`crawler_sm_adrc.sil.run_demo_trial`)."""
    from crawler_sm_adrc.sil.run import run_demo_trial

    return run_demo_trial(path_name, gains_file=gains_file, seed=seed, terrain=terrain, can=can)


def main(argv=None) -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ap = argparse.ArgumentParser(prog="crawler_demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", choices=("nodes", "core"), default="nodes")
    ap.add_argument("--paths", nargs="+", default=list(PATHS), help="u, v (default both)")
    ap.add_argument("--gains", nargs="+", default=None,
                    help="gain set keys to run (sma psma spsma ...; default all found)")
    ap.add_argument("--seed", type=int, default=1, help="terrain and sensor seed")
    ap.add_argument("--terrain", default="grass", help="terrain preset under config/terrain")
    ap.add_argument("--out", default="out/demo", help="directory for the PNG figures and CSV")
    ap.add_argument("--verbose", action="store_true", help="keep the nodes' INFO log lines")
    ap.add_argument("--can", action="store_true",
                    help="nodes backend: route the commands through can_bridge_node, a virtual CAN "
                         "bus and the simulated M8 board")
    args = ap.parse_args(argv)

    from crawler_sm_adrc.tools import plots

    runner = nodes_backend if args.backend == "nodes" else core_backend
    if args.can:
        if args.backend != "nodes":
            ap.error("--can needs --backend nodes")
        runner = functools.partial(nodes_backend, can=True)
    if args.backend == "nodes" and not args.verbose:
        import rclpy.logging

        # The nodes' INFO lines (start, goal reached, final zero) would bury the tables;
        # warnings and errors still show.
        rclpy.logging.set_logger_level("", rclpy.logging.LoggingSeverity.WARN)
    backend = args.backend + (" via CAN" if args.can else "")
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    for path_name in args.paths:
        sets = gain_sets(path_name, args.gains)
        if not sets:
            print(f"no gain files for path '{path_name}' under {config_path('gains')}", file=sys.stderr)
            return 2
        runs = {}
        for label, file in sets.items():
            t0 = time.monotonic()
            runs[label] = r = runner(path_name, file, args.seed, args.terrain)
            status = "reached the end" if r["done"] else "did NOT reach the end"
            print(f"[{path_name.upper()} {label}] {status} in {r['t'][-1]:.1f} s sim "
                  f"({time.monotonic() - t0:.1f} s wall, {backend})", flush=True)
        rows = {label: r["metrics"] for label, r in runs.items()}
        title = f"{path_name.upper()} path, {backend} backend, terrain '{args.terrain}' seed {args.seed}"
        print(f"\n## {title}: whole run\n")
        print(metrics.format_table(rows, "whole"))
        print("\n## after first convergence (|lateral| < 5 cm)\n")
        print(metrics.format_table(rows, "converged"))
        baseline = next(iter(rows))
        print(f"\nImprovement over {baseline} (eq. 47), whole run:")
        for label, m in rows.items():
            if label == baseline:
                continue
            parts = []
            for key in ("max_position", "mean_position", "max_yaw"):
                try:
                    parts.append(f"{key} {metrics.improvement(rows[baseline]['whole'][key], m['whole'][key]):+.1f} %")
                except ValueError:
                    parts.append(f"{key} n/a")
            print(f"  {label}: " + ", ".join(parts))
        (out / f"{path_name}_metrics.csv").write_text(metrics.metrics_to_csv(rows))
        path = next(iter(runs.values()))["path"]
        pxy = (path.x, path.y)
        plots.trajectories(pxy, {k: (r["x"], r["y"]) for k, r in runs.items()},
                           out / f"{path_name}_trajectory.png", title=f"{title}: trajectory")
        plots.errors(runs, out / f"{path_name}_errors.png", title=f"{title}: errors")
        plots.tracks(runs, out / f"{path_name}_tracks.png", title=f"{title}: tracks")
        plots.disturbance(runs, out / f"{path_name}_disturbance.png", title=f"{title}: ESO z3")
        print(f"\nfigures and CSV in {out}/ ({path_name}_*.png, {path_name}_metrics.csv)\n", flush=True)
    print(f"done in {time.monotonic() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
