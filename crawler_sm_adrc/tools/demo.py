"""The main job: the paper's U and V trials in simulation, with each gain set, as tables and plots.

``crawler_demo`` runs, for each path and each gain set under ``config/gains/`` (the paper's SMA,
PSMA, SPSMA and, once ``crawler_compare`` has run, this package's own tuned sets), one trial from
the paper's start (at rest, 20 cm off the path) on the same seeded uneven ground, prints the
paper's Tables 4/6 (whole run and after first convergence) and writes the figures.

``--backend nodes`` (the default) runs the real ROS 2 nodes (sim_node + guidance_node +
controller_node over DDS on loopback, sim time faster than real time) and computes the table
from what they published; ``--backend core`` runs the same loop in the pure core, no ROS.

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

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.resources import config_path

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
    return ap


def main(argv=None) -> int:
    return cli.run("crawler_demo", lambda: _main(argv))


def _main(argv) -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--field-loop" in argv:      # excite, identify, retune, check: docs/identify.md
        from crawler_sm_adrc.tools import field_loop

        return field_loop.main([a for a in argv if a != "--field-loop"])
    ap = build_parser()
    args = ap.parse_args(cli.ignore_ros_args("crawler_demo", sys.argv[1:] if argv is None else argv))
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
    if args.backend == "nodes" and not args.verbose:
        import rclpy.logging

        # The nodes' INFO lines (start, goal reached, final zero) would bury the tables;
        # warnings and errors still show.
        rclpy.logging.set_logger_level("", rclpy.logging.LoggingSeverity.WARN)
    backend = args.backend + (" via CAN" if args.can else "")
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    for path_name, sets in sets_per_path.items():
        runs = {}
        for name, file in sets.items():
            t0 = time.monotonic()
            runs[name] = r = runner(path_name, file, args.seed, args.terrain)
            status = "reached the end" if r["done"] else "did NOT reach the end"
            print(f"[{path_name.upper()} {name}] {status} in {r['t'][-1]:.1f} s sim "
                  f"({time.monotonic() - t0:.1f} s wall, {backend})", flush=True)
        # A run that did not finish is a "did not finish" row, not its numbers (918 cm, -14387 %).
        rows = {name: r["metrics"] if r["done"] else DNF for name, r in runs.items()}
        title = f"{path_name.upper()} path, {backend} backend, terrain '{args.terrain}' seed {args.seed}"
        print(f"\n## {title}: whole run\n")
        print(metrics.format_table(rows, "whole"))
        print("\n## after first convergence (|lateral| < 5 cm)\n")
        print(metrics.format_table(rows, "converged"))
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
        print(f"\nfigures and CSV in {out}/ ({path_name}_*.png, {path_name}_metrics.csv)\n", flush=True)
    print(f"done in {time.monotonic() - t_start:.1f} s")
    return 0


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
