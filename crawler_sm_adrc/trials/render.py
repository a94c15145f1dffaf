"""Analysed runs -> the report's files: the paper's Tables 4/6 and eq. 47 improvements as
Markdown and CSV, and every figure the data allows (:mod:`.plots`)."""

from __future__ import annotations

import csv
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.trials import commands, paper
from crawler_sm_adrc.trials.analysis import (IMPROVED, LEVELS, NOT_SEEN, TOPICS, Run, hold, improvements,
                                             paper_path)


def _improvement_table(runs: Sequence[Run], section: str) -> str:
    head = ["Run"] + [h for _, h in IMPROVED]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for name, row in improvements(runs, section):
        lines.append("| " + " | ".join([name] + ["n/a" if row[k] is None else f"{row[k]:+.1f} %"
                                                 for k, _ in IMPROVED]) + " |")
    return "\n".join(lines) + "\n"


def diagnostics_timeline(runs: Sequence[Run], file, title: str = "Diagnostics levels") -> FilePath:
    """One row per (run, status name): markers coloured by level (OK/WARN/ERROR/STALE)."""
    from crawler_sm_adrc.trials import plots

    plt = plots.pyplot()
    rows = sorted({(r.name, d[1]) for r in runs for d in r.diagnostics})
    fig, ax = plt.subplots(figsize=(9, max(2.5, 0.45 * len(rows) + 1.5)))
    colours = {0: "tab:green", 1: "tab:orange", 2: "tab:red", 3: "tab:gray"}
    t0 = {r.name: r.t[0] for r in runs}
    for level, colour in colours.items():
        pts = [(d[0] - t0[r.name], rows.index((r.name, d[1]))) for r in runs for d in r.diagnostics
               if d[2] == level]
        if pts:
            a = np.asarray(pts)
            ax.scatter(a[:, 0], a[:, 1], s=14, marker="s", color=colour, label=LEVELS[level])
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{n}: {s}" if len(runs) > 1 else s for n, s in rows], fontsize=8)
    ax.set_xlabel("t (s)")
    ax.set_title(title)
    ax.grid(True, axis="x", alpha=0.3)
    if rows:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))   # outside the data
    fig.tight_layout()
    return plots.save_figure(fig, file)


def figures(runs: Sequence[Run], out: FilePath) -> list[FilePath]:
    """Every figure the data allows; returns the files written."""
    from crawler_sm_adrc.trials import plots

    files = []
    ref = next((r.path for r in runs if r.path is not None), None)
    ref_xy = (ref.x, ref.y) if ref is not None else (np.zeros(0), np.zeros(0))
    # a run whose bag never reaches the goal is marked (and does not stretch the time axes)
    finished = {r.name: bool(r.metrics and r.metrics["goal_time"] is not None) for r in runs} \
        if any(r.metrics for r in runs) else None
    files.append(plots.trajectories(ref_xy, {r.name: (r.x, r.y) for r in runs}, out / "trajectory.png",
                                    finished=finished))
    with_err = {r.name: {"t": r.t - r.t[0], **r.errors} for r in runs if r.errors}
    if with_err:
        files.append(plots.errors(with_err, out / "errors.png", finished=finished))
    with_tracks = {}
    for r in runs:
        if not r.tracks:
            continue
        tr = dict(r.tracks)
        tr.setdefault("t", np.zeros(0))
        tr.setdefault("v_left", np.zeros(0))
        tr.setdefault("v_right", np.zeros(0))
        tr["t"] = tr["t"] - r.t[0]
        if "t_cmd" in tr:
            tr["t_cmd"] = tr["t_cmd"] - r.t[0]
        with_tracks[r.name] = tr
    if with_tracks:
        unit = runs[0].command_unit if len({r.command_unit for r in runs}) == 1 else "V or m/s"
        files.append(plots.tracks(with_tracks, out / "tracks.png", command_unit=unit, finished=finished))
    with_d = {r.name: {**r.disturbance, "t": r.disturbance["t"] - r.t[0]} for r in runs if r.disturbance}
    if with_d:
        files.append(plots.disturbance(with_d, out / "disturbance.png", finished=finished))
    for r in runs:
        if r.disturbance:
            xy = (r.path.x, r.path.y) if r.path is not None else ref_xy
            for key, label, suffix in (("z3_v", "linear z3 (m/s²)", ""),
                                       ("z3_w", "angular z3 (rad/s²)", "_angular")):
                value = hold(r.disturbance["t"], r.disturbance[key], r.t)
                files.append(plots.disturbance_map(xy, r.x, r.y, value,
                                                   out / f"disturbance_map{suffix}_{_slug(r.name)}.png",
                                                   label=label, title=f"{r.name}: where the ground "
                                                   f"fought the robot ({key})"))
    if any(r.diagnostics for r in runs):
        files.append(diagnostics_timeline(runs, out / "diagnostics.png"))
    return files


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def markdown(runs: Sequence[Run], failed: Sequence[tuple[str, str]] = (),
             converge_threshold: float = 0.05) -> str:
    out = ["# crawler_report", ""]
    for r in runs:
        b = r.bag
        out.append(f"## {r.name}")
        out.append(f"- bag `{b.path}`: {b.storage}, {len(b.files)} file(s), {b.total} messages")
        out.append(f"- errors from **{r.source}**; reference path: {r.path_source}")
        for n in r.notes:
            out.append(f"- {n}")
        unused = [TOPICS[k] for k, why in r.missing.items() if why.startswith("not needed")]
        for k, why in r.missing.items():
            if not why.startswith("not needed"):
                out.append(f"- missing `{TOPICS[k]}`: {why}")
        if unused:
            out.append(f"- not in the bag (not needed by the report): {', '.join(unused)}")
        out.append("")
    for name, why in failed:
        out += [f"## {name}: not reported", f"- {why}", ""]
    ok = [r for r in runs if r.metrics]
    if ok:
        tol = {f"{r.goal_tolerance:g}" for r in ok}
        whole = [(r.name, r.metrics if r.start_seen else NOT_SEEN) for r in ok]
        table = metrics.format_table(whole, "whole")
        which = {paper_path(r.path) for r in ok}   # the paper's numbers: of its U or V path only
        if len(which) == 1 and None not in which:
            key = which.pop()
            table = paper.beside(table, key) + "\n" + paper.caption(key)
        else:
            table += "\nThe paper's Tables 4/6 are of its U and V paths: not shown for this path."
        out += ["## Whole run, start to goal (Tables 4/6)", "",
                f"The metrics end at the goal: where guidance_node reported '{I.GOAL_REACHED}' "
                f"(its latch on the pose it measured: within goal_tolerance "
                f"{' / '.join(sorted(tol))} m of the path's end), or, in a bag without its "
                f"statuses, the first pose the same rule latches on; time parked after it is not "
                f"counted. A bag that starts mid-path or with the robot moving shows '{NOT_SEEN}'.", "",
                table.rstrip(), ""]
        out += [f"## After first convergence (|lateral| < {100 * converge_threshold:g} cm)", "",
                metrics.format_table([(r.name, r.metrics) for r in ok], "converged").rstrip(), ""]
        out.append("| Run | converged after (s) | ITAE position (m·s²) | duration to goal (s) | "
                   "after the goal, not counted (s) | last pose from the path's end (cm) | samples |")
        out.append("|---|---|---|---|---|---|---|")
        for r in ok:
            ct = r.metrics["converge_time"]
            w = r.metrics["whole"]
            goal = "goal not reached" if r.metrics["goal_time"] is None else f"{r.metrics['after_goal']:.2f}"
            itae = f"{w['itae']:.4g}" if r.start_seen else NOT_SEEN
            stop = "n/a" if r.stop is None else f"{100 * r.stop:.2f}"
            out.append(f"| {r.name} | {'never' if ct is None else f'{ct:.2f}'} | {itae} | "
                       f"{w['duration']:.2f} | {goal} | {stop} | {w['samples']} |")
        out.append("")
        out += _command_section(ok) + _deadline_section(runs)
        if len(ok) > 1:
            out += [f"## Improvement over {ok[0].name} (eq. 47, > 0: better)", "",
                    "Whole run:", "", _improvement_table(ok, "whole").rstrip(), "",
                    "After first convergence:", "", _improvement_table(ok, "converged").rstrip(), ""]
    return "\n".join(out) + "\n"


