"""The paper's figures from time series, shared by the demo, the comparison and the bag report.

Each function takes plain arrays (from the simulator or a bag) keyed by run name and writes one
PNG. matplotlib is an optional dependency (the ``tools`` extra): the nodes never import this.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Mapping, Sequence

import numpy as np


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (imported on first use: an optional package)."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on the robot or in CI
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, file) -> FilePath:
    """Write ``fig`` to ``file`` (its directory made), close it, return the path."""
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(file, dpi=110)
    pyplot().close(fig)
    return file


DNF = "did not finish"
#: What z3 is, under every figure that shows it.
Z3_CAPTION = ("z3: the ESO's estimate of the total disturbance, everything the nominal model b0·u "
              "does not explain (ground, slope, load, model error); shown as the deviation from the "
              "run's mean, whose offset is mostly the b0 mismatch")


def _label(name: str, finished: Mapping[str, bool] | None) -> str:
    return name if finished is None or finished.get(name, True) else f"{name} ({DNF})"


def _style(name: str, finished: Mapping[str, bool] | None) -> dict:
    return {} if finished is None or finished.get(name, True) else {"ls": ":", "alpha": 0.8}


def _time_limit(runs: Mapping[str, Mapping[str, np.ndarray]], finished, key: str = "t"):
    """Right end of the time axis: the longest finished run (a run that did not finish, cut at
    a time-out, must not stretch it); None when none finished or all did."""
    if not finished or all(finished.get(k, True) for k in runs):
        return None
    ends = [float(np.max(r[key])) for k, r in runs.items() if finished.get(k, True) and len(r[key])]
    return max(ends) if ends else None


def _legend_outside(fig, ax, **kw):
    """The legend right of the axes, outside the data."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                  fontsize=kw.pop("fontsize", 8), **kw)


