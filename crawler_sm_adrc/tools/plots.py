"""The paper's figures from time series, shared by the demo, the comparison and the bag report.

Each function takes plain arrays (from the simulator or a bag) keyed by run name and writes one
PNG. matplotlib is an optional dependency (the ``tools`` extra): the nodes never import this.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Mapping, Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on the robot or in CI
    import matplotlib.pyplot as plt

    return plt


def _save(fig, file) -> FilePath:
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(file, dpi=110)
    _pyplot().close(fig)
    return file


def trajectories(path_xy: tuple[np.ndarray, np.ndarray], runs: Mapping[str, tuple[np.ndarray, np.ndarray]],
                 file, title: str = "Trajectory over the reference path") -> FilePath:
    """Figs. 9a/11a: reference path and each run's (x, y)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(path_xy[0], path_xy[1], "k--", lw=1.5, label="reference path")
    for name, (x, y) in runs.items():
        ax.plot(x, y, lw=1.2, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, file)


def errors(runs: Mapping[str, Mapping[str, np.ndarray]], file,
           title: str = "Tracking errors") -> FilePath:
    """Figs. 10/12: lateral, heading and longitudinal error over time for each run.

    ``runs[name]`` holds ``t``, ``lateral``, ``longitudinal`` (m) and ``heading`` (rad).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    rows = (("lateral", "lateral error (cm)", 100.0), ("heading", "yaw error (rad)", 1.0),
            ("longitudinal", "longitudinal error (cm)", 100.0))
    for ax, (key, label, scale) in zip(axes, rows):
        for name, r in runs.items():
            ax.plot(r["t"], np.asarray(r[key]) * scale, lw=1.0, label=name)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend()
    axes[-1].set_xlabel("t (s)")
    return _save(fig, file)


def tracks(runs: Mapping[str, Mapping[str, np.ndarray]], file, command_unit: str = "V",
           title: str = "Track speeds and commands") -> FilePath:
    """Figs. 9b/11b: left/right track speeds, and the commands sent to the tracks.

    ``runs[name]`` holds ``t``, ``v_left``, ``v_right`` (m/s) and optionally ``u_left``,
    ``u_right`` (volts, or m/s in speed mode) and ``t_cmd`` if commands have their own times.
    """
    plt = _pyplot()
    fig, (ax_v, ax_u) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, r in runs.items():
        ax_v.plot(r["t"], r["v_left"], lw=1.0, label=f"{name} left")
        ax_v.plot(r["t"], r["v_right"], lw=1.0, ls="--", label=f"{name} right")
        if "u_left" in r:
            tc = r.get("t_cmd", r["t"])
            ax_u.plot(tc, r["u_left"], lw=1.0, label=f"{name} left")
            ax_u.plot(tc, r["u_right"], lw=1.0, ls="--", label=f"{name} right")
    ax_v.set_ylabel("track speed (m/s)")
    ax_u.set_ylabel(f"track command ({command_unit})")
    ax_u.set_xlabel("t (s)")
    ax_v.set_title(title)
    for ax in (ax_v, ax_u):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    return _save(fig, file)


def disturbance(runs: Mapping[str, Mapping[str, np.ndarray]], file,
                title: str = "ESO total-disturbance estimates (z3)") -> FilePath:
    """The NLESO's z3 for the linear and angular channels over time."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, r in runs.items():
        axes[0].plot(r["t"], r["z3_v"], lw=1.0, label=name)
        axes[1].plot(r["t"], r["z3_w"], lw=1.0, label=name)
    axes[0].set_ylabel("linear z3 (m/s²)")
    axes[1].set_ylabel("angular z3 (rad/s²)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend()
    return _save(fig, file)


def disturbance_map(path_xy: tuple[np.ndarray, np.ndarray], x: np.ndarray, y: np.ndarray,
                    value: np.ndarray, file, label: str = "linear z3 (m/s²)",
                    title: str = "Where the ground fought the robot") -> FilePath:
    """The trajectory coloured by an estimated disturbance."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(path_xy[0], path_xy[1], "k--", lw=1.0, label="reference path")
    sc = ax.scatter(x, y, c=value, s=4, cmap="coolwarm")
    fig.colorbar(sc, ax=ax, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend()
    return _save(fig, file)


def fitness_curves(curves: Mapping[str, Sequence[np.ndarray]], file,
                   title: str = "Best fitness per iteration") -> FilePath:
    """Fig. 6: best fitness vs iteration, median and min-max band over repeated tuning runs."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, runs in curves.items():
        arr = np.vstack([np.asarray(r, dtype=float) for r in runs])
        k = np.arange(1, arr.shape[1] + 1)
        ax.plot(k, np.median(arr, axis=0), lw=1.5, label=f"{name} (median of {arr.shape[0]})")
        if arr.shape[0] > 1:
            ax.fill_between(k, arr.min(axis=0), arr.max(axis=0), alpha=0.25)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best fitness (ITAE)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, file)