def _command_rows(runs: Sequence[Run]) -> list:
    return [(r.name, r.commands if r.commands is not None else
             ("no track_cmd in the bag" if "u_left" not in r.tracks else "fewer than 2 commands"))
            for r in runs]


def _command_section(runs: Sequence[Run]) -> list[str]:
    """Saturation and total variation of the track commands (start to goal): what the
    tracking errors do not show (gains that track while chattering, or at the limit)."""
    return ["## Track commands, start to goal", "",
            "At limit: the share of the time a track's command sat at the controller's limit; "
            "TV: its total variation sum |u[k+1] - u[k]| (chatter), and TV per second.", "",
            commands.format_table(_command_rows(runs)).rstrip(), ""]


def _deadline_section(runs: Sequence[Run]) -> list[str]:
    """The controller's missed control periods while each bag recorded, as counts."""
    lines = ["## Controller deadlines", "",
             "| Run | missed periods | stepped periods | missed before the bag | 'deadline missed' statuses |",
             "|---|---|---|---|---|"]
    for r in runs:
        d = r.deadlines
        if d is None:
            lines.append(f"| {r.name} | no controller status with missed_steps in /diagnostics | | | |")
        else:
            lines.append(f"| {r.name} | {d.missed} | {d.steps} | {d.before} | {d.warnings} |")
    return lines + [""]


def write_csv(runs: Sequence[Run], out: FilePath) -> list[FilePath]:
    ok = [r for r in runs if r.metrics]
    files = []
    if ok:
        f = out / "metrics.csv"
        metrics.metrics_to_csv([(r.name, r.metrics) for r in ok], f,
                               status={r.name: NOT_SEEN for r in ok if not r.start_seen})
        files.append(f)
    if any(r.commands is not None for r in runs):
        f = out / "commands.csv"
        with open(f, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(commands.CSV_HEAD)
            w.writerows(commands.csv_rows(_command_rows(runs)))
        files.append(f)
    if len(ok) > 1:
        f = out / "improvement.csv"
        with open(f, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(["run", "baseline", "section"] + [f"{k}_percent" for k, _ in IMPROVED])
            for section in ("whole", "converged"):
                for name, row in improvements(ok, section):
                    w.writerow([name, ok[0].name, section] +
                               [metrics.csv_number(row[k]) for k, _ in IMPROVED])
        files.append(f)
    return files
