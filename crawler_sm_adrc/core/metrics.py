"""Tracking metrics of the paper's Tables 4 and 6, ITAE, and the improvement percentage (eq. 47).

All inputs and the returned numbers are SI (m, rad, s); only :func:`format_table` prints cm, as
the paper does. Position error is ``hypot(lateral, longitudinal)``. Means and the standard
deviation are over samples (the paper's "each trajectory sampling point"), the standard deviation
the population one (ddof = 0) of the position error.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np

from .guidance import Guidance, GuidanceParams
from .params import validate
from .paths import Path

# Columns of Tables 4/6 in the paper's order: (key, header, scale to the printed unit).
TABLE_COLUMNS = (
    ("max_lateral", "Max lateral (cm)", 100.0),
    ("mean_lateral", "Avg lateral (cm)", 100.0),
    ("max_longitudinal", "Max longitudinal (cm)", 100.0),
    ("mean_longitudinal", "Avg longitudinal (cm)", 100.0),
    ("max_position", "Max position (cm)", 100.0),
    ("mean_position", "Avg position (cm)", 100.0),
    ("max_yaw", "Max yaw (rad)", 1.0),
    ("std_position", "Std position (cm)", 100.0),
)
STAT_KEYS = tuple(k for k, _, _ in TABLE_COLUMNS) + ("itae", "itae_lateral", "itae_heading",
                                                     "duration", "samples")


def _series(name: str, values, n: int | None = None) -> np.ndarray:
    a = np.asarray(values, dtype=float).ravel()
    if n is not None and a.shape != (n,):
        raise ValueError(f"'{name}' has {a.size} samples, 't' has {n}")
    return a


def itae(t, e) -> float:
    """ITAE ``integral (t - t0) |e| dt`` by the trapezoid rule; time measured from the first sample.

    (From t0, not from 0, so absolute bag stamps give the same number as a run starting at 0.)
    """
    t = _series("t", t)
    e = _series("e", e, len(t))
    if len(t) < 2:
        return 0.0
    if not (np.isfinite(t).all() and np.isfinite(e).all()):
        raise ValueError("itae: t and e must be finite")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("itae: t must be non-decreasing")
    return float(np.sum(itae_areas(t, e)))


def itae_areas(t, e, t0=None) -> np.ndarray:
    """The trapezoid rule's areas of ITAE, one per interval: ``0.5 (f_k + f_{k+1}) (t_{k+1} - t_k)``
    with ``f = (t - t0) |e|`` (t0: the first sample's time unless given); ``e`` (steps,) or
    (steps, N) for N runs at once, ``t`` (steps,). Their sum is :func:`itae`; all are >= 0, so
    the sum of the first k is a lower bound of the whole (a run's ITAE only grows)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    tt = t[:, None] if e.ndim == 2 else t
    f = (tt - (t[0] if t0 is None else t0)) * np.abs(e)
    return 0.5 * (f[1:] + f[:-1]) * np.diff(tt, axis=0)


def improvement(n1: float, n2: float) -> float:
    """Eq. 47: ``(n1 - n2) / n1 * 100`` (%), n1 the baseline; > 0 means n2 is better (smaller)."""
    n1, n2 = float(n1), float(n2)
    if not (math.isfinite(n1) and math.isfinite(n2)):
        raise ValueError(f"improvement: values must be finite, got n1={n1}, n2={n2}")
    if n1 == 0.0:
        raise ValueError("improvement: the baseline n1 is 0, a relative improvement is undefined")
    return (n1 - n2) / n1 * 100.0


def _stats(t, lat, lon, hdg) -> dict:
    pos = np.hypot(lat, lon)
    return {
        "max_lateral": float(np.max(np.abs(lat))), "mean_lateral": float(np.mean(np.abs(lat))),
        "max_longitudinal": float(np.max(np.abs(lon))), "mean_longitudinal": float(np.mean(np.abs(lon))),
        "max_position": float(np.max(pos)), "mean_position": float(np.mean(pos)),
        "max_yaw": float(np.max(np.abs(hdg))), "std_position": float(np.std(pos)),
        "itae": itae(t, pos), "itae_lateral": itae(t, lat), "itae_heading": itae(t, hdg),
        "duration": float(t[-1] - t[0]), "samples": len(t)}


def tracking_metrics(t, lateral, longitudinal, heading, converge_threshold: float = 0.05,
                     goal: int | None = None) -> dict:
    """Tables 4/6 statistics over the whole run and after first convergence.

    ``goal``: the index of the sample at which the run reached the goal (:attr:`PathErrors.goal`,
    the guidance's ``goal_tolerance`` rule); the statistics end there, so time parked at the
    goal is not counted (ITAE grows with time at any residual error). None: every sample.

    Returns ``{'whole': stats, 'converged': stats or None, 'converge_time': s or None,
    'dropped': n, 'goal_time': s or None, 'after_goal': s}`` (``goal_time`` from the first
    sample, ``after_goal`` the time left out after it); ``stats`` has the keys of :data:`STAT_KEYS` (SI: m, rad, s; ``itae`` is
    of the position error). ``converged`` covers the samples from the first with
    ``|lateral| < converge_threshold``; None (and ``converge_time`` None) if that never happens.
    Samples with a non-finite error (a guidance step without a usable pose) are dropped and
    counted in ``dropped``.
    """
    t = _series("t", t)
    n = len(t)
    lat, lon, hdg = (_series(k, v, n) for k, v in (("lateral", lateral), ("longitudinal", longitudinal),
                                                   ("heading", heading)))
    if not (math.isfinite(converge_threshold) and converge_threshold > 0.0):
        raise ValueError(f"converge_threshold must be a finite number > 0, got {converge_threshold!r}")
    if n == 0:
        raise ValueError("tracking_metrics: no samples")
    if not np.isfinite(t).all():
        raise ValueError("tracking_metrics: 't' must be finite")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("tracking_metrics: 't' must be non-decreasing")
    goal_time, after_goal = None, 0.0
    if goal is not None:
        if not 0 <= goal < n:
            raise ValueError(f"tracking_metrics: goal index {goal} outside the {n} samples")
        goal_time, after_goal = float(t[goal] - t[0]), float(t[-1] - t[goal])
        n = goal + 1
        t, lat, lon, hdg = t[:n], lat[:n], lon[:n], hdg[:n]
    keep = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(hdg)
    if not keep.any():
        raise ValueError(f"tracking_metrics: none of the {n} samples has finite errors")
    t, lat, lon, hdg = t[keep], lat[keep], lon[keep], hdg[keep]
    inside = np.flatnonzero(np.abs(lat) < converge_threshold)
    k = int(inside[0]) if inside.size else None
    return {
        "whole": _stats(t, lat, lon, hdg),
        "converged": None if k is None else _stats(t[k:], lat[k:], lon[k:], hdg[k:]),
        "converge_time": None if k is None else float(t[k] - t[0]),
        "dropped": int(n - keep.sum()), "goal_time": goal_time, "after_goal": after_goal}


class PathErrors(NamedTuple):
    """A recorded trajectory's errors against a path, per sample (see :func:`path_errors`)."""

    lateral: np.ndarray
    longitudinal: np.ndarray
    heading: np.ndarray
    progress: np.ndarray
    done: np.ndarray     # bool: the guidance's goal latch (GuidanceParams.goal_tolerance)

    @property
    def goal(self) -> int | None:
        """Index of the first sample at the goal (the guidance's own rule), None if never."""
        k = np.flatnonzero(self.done)
        return int(k[0]) if k.size else None


def path_errors(path: Path, t, x, y, theta, v0: float | None = None, *,
                params: GuidanceParams | None = None, phi=None, s_hint: float = 0.0) -> PathErrors:
    """The errors of a recorded trajectory, offline, and where it reached the goal.

    Runs the guidance's own projection, reference-point rule and goal latch over the samples
    (the window search from ``s_hint``, 0: the path's start; the reference point starting at
    the first sample's projection and moving at ``v0``), so a bag report and the guidance node
    give the same numbers, and the same goal, for the same poses. ``params`` supplies the
    search window and ``goal_tolerance`` (default: the guidance defaults); ``v0`` overrides
    its speed.
    """
    t = _series("t", t)
    n = len(t)
    x, y, theta = (_series(k, a, n) for k, a in (("x", x), ("y", y), ("theta", theta)))
    phi = np.zeros(n) if phi is None else _series("phi", phi, n)
    if n and not np.isfinite(t).all():
        raise ValueError("errors_along_path: 't' must be finite")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("errors_along_path: 't' must be non-decreasing")
    p = params if params is not None else GuidanceParams()
    if v0 is not None:
        p = validate(GuidanceParams, {"v0": v0}, base=p, where="errors_along_path")
    g = Guidance(path, p)
    g.reset(s_hint)
    out = np.full((4, n), np.nan)
    done = np.zeros(n, dtype=bool)
    prev = t[0] if n else 0.0
    for k in range(n):
        o = g.step(x[k], y[k], theta[k], 0.0, t[k] - prev, phi[k])
        prev = t[k]
        out[:, k] = o.lateral, o.longitudinal, o.heading, o.progress
        done[k] = bool(o.done)
    return PathErrors(out[0], out[1], out[2], out[3], done)


def errors_along_path(path: Path, t, x, y, theta, v0: float | None = None, *,
                      params: GuidanceParams | None = None, phi=None):
    """(lateral, longitudinal, heading, progress) of a recorded trajectory, offline: the first
    four fields of :func:`path_errors`."""
    e = path_errors(path, t, x, y, theta, v0, params=params, phi=phi)
    return e.lateral, e.longitudinal, e.heading, e.progress


#: Units of the statistics, for CSV headers (``max_lateral_m``, ``itae_m_s2``, ...).
STAT_UNITS = {"max_yaw": "rad", "itae": "m_s2", "itae_lateral": "m_s2", "itae_heading": "rad_s2",
              "duration": "s", "samples": ""}
CSV_DIGITS = 6   # significant digits in CSV: a micrometre on metres, far below any sensor


def _rows(rows, section: str):
    items = rows.items() if isinstance(rows, Mapping) else rows
    for name, m in items:
        if isinstance(m, str):           # a marked run ("did not finish", ...): no numbers
            yield str(name), m
        elif isinstance(m, Mapping) and "whole" in m:
            if section not in ("whole", "converged"):
                raise ValueError(f"section must be 'whole' or 'converged', got {section!r}")
            yield str(name), m[section]
        else:
            yield str(name), m


def format_table(rows, section: str = "whole", digits: int = 2) -> str:
    """Markdown table in the paper's form (cm for distances, rad for yaw, Tables 4/6 order).

    ``rows``: a mapping or a sequence of (name, metrics), metrics either a
    :func:`tracking_metrics` result (``section`` picks 'whole' or 'converged'), one stats dict,
    or a string (a run marked instead of measured, e.g. "did not finish": printed in place of
    the numbers). A run that never converged prints "not converged".
    """
    head = ["Controller"] + [h for _, h, _ in TABLE_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for name, stats in _rows(rows, section):
        if stats is None or isinstance(stats, str):
            cells = [stats or "not converged"] + [""] * (len(TABLE_COLUMNS) - 1)
        else:
            cells = [f"{stats[k] * scale:.{digits}f}" for k, _, scale in TABLE_COLUMNS]
        lines.append("| " + " | ".join([name] + cells) + " |")
    return "\n".join(lines) + "\n"


def csv_number(value) -> str:
    """A float for CSV: CSV_DIGITS significant digits (no float noise); '' for None."""
    if value is None:
        return ""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    return f"{float(value):.{CSV_DIGITS}g}"


def _unit_key(key: str) -> str:
    unit = STAT_UNITS.get(key, "m")
    return f"{key}_{unit}" if unit else key


def metrics_to_csv(rows, file=None, status: Mapping[str, str] | None = None) -> str:
    """CSV of every statistic of both sections, one line per run and section.

    Headers carry the SI unit (``max_lateral_m``, ``max_yaw_rad``, ``itae_m_s2``, ``duration_s``);
    floats are rounded to :data:`CSV_DIGITS` significant digits. ``rows`` as for
    :func:`format_table` but each a :func:`tracking_metrics` result, or a string (a marked
    run: its status, no numbers); ``status`` marks one section only: ``{name: text}`` for a run
    whose 'whole' section is not reported (e.g. a bag that starts mid-run), its 'converged'
    section kept. Writes ``file`` when given; returns the text.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["run", "status", "section", "converge_time_s", "goal_time_s", "after_goal_s",
                "dropped"] + [_unit_key(k) for k in STAT_KEYS])
    status = dict(status or {})
    items: Iterable = rows.items() if isinstance(rows, Mapping) else rows
    for name, m in items:
        if isinstance(m, str):
            for section in ("whole", "converged"):
                w.writerow([name, m, section, "", "", "", ""] + ["" for _ in STAT_KEYS])
            continue
        if not (isinstance(m, Mapping) and "whole" in m):
            raise ValueError(f"metrics_to_csv: run '{name}' is not a tracking_metrics() result")
        head = [csv_number(m.get("converge_time")), csv_number(m.get("goal_time")),
                csv_number(m.get("after_goal", 0.0)), m.get("dropped", 0)]
        for section in ("whole", "converged"):
            stats = m[section]
            mark = status.get(str(name)) if section == "whole" else None
            if stats is None:
                mark = mark or "not converged"
            values = ["" for _ in STAT_KEYS] if stats is None or mark else [csv_number(stats[k]) for k in STAT_KEYS]
            w.writerow([name, mark or "ok", section] + head + values)
    text = buf.getvalue()
    if file is not None:
        with open(file, "w", newline="") as f:
            f.write(text)
    return text