def turn_point(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """(x, y, half-size) of a zoom window on the path's turn, where the runs differ: a short turn
    (the V's apex) whole; a long one (the U's half circle, whose cm-level differences vanish at
    its 2 m scale) at its exit, where the robot settles onto the next leg."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) < 3:
        return (float(x[0]), float(y[0]), 0.5) if len(x) else (0.0, 0.0, 0.5)
    ds = np.hypot(np.diff(x), np.diff(y))
    ds[ds == 0] = np.finfo(float).eps
    heading = np.unwrap(np.arctan2(np.diff(y), np.diff(x)))
    turn = np.abs(np.gradient(heading)) / ds
    k = max(1, len(turn) // 100)
    turn = np.convolve(turn, np.ones(k) / k, mode="same")
    bent = np.flatnonzero(turn >= 0.5 * turn.max())
    extent = max(np.ptp(x[bent]), np.ptp(y[bent]))
    if extent <= 0.8:
        i, half = int(bent[len(bent) // 2]), 0.5 * extent + 0.3
    else:
        i, half = int(bent[-1]), 0.5
    return float(x[i]), float(y[i]), float(half)


def trajectories(path_xy: tuple[np.ndarray, np.ndarray], runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
                 file, title: str = "Trajectory over the reference path",
                 finished: Mapping[str, bool] | None = None) -> FilePath:
    """Figs. 9a/11a: reference path and each run's (x, y), a start marker, zoom insets on the
    start and on the turn (where the runs differ), the legend outside the data."""
    plt = pyplot()
    fig = plt.figure(figsize=(11, 6))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.7, 1.0))
    ax = fig.add_subplot(grid[:, 0])
    zooms = [fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])]
    px, py = np.asarray(path_xy[0]), np.asarray(path_xy[1])
    for a in [ax] + zooms:
        a.plot(px, py, "k--", lw=1.2, label="reference path")
        for name, (x, y) in runs.items():
            a.plot(x, y, lw=1.1, label=_label(name, finished), **_style(name, finished))
        starts = [(x[0], y[0]) for x, y in runs.values() if len(x)]
        if starts:
            a.plot(*np.asarray(starts).T, "o", ms=6, mfc="none", mec="k", label="start")
        a.set_aspect("equal", adjustable="datalim")
        a.grid(True, alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    if len(px):
        sx, sy = (starts[0] if starts else (px[0], py[0]))
        windows = [("start", sx, sy, 0.45), ("turn", *turn_point(px, py))]
        for a, (what, cx, cy, half) in zip(zooms, windows):
            a.set_xlim(cx - half, cx + half)
            a.set_ylim(cy - half, cy + half)
            a.set_adjustable("box")
            a.set_title(f"zoom: {what}", fontsize=9)
            a.tick_params(labelsize=7)
            ax.add_patch(plt.Rectangle((cx - half, cy - half), 2 * half, 2 * half, fill=False,
                                       lw=0.8, ec="0.4"))
            ax.annotate(what, (cx - half, cy + half), fontsize=8, color="0.3", va="bottom")
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return save_figure(fig, file)


def errors(runs: Mapping[str, Mapping[str, np.ndarray]], file, title: str = "Tracking errors",
           finished: Mapping[str, bool] | None = None) -> FilePath:
    """Figs. 10/12: lateral, heading and longitudinal error over time for each run.

    ``runs[name]`` holds ``t``, ``lateral``, ``longitudinal`` (m) and ``heading`` (rad). A run
    that did not finish (``finished[name]`` False) is dotted, named so, and cut at the longest
    finished run's time.
    """
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    rows = (("lateral", "lateral error (cm)", 100.0), ("heading", "yaw error (rad)", 1.0),
            ("longitudinal", "longitudinal error (cm)", 100.0))
    for ax, (key, label, scale) in zip(axes, rows):
        for name, r in runs.items():
            ax.plot(r["t"], np.asarray(r[key]) * scale, lw=1.0, label=_label(name, finished),
                    **_style(name, finished))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    limit = _time_limit(runs, finished)
    if limit is not None:
        axes[-1].set_xlim(0.0, limit)
        for ax, (key, _, scale) in zip(axes, rows):   # y from what is shown, not the blow-up
            shown = [np.asarray(r[key])[np.asarray(r["t"]) <= limit] * scale for r in runs.values()]
            finite = np.concatenate([v[np.isfinite(v)] for v in shown] or [np.zeros(1)])
            if finished and any(finished.get(k, True) for k in runs):
                ok = [np.asarray(r[key]) * scale for k, r in runs.items() if finished.get(k, True)]
                finite = np.concatenate([v[np.isfinite(v)] for v in ok])
            lo, hi = float(finite.min()), float(finite.max())
            pad = 0.15 * (hi - lo or 1.0)
            ax.set_ylim(lo - pad, hi + pad)
    axes[0].set_title(title)
    _legend_outside(fig, axes[0])
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    return save_figure(fig, file)


def tracks(runs: Mapping[str, Mapping[str, np.ndarray]], file, command_unit: str = "V",
           title: str = "Track speeds and commands", finished: Mapping[str, bool] | None = None) -> FilePath:
    """Figs. 9b/11b: left/right track speeds, and the commands sent to the tracks: one row of
    panels per run (a chattering set would hide the others in one axis), shared axes.

    ``runs[name]`` holds ``t``, ``v_left``, ``v_right`` (m/s) and optionally ``u_left``,
    ``u_right`` (volts, or m/s in speed mode) and ``t_cmd`` if commands have their own times.
    """
    plt = pyplot()
    n = max(1, len(runs))
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.0), sharex=True, squeeze=False)
    for row, (name, r) in zip(axes, runs.items()):
        ax_v, ax_u = row
        ax_v.plot(r["t"], r["v_left"], lw=0.9, color="tab:blue", label="left")
        ax_v.plot(r["t"], r["v_right"], lw=0.9, color="tab:orange", label="right")
        if "u_left" in r:
            tc = r.get("t_cmd", r["t"])
            ax_u.plot(tc, r["u_left"], lw=0.9, color="tab:blue", label="left")
            ax_u.plot(tc, r["u_right"], lw=0.9, color="tab:orange", label="right")
        ax_v.set_ylabel(_label(name, finished).replace(" (", "\n("), fontsize=9)
        for ax in row:
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
    axes[0][0].set_title("track speed (m/s)", fontsize=10)
    axes[0][1].set_title(f"track command ({command_unit})", fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    limit = _time_limit(runs, finished)
    if limit is not None:
        axes[-1][0].set_xlim(0.0, limit)
    _legend_outside(fig, axes[0][1])
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, file)


def deviation(values) -> np.ndarray:
    """``values`` minus their mean (NaNs ignored): what changes along the run."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    return v - (float(np.mean(v[finite])) if finite.any() else 0.0)


def disturbance(runs: Mapping[str, Mapping[str, np.ndarray]], file,
                title: str = "ESO total-disturbance estimates (z3)",
                finished: Mapping[str, bool] | None = None) -> FilePath:
    """The NLESO's z3 for the linear and angular channels over time, as the deviation from each
    run's mean (its offset, mostly the b0 mismatch, is in the legend)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for name, r in runs.items():
        for ax, key in zip(axes, ("z3_v", "z3_w")):
            v = np.asarray(r[key], dtype=float)
            mean = float(np.nanmean(v)) if np.isfinite(v).any() else 0.0
            ax.plot(r["t"], v - mean, lw=0.9, label=f"{_label(name, finished)} (mean {mean:+.3g})",
                    **_style(name, finished))
    axes[0].set_ylabel("linear z3 − mean (m/s²)")
    axes[1].set_ylabel("angular z3 − mean (rad/s²)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(title)
    limit = _time_limit(runs, finished)
    if limit is not None:
        axes[1].set_xlim(0.0, limit)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.6)
        _legend_outside(fig, ax, fontsize=7)
    fig.text(0.01, 0.01, Z3_CAPTION, fontsize=7.5, wrap=True, va="bottom")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, file)


def disturbance_map(path_xy: tuple[np.ndarray, np.ndarray], x: np.ndarray, y: np.ndarray,
                    value: np.ndarray, file, label: str = "linear z3 (m/s²)",
                    title: str = "Where the ground fought the robot") -> FilePath:
    """The trajectory coloured by an estimated disturbance's deviation from the run's mean, on a
    colour map centred on 0 (red: more disturbance than on average, blue: less)."""
    from matplotlib.colors import TwoSlopeNorm

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6.5))
    ax.plot(path_xy[0], path_xy[1], "k--", lw=1.0, label="reference path")
    v = np.asarray(value, dtype=float)
    mean = float(np.nanmean(v)) if np.isfinite(v).any() else 0.0
    d = v - mean
    # The colour span: 95 % of the samples, so the start's and the stop's transients (clipped,
    # the bar's arrows) do not wash out the rest of the run.
    span = float(np.nanpercentile(np.abs(d), 95)) if np.isfinite(d).any() else 0.0
    span = span or 1e-9
    sc = ax.scatter(x, y, c=np.clip(d, -span, span), s=8, cmap="coolwarm",
                    norm=TwoSlopeNorm(0.0, -span, span))
    fig.colorbar(sc, ax=ax, extend="both", label=f"{label}, minus the run's mean {mean:+.3g}")
    if len(x):
        ax.plot(x[0], y[0], "o", ms=7, mfc="none", mec="k", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=2, fontsize=8, frameon=False)
    fig.text(0.01, 0.01, Z3_CAPTION, fontsize=7.5, wrap=True, va="bottom")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return save_figure(fig, file)


def fitness_curves(curves: Mapping[str, Sequence[np.ndarray]], file,
                   title: str = "Best fitness per iteration") -> FilePath:
    """Fig. 6: best fitness vs iteration, median and min-max band over repeated tuning runs."""
    return save_figure(fitness_figure(curves, title), file)


def fitness_figure(curves: Mapping[str, Sequence[np.ndarray]], title: str = "Best fitness per iteration"):
    """The figure of :func:`fitness_curves`, laid out to fit (log axis labels and all)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, runs in curves.items():
        arr = np.vstack([np.asarray(r, dtype=float) for r in runs])
        k = np.arange(1, arr.shape[1] + 1)
        ax.plot(k, np.median(arr, axis=0), lw=1.5, marker="." if len(k) < 30 else None,
                label=f"{name} (median of {arr.shape[0]})" if arr.shape[0] > 1 else name)
        if arr.shape[0] > 1:
            ax.fill_between(k, arr.min(axis=0), arr.max(axis=0), alpha=0.25)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best fitness (ITAE)")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()   # the log axis's tick labels are wide: without it the y-label is clipped
    return fig


def _drawn_ticklabels(ax) -> list:
    """The tick labels matplotlib draws: those of ticks inside the axis's view interval."""
    out = []
    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = sorted(axis.get_view_interval())
        span = (hi - lo) * 1e-9
        for locs, labels in ((axis.get_majorticklocs(), axis.get_majorticklabels()),
                             (axis.get_minorticklocs(), axis.get_minorticklabels())):
            out += [t for loc, t in zip(locs, labels) if lo - span <= loc <= hi + span]
    return out


def layout_problems(fig) -> list[str]:
    """What a figure's text gets wrong: a title, axis label or tick label outside the figure,
    or a title or axis label overlapping another text of the figure (tick labels among
    themselves are matplotlib's own spacing). [] when the layout is clean."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    texts = [("suptitle", fig._suptitle, False)] if fig._suptitle is not None else []
    for i, ax in enumerate(fig.axes):
        texts += [(f"axes {i} {what}", t, False) for what, t in
                  (("title", ax.title), ("x-label", ax.xaxis.label), ("y-label", ax.yaxis.label))]
        texts += [(f"axes {i} tick", t, True) for t in _drawn_ticklabels(ax)]
    boxes = [(f"{n} '{t.get_text()}'", t.get_window_extent(renderer), tick)
             for n, t, tick in texts if t.get_visible() and t.get_text()]
    out = [f"{n} outside the figure" for n, b, _ in boxes
           if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > W + 0.5 or b.y1 > H + 0.5]
    for i, (n1, b1, tick1) in enumerate(boxes):
        for n2, b2, tick2 in boxes[i + 1:]:
            if not (tick1 and tick2) and b1.overlaps(b2):
                out.append(f"{n1} overlaps {n2}")
    return out
