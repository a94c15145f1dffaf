"""crawler_report: bags -> the paper's Tables 4/6 (Markdown + CSV), eq. 47 improvements, figures.

No ROS needed (rosbags reads the bags). The analysis is :mod:`crawler_sm_adrc.trials.analysis`
(what each bag gives, and how), the files :mod:`crawler_sm_adrc.trials.render`. Exit code: 0,
or 1 if a bag gave no metrics (not a bag, empty, no trajectory, no path), 2 for bad arguments.
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import sys
from pathlib import Path as FilePath
from typing import Sequence

from crawler_sm_adrc.core import params as param_specs
cli.require("crawler_report", "rosbags")   # the `tools` extra: one line, not a traceback
from crawler_sm_adrc.trials.analysis import ReportError, analyse, reference_path  # noqa: E402
from crawler_sm_adrc.trials.bagread import BagError  # noqa: E402
from crawler_sm_adrc.trials.render import figures, markdown, write_csv  # noqa: E402


def _parser():
    ap = cli.parser(
        "crawler_report",
        "Turn rosbag2 bags (MCAP or sqlite3) of crawler runs into the paper's metrics "
                    "tables (Markdown on stdout, CSV), eq. 47 improvements (first bag = baseline) "
                    "and PNG figures. No ROS needed.")
    ap.add_argument("bags", nargs="+", help="bag directories (or single .mcap/.db3 files)")
    ap.add_argument("-o", "--out", default="report", help="directory for CSV and PNG (default: report)")
    ap.add_argument("--path-file", help="reference path (CSV/YAML waypoints, or 'u'/'v') when a bag "
                    "has no path topic (also overrides it)")
    ap.add_argument("--params-file", help="the nodes' parameter YAML for guidance/path parameters "
                    "(default: the package's config/params.yaml)")
    ap.add_argument("--v0", type=float, help="speed of the reference point (m/s); default: the run's")
    ap.add_argument("--namespace", help="use the topics in this namespace (when a bag has several)")
    ap.add_argument("--names", nargs="+", help="run names for the tables (default: bag names)")
    ap.add_argument("--converge-threshold", type=float, default=0.05,
                    help="|lateral| below this (m) counts as converged (default 0.05)")
    ap.add_argument("--no-plots", action="store_true", help="tables only")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run("crawler_report", lambda: _main(argv))


def _main(argv) -> int:
    opts = _parser().parse_args(cli.ignore_ros_args("crawler_report", sys.argv[1:] if argv is None else argv))
    if opts.names and len(opts.names) != len(opts.bags):
        print(f"crawler_report: error: {len(opts.names)} --names for {len(opts.bags)} bags", file=sys.stderr)
        return 2
    if opts.path_file is not None:
        try:
            reference_path(opts.path_file, opts.params_file)   # a bad file: said once, up front
        except (ReportError, param_specs.ParameterError) as exc:
            print(f"crawler_report: error: {exc}", file=sys.stderr)
            return 2
    names = opts.names or _unique([FilePath(b).name or str(b) for b in opts.bags])
    runs, failed = [], []
    for bag, name in zip(opts.bags, names):
        try:
            runs.append(analyse(bag, name=name, path_file=opts.path_file, params_file=opts.params_file,
                                v0=opts.v0, namespace=opts.namespace,
                                converge_threshold=opts.converge_threshold))
        except (BagError, ReportError, param_specs.ParameterError) as exc:
            failed.append((name, str(exc)))
            print(f"crawler_report: error: {exc}", file=sys.stderr)
        else:
            for n in runs[-1].notes:
                if n.startswith("WARNING: "):
                    print(f"crawler_report: warning: {name}: {n[len('WARNING: '):]}", file=sys.stderr)
    out = FilePath(opts.out)
    files = []
    if runs:
        try:
            out.mkdir(parents=True, exist_ok=True)
            files += write_csv(runs, out)
            if not opts.no_plots:
                files += figures(runs, out)
        except OSError as exc:
            print(f"crawler_report: error: cannot write to {out}: {exc}", file=sys.stderr)
            return 1
    text = markdown(runs, failed, opts.converge_threshold)
    if files:
        text += "## Files\n\n" + "\n".join(f"- {f}" for f in files) + "\n"
    sys.stdout.write(text)
    no_metrics = [r.name for r in runs if not r.metrics]
    if no_metrics:
        print(f"crawler_report: error: no metrics for {', '.join(no_metrics)} (no reference path)",
              file=sys.stderr)
    return 1 if failed or no_metrics else 0


def _unique(names: list[str]) -> list[str]:
    out, seen = [], {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}_{seen[n]}")
    return out


if __name__ == "__main__":
    sys.exit(main())
