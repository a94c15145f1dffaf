"""Field-trial bags analysed: trajectory, errors and the paper's metrics of each run, no ROS.

For each bag (crawler_record's or ``ros2 bag record``'s, MCAP or sqlite3): the trajectory is
taken from ``ground_truth`` if the bag has it, else from ``odom``; the errors are recomputed
from it with :func:`metrics.errors_along_path` (the guidance node's own projection and
reference-point rule) against the reference path (the bag's last ``path`` message, or a path
file), and summarised by :func:`metrics.tracking_metrics`. Guidance and path parameters come
from the nodes' parameter file (default: the package's config/params.yaml), overridden by what
the bag's /parameter_events say guidance_node ran with, overridden by ``v0``. Whatever is wrong
with a bag (cut short, topics missing, time jumps, duplicates) is said in the run's notes, and
what can still be reported is. :mod:`.render` turns runs into tables and figures.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np
import yaml

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import metrics, paths
from crawler_sm_adrc.core import params as param_specs, resources
from crawler_sm_adrc.core.guidance import GuidanceParams
from crawler_sm_adrc.core.paths import Path, PathParams, load_waypoints
from crawler_sm_adrc.core.smadrc import ControllerConfig
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.trials.bagread import Bag, read_bag
from crawler_sm_adrc.trials.commands import CommandStats, command_stats
from crawler_sm_adrc.trials.recording import STATS_FILE

#: The topics the report looks for (relative names: found in any namespace, or --namespace).
TOPICS = {"path": I.PATH, "odom": I.ODOM, "ground_truth": I.GROUND_TRUTH, "cmd_vel": I.CMD_VEL,
          "track_cmd": I.TRACK_CMD, "joint_states": I.JOINT_STATES, "wheel_odom": I.WHEEL_ODOM,
          "tracking_error": I.TRACKING_ERROR, "disturbance": I.DISTURBANCE,
          "diagnostics": I.DIAGNOSTICS.lstrip("/"),
          "parameter_events": I.PARAMETER_EVENTS.lstrip("/")}
#: What is lost without each topic (said in the report when it is missing).
CONSEQUENCE = {
    "path": "no reference path in the bag (give --path-file)",
    "odom": "no measured pose (the errors use ground truth anyway)",
    "ground_truth": "errors computed from odom (the measured pose), not from ground truth",
    "joint_states": "no track speeds in the tracks figure",
    "track_cmd": "no track commands in the tracks figure",
    "disturbance": "no disturbance figures",
    "diagnostics": "no diagnostics timeline",
    "parameter_events": "guidance parameters from the parameter file, not from the run",
    "cmd_vel": "not needed by the report", "wheel_odom": "not needed by the report",
    "tracking_error": "not needed by the report (errors are recomputed)",
}
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
GAP = 1.0  # s: a pose gap longer than this (and 20 median periods) is reported


class ReportError(ValueError):
    """A bag gave no metrics; the message says why."""


@dataclasses.dataclass
class Run:
    """One bag, analysed. Times ``t`` in s of the pose source's clock (header stamps)."""

    name: str
    bag: Bag
    source: str                           # topic name the trajectory came from
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    path: Path | None
    path_source: str
    errors: dict[str, np.ndarray] | None  # lateral, longitudinal, heading, progress
    metrics: dict | None
    tracks: dict[str, np.ndarray]
    disturbance: dict[str, np.ndarray]
    diagnostics: list[tuple[float, str, int, str]]
    command_unit: str
    notes: list[str]
    missing: dict[str, str]
    goal_tolerance: float = GuidanceParams().goal_tolerance   # m, the rule that ended the metrics
    start_seen: bool = True               # False: the bag starts mid-path or already moving
    stop: float | None = None             # m from the last pose to the path's end (where it stopped)
    command_limit: float = ControllerConfig().limit   # the controller's per-track limit
    commands: CommandStats | None = None  # saturation and total variation, start to goal
    deadlines: Deadlines | None = None    # the controller's missed periods (its diagnostics)


@dataclasses.dataclass(frozen=True)
class Deadlines:
    """The controller's missed control periods while the bag recorded, from the cumulative
    ``missed_steps`` / ``steps`` of its /diagnostics status (a drop in a count: the node
    restarted, its new count is added)."""

    missed: int            # periods missed during the bag
    steps: int             # periods stepped during the bag
    before: int            # missed before the bag's first status (not in ``missed``)
    warnings: int          # statuses that said "deadline missed"
    status: str            # the status's name


#: A bag whose first pose projects farther along the path than this did not see the run's start
#: (the paper's start is at the path's start, 20 cm off it; 0.3 m is 0.6 s at 0.5 m/s).
START_PROGRESS = 0.3   # m
#: ... nor one whose robot already moves faster than this at the first pose (at rest: 0).
START_SPEED = 0.05     # m/s
NOT_SEEN = "start not in the bag"


# ---------------------------------------------------------------------------------------------
# Messages -> arrays

def _stamp(h) -> float:
    return I.stamp_seconds(h.stamp)


def _labelled_rows(rows, topic: str, labels: Sequence[str], notes: list[str]) -> list:
    """(receive time, values) of the arrays that have ``labels``; the others are counted in
    ``notes`` with the first reason, not dropped silently."""
    out, bad, reason = [], 0, ""
    for tb, msg in rows:
        try:
            out.append((tb, I.unpack_array(msg, labels)))
        except ValueError as exc:
            bad, reason = bad + 1, reason or str(exc)
    if bad:
        notes.append(f"{topic}: {bad} of {len(rows)} message(s) skipped ({reason})")
    return out


class _Clock:
    """Receive time (bag) -> the pose source's stamp time: piecewise linear through the poses'
    (receive, stamp) pairs, constant offset beyond them (sim time may run faster than wall)."""

    def __init__(self, t_bag: np.ndarray, t_stamp: np.ndarray):
        order = np.argsort(t_bag, kind="stable")
        self.b, self.s = t_bag[order], t_stamp[order]

    def __call__(self, tb) -> np.ndarray:
        tb = np.asarray(tb, dtype=float)
        if len(self.b) < 2:
            return tb - (self.b[0] - self.s[0]) if len(self.b) else tb
        out = np.interp(tb, self.b, self.s)
        out = np.where(tb < self.b[0], tb - self.b[0] + self.s[0], out)
        return np.where(tb > self.b[-1], tb - self.b[-1] + self.s[-1], out)


def _monotonic(t: np.ndarray, what: str, notes: list[str]) -> slice:
    """The longest stretch without a backward time jump (a restarted clock or bag loop)."""
    back = np.flatnonzero(np.diff(t) < 0.0)
    if back.size == 0:
        keep = slice(0, len(t))
    else:
        edges = np.concatenate(([0], back + 1, [len(t)]))
        k = int(np.argmax(np.diff(edges)))
        keep = slice(int(edges[k]), int(edges[k + 1]))
        jumps = ", ".join(f"{t[i] - t[i + 1]:.3g} s at t={t[i]:.3f}" for i in back[:3])
        notes.append(f"{what}: time goes back {back.size} time(s) ({jumps}{' ...' if back.size > 3 else ''}): "
                     f"restarted clock? Using the longest monotonic stretch, samples "
                     f"{keep.start}..{keep.stop - 1} of {len(t)}")
    tt = t[keep]
    if len(tt) > 2:
        dt = np.diff(tt)
        limit = max(GAP, 20.0 * float(np.median(dt)))
        gaps = np.flatnonzero(dt > limit)
        if gaps.size:
            notes.append(f"{what}: {gaps.size} gap(s) in time, longest {dt[gaps].max():.3g} s at "
                         f"t={tt[gaps[np.argmax(dt[gaps])]]:.3f} (messages lost?)")
    return keep


# ---------------------------------------------------------------------------------------------
# Parameters

def _guidance_parameters(params_file, bag: Bag, events: str | None, v0: float | None,
                         notes: list[str]) -> tuple[GuidanceParams, PathParams]:
    flat = _parameter_file(params_file)
    from_bag = {}
    for _, ev in bag.messages.get(events, []) if events else []:
        if ev.node.rstrip("/").rsplit("/", 1)[-1] != "guidance_node":
            continue
        for p in list(ev.new_parameters) + list(ev.changed_parameters):
            v = p.value
            value = {1: v.bool_value, 2: v.integer_value, 3: v.double_value,
                     4: v.string_value}.get(int(v.type))
            if value is not None:
                from_bag[p.name] = value
    if from_bag:
        flat = {**flat, **from_bag}
    g_names = {f.name for f in dataclasses.fields(GuidanceParams)}
    p_names = {f.name for f in dataclasses.fields(PathParams)}
    g_vals = {k: v for k, v in flat.items() if k in g_names}
    p_vals = {k[5:]: v for k, v in flat.items() if k.startswith("path.") and k[5:] in p_names}
    if v0 is not None:
        g_vals["v0"] = v0
    g = param_specs.validate(GuidanceParams, g_vals, where="guidance parameters")
    pp = param_specs.validate(PathParams, p_vals, where="path parameters")
    used = [k for k in from_bag if k in g_names or (k.startswith("path.") and k[5:] in p_names)]
    if used:
        notes.append("guidance parameters from the bag's parameter events: "
                     + ", ".join(f"{k}={from_bag[k]}" for k in sorted(used)))
    notes.append(f"reference point speed v0 = {g.v0:g} m/s"
                 + (" (--v0)" if v0 is not None else ""))
    return g, pp


def report_path_file(name) -> FilePath:
    """:func:`resources.resolve_path_file`, its error a ReportError."""
    try:
        return resources.resolve_path_file(name)
    except ValueError as exc:
        raise ReportError(str(exc)) from None


# ---------------------------------------------------------------------------------------------
# One bag

def recorder_notes(bag_path) -> list[str]:
    """What crawler_record counted (``recorder_stats.yaml``, if the bag has one): a line with
    the messages lost, per topic; none is written by other recorders."""
    f = FilePath(bag_path) / STATS_FILE
    if not f.is_file():
        return []
    try:
        doc = yaml.safe_load(f.read_text()) or {}
        topics = doc.get("topics") or {}
        received = sum(int(v.get("received", 0)) for v in topics.values())
        lost = {n: int(v.get("lost", 0)) for n, v in topics.items() if int(v.get("lost", 0))}
    except (yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
        return [f"recorder_stats.yaml is unreadable ({exc})"]
    if not lost:
        return [f"recorder: no message lost ({received} received)"]
    detail = ", ".join(f"{n} {k}" for n, k in sorted(lost.items()))
    return [f"recorder: {sum(lost.values())} message(s) LOST ({detail}; {received} received)"]


@dataclasses.dataclass
class Trajectory:
    """The poses a report is computed from: the ``source`` topic's messages (``rows``), their
    receive times ``tb`` and header stamps ``t`` (s), and the pose."""

    source: str
    tb: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    rows: np.ndarray

    def since(self, k0: int) -> "Trajectory":
        """The poses from index ``k0`` on."""
        return Trajectory(self.source, self.tb[k0:], self.t[k0:], self.x[k0:], self.y[k0:],
                          self.theta[k0:], self.rows[k0:])


@dataclasses.dataclass
class PathMetrics:
    """What the report computes against the reference path (all None without one)."""

    errors: dict | None = None
    metrics: dict | None = None
    stop: float | None = None      # m: the last pose from the path's end
    start_seen: bool = True


def analyse(bag_path, *, name: str | None = None, path_file=None, params_file=None,
            v0: float | None = None, namespace: str | None = None,
            converge_threshold: float = 0.05) -> Run:
    """Read one bag and compute everything the report shows. ReportError/BagError if it
    cannot give a trajectory."""
    bag = read_bag(bag_path)
    label = name or FilePath(bag_path).name
    if bag.total == 0:
        raise ReportError(f"{bag_path}: empty bag (no messages"
                          + (f"; topics {sorted(bag.types)})" if bag.types else ")"))
    notes = list(bag.notes) + recorder_notes(bag_path)
    topic = find_topics(bag, bag_path, namespace)
    missing = {k: CONSEQUENCE[k] for k, v in topic.items() if v is None}
    if path_file is not None:
        missing.pop("path", None)
    traj = trajectory(bag, topic, bag_path, notes)
    clock = _Clock(traj.tb, traj.t)
    g, pp = _guidance_parameters(params_file, bag, topic["parameter_events"], v0, notes)
    path, path_source, traj = bag_reference_path(bag, topic, path_file, pp, traj, clock, bag_path, notes)
    pm = PathMetrics() if path is None else path_metrics(bag, topic, path, traj, g, converge_threshold,
                                                         notes)
    if path is None:
        notes.append("no reference path: no metrics (give --path-file); figures without it")
    run = Run(name=label, bag=bag, source=traj.source, t=traj.t, x=traj.x, y=traj.y, theta=traj.theta,
              path=path, path_source=path_source, errors=pm.errors, metrics=pm.metrics, tracks={},
              disturbance={}, diagnostics=[], command_unit="V", notes=notes, missing=missing,
              start_seen=pm.start_seen, goal_tolerance=g.goal_tolerance, stop=pm.stop)
    _side_series(run, topic, clock)
    run.command_limit = _command_limit(params_file, bag, topic["parameter_events"], run.command_unit)
    if "u_left" in run.tracks:
        goal = pm.metrics["goal_time"] if pm.metrics else None
        t0 = float(traj.t[0])
        run.commands = command_stats(run.tracks["t_cmd"], run.tracks["u_left"], run.tracks["u_right"],
                                     run.command_limit, run.command_unit, t_start=t0,
                                     t_end=None if goal is None else t0 + goal)
    return run


def find_topics(bag, bag_path, namespace: str | None) -> dict[str, str | None]:
    """The bag's topic of each :data:`TOPICS` key (None where it has none); two of one kind are
    an error that asks for ``--namespace``."""
    topic: dict[str, str | None] = {}
    for key, rel in TOPICS.items():
        found = [t for t in bag.find(rel, namespace) if bag.count(t)]
        if len(found) > 1:
            raise ReportError(f"{bag_path}: several '{rel}' topics {found}: pick one with --namespace")
        topic[key] = found[0] if found else None
    return topic


def trajectory(bag, topic, bag_path, notes: list[str]) -> Trajectory:
    """Ground truth if recorded, else the measured pose; its longest stretch of monotonic stamps
    (receive times where it has no stamps), said in ``notes``."""
    src = topic["ground_truth"] if topic["ground_truth"] and bag.count(topic["ground_truth"]) >= 2 \
        else topic["odom"]
    if src is None or bag.count(src) < 2:
        raise ReportError(f"{bag_path}: no trajectory: neither ground_truth nor odom has 2 messages "
                          f"or more (topics: {', '.join(f'{t} {bag.count(t)}' for t in sorted(bag.types))})")
    rows = bag.messages[src]
    tb = np.array([t for t, _ in rows], dtype=float) * 1e-9
    ts = np.array([_stamp(m.header) for _, m in rows])
    if np.all(ts == 0.0):
        notes.append(f"{src} has no header stamps: using the bag's receive times")
        ts = tb.copy()
    x = np.array([m.pose.pose.position.x for _, m in rows])
    y = np.array([m.pose.pose.position.y for _, m in rows])
    th = np.array([I.yaw_from_quaternion(m.pose.pose.orientation) for _, m in rows])
    keep = _monotonic(ts, src, notes)
    traj = Trajectory(src, tb[keep], ts[keep], x[keep], y[keep], th[keep], rows[keep])
    notes.insert(0, f"trajectory from {src} ({len(traj.t)} poses, {traj.t[-1] - traj.t[0]:.2f} s)")
    return traj


def bag_reference_path(bag, topic, path_file, pp: PathParams, traj: Trajectory, clock, bag_path,
                       notes: list[str]) -> tuple[Path | None, str, Trajectory]:
    """(the reference path, where it came from, the poses it applies to): ``path_file``, else the
    bag's last ``path`` message (and only the poses after it, when the path changed)."""
    if path_file is not None:
        f = report_path_file(path_file)
        try:
            return Path(load_waypoints(f), spacing=pp.spacing, smooth=pp.smooth), f"file {f}", traj
        except ValueError as exc:
            raise ReportError(f"--path-file '{path_file}': {exc}") from None
    if not topic["path"]:
        return None, "none", traj
    msgs = bag.messages[topic["path"]]
    distinct = {tuple((p.pose.position.x, p.pose.position.y) for p in m.poses) for _, m in msgs}
    t_path, last = msgs[-1]
    if len(distinct) > 1:
        notes.append(f"{len(distinct)} different paths on {topic['path']}: using the last one "
                     f"and the poses after it arrived")
        k0 = int(np.searchsorted(traj.t, float(clock(t_path * 1e-9))))
        if len(traj.t) - k0 < 2:
            raise ReportError(f"{bag_path}: fewer than 2 poses after the last path arrived")
        traj = traj.since(k0)
    points = [(p.pose.position.x, p.pose.position.y) for p in last.poses]
    try:
        return (Path(points, spacing=pp.spacing, smooth=pp.smooth),
                f"topic {topic['path']} ({len(points)} poses)", traj)
    except ValueError as exc:
        notes.append(f"the path on {topic['path']} is unusable ({exc})")
        return None, "none", traj


def path_metrics(bag, topic, path: Path, traj: Trajectory, g: GuidanceParams, converge_threshold: float,
                 notes: list[str]) -> PathMetrics:
    """The errors along ``path`` (guidance's own rules), the paper's metrics from the first pose to
    the goal (:func:`_goal`), where the robot stopped; what is odd about them in ``notes``."""
    ts, x, y, rows = traj.t, traj.x, traj.y, traj.rows
    s0, start_notes = _start_check(path, ts, x, y, rows)
    notes += start_notes
    e = metrics.path_errors(path, ts, x, y, traj.theta, params=g, s_hint=s0)
    errors = {"lateral": e.lateral, "longitudinal": e.longitudinal, "heading": e.heading,
              "progress": e.progress}
    goal, goal_notes = _goal(bag, topic["diagnostics"], traj.source, ts, e)
    notes += goal_notes
    m = metrics.tracking_metrics(ts, e.lateral, e.longitudinal, e.heading,
                                 converge_threshold=converge_threshold, goal=goal)
    prog = e.progress
    end = float(np.nanmax(prog)) if np.isfinite(prog).any() else 0.0
    if goal is None:
        notes.append(f"the run ends {path.length - end:.2f} m before the path's end "
                     f"({end:.2f} of {path.length:.2f} m) and the robot never reported the "
                     f"goal: cut short?")
    elif m["after_goal"] > 0.0:
        notes.append(f"goal reached at t={m['goal_time']:.2f} s; the {m['after_goal']:.2f} s "
                     f"after it are not in the metrics")
    stop = float(math.hypot(x[-1] - path.x[-1], y[-1] - path.y[-1]))
    if goal is not None:
        notes.append(f"the last pose is {100 * stop:.2f} cm from the path's end "
                     f"({100 * abs(float(e.lateral[-1])):.2f} cm lateral), "
                     f"{_last_speed(ts, x, y, rows):.3f} m/s: where the robot stopped")
    if m["converged"] is None:
        notes.append(f"never converged (|lateral| < {100 * converge_threshold:g} cm)")
    return PathMetrics(errors, m, stop, not start_notes)


def _goal(bag, diagnostics_topic, pose_topic, ts, e) -> tuple[int | None, list[str]]:
    """(index of the first pose at the goal, notes): the robot's own goal, guidance_node's
    "goal reached" on /diagnostics (its latch on the pose it measured, the rule that ended the
    run), the guidance_node of the pose topic's namespace; without its statuses in the bag, the
    same latch run here on the trajectory's poses (``e``, metrics.path_errors)."""
    ns = pose_topic.rsplit("/", 1)[0]
    want = I.guidance_status_name(ns)
    reports, names = [], set()
    for _, msg in bag.messages.get(diagnostics_topic, []) if diagnostics_topic else []:
        for st in msg.status:
            if st.name.rsplit("/", 1)[-1] == "guidance_node":
                names.add(st.name)
                if st.name == want and st.message == I.GOAL_REACHED:
                    reports.append(_stamp(msg.header))
    if want not in names:
        why = (f"no {want} status in the bag's diagnostics" if not names else
               f"the diagnostics hold {', '.join(sorted(names))}, not {want}")
        return e.goal, [f"{why}: the goal is guidance's latch (goal_tolerance) on {pose_topic}"]
    after = [t for t in reports if t >= ts[0]]
    if not after:
        return None, [f"{want} never reported '{I.GOAL_REACHED}'"]
    k = int(np.searchsorted(ts, after[0]))
    note = f"the goal is where {want} reported '{I.GOAL_REACHED}' (t={after[0] - ts[0]:.2f} s)"
    if e.goal is None:
        note += f": {pose_topic} itself never came within goal_tolerance of the path's end"
    return min(k, len(ts) - 1), [note]


def _start_check(path: Path, t, x, y, rows) -> tuple[float, list[str]]:
    """(where to start the path search, warnings): a bag that starts mid-path, or with the robot
    moving, did not see the start of the run, so its whole-run maxima are unknown."""
    s0 = paths.locate(path, x[0], y[0])
    out = []
    if s0 > START_PROGRESS:
        out.append(f"WARNING: the bag starts mid-path ({s0:.2f} m along the {path.length:.2f} m "
                   f"path): the start of the run is not in the bag, so its whole-run statistics "
                   f"(max lateral ...) are not reported")
    speed = _first_speed(t, x, y, rows)
    if speed is not None and speed > START_SPEED:
        out.append(f"WARNING: the robot is already moving at the bag's first pose ({speed:.2f} m/s): "
                   f"the start of the run is not in the bag, so its whole-run statistics "
                   f"(max lateral ...) are not reported")
    return (s0 if s0 > START_PROGRESS else 0.0), out


def _first_speed(t, x, y, rows) -> float | None:
    """Speed at the first pose: the message's twist if it carries one, else the displacement
    over the first 0.5 s (None: too few poses to tell)."""
    twist = getattr(rows[0][1], "twist", None)
    if twist is not None:
        speeds = [math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) for _, m in rows[:50]]
        if any(speeds):
            return speeds[0]
    k = int(np.searchsorted(t, t[0] + 0.5))
    if k >= len(t) or t[k] <= t[0]:
        return None
    return float(math.hypot(x[k] - x[0], y[k] - y[0]) / (t[k] - t[0]))


def _last_speed(t, x, y, rows) -> float:
    """Speed at the last pose: the message's twist if it carries one, else the displacement
    over the last 0.5 s."""
    twist = getattr(rows[-1][1], "twist", None)
    if twist is not None:
        return float(math.hypot(twist.twist.linear.x, twist.twist.linear.y))
    k = max(0, int(np.searchsorted(t, t[-1] - 0.5)) - 1)
    return float(math.hypot(x[-1] - x[k], y[-1] - y[k]) / (t[-1] - t[k])) if t[-1] > t[k] else 0.0


def _side_series(run: Run, topic: dict, clock: _Clock) -> None:
    bag = run.bag
    if topic["joint_states"]:
        rows = bag.messages[topic["joint_states"]]
        t, vl, vr = [], [], []
        for tb, msg in rows:
            names = list(msg.name)
            vel = list(msg.velocity)
            try:
                il, ir = (names.index(j) for j in I.JOINTS)
            except ValueError:
                il, ir = 0, 1
            if len(vel) > max(il, ir):
                st = _stamp(msg.header)
                t.append(st if st else float(clock(tb * 1e-9)))
                vl.append(vel[il])
                vr.append(vel[ir])
        run.tracks.update(t=np.array(t), v_left=np.array(vl), v_right=np.array(vr))
    if topic["track_cmd"]:
        rows = _labelled_rows(bag.messages[topic["track_cmd"]], topic["track_cmd"], I.TRACK_LABELS,
                              run.notes)
        run.tracks.update(t_cmd=clock(np.array([tb for tb, _ in rows]) * 1e-9),
                          u_left=np.array([v[0] for _, v in rows]),
                          u_right=np.array([v[1] for _, v in rows]))
    if topic["disturbance"]:
        rows = _labelled_rows(bag.messages[topic["disturbance"]], topic["disturbance"],
                              I.DISTURBANCE_LABELS, run.notes)
        if rows:
            run.disturbance.update(t=clock(np.array([tb for tb, _ in rows]) * 1e-9),
                                   z3_v=np.array([v[0] for _, v in rows]),
                                   z3_w=np.array([v[1] for _, v in rows]))
    if topic["diagnostics"]:
        counts = []      # (name, missed_steps, steps, deadline warning) of the controller's statuses
        for tb, msg in bag.messages[topic["diagnostics"]]:
            st = float(clock(tb * 1e-9))
            for s in msg.status:
                level = s.level if isinstance(s.level, int) else int.from_bytes(bytes(s.level), "little")
                run.diagnostics.append((st, s.name, int(level), s.message))
                values = {kv.key: kv.value for kv in s.values}
                if "missed_steps" in values:
                    try:
                        counts.append((s.name, int(values["missed_steps"]), int(values.get("steps", 0)),
                                       "deadline missed" in s.message))
                    except ValueError:
                        pass
        run.deadlines = deadlines(counts, run.notes)
    if topic["parameter_events"]:
        for _, ev in bag.messages[topic["parameter_events"]]:
            if ev.node.rstrip("/").rsplit("/", 1)[-1] == "controller_node":
                for p in list(ev.new_parameters) + list(ev.changed_parameters):
                    if p.name == "output_mode" and p.value.string_value:
                        run.command_unit = "m/s" if p.value.string_value == "speed" else "V"


def deadlines(counts: Sequence[tuple[str, int, int, bool]], notes: list[str]) -> Deadlines | None:
    """The missed periods of the controller's statuses (name, missed_steps, steps, warned), in
    bag order; None without any. Statuses of several names (controllers in several
    namespaces): the first name's, and a note."""
    if not counts:
        return None
    names = list(dict.fromkeys(c[0] for c in counts))
    if len(names) > 1:
        notes.append(f"missed deadlines of '{names[0]}' only (statuses with missed_steps: "
                     f"{', '.join(names)}; pick one with --namespace)")
    mine = [c for c in counts if c[0] == names[0]]
    missed = steps = 0
    for (_, m0, s0, _), (_, m1, s1, _) in zip(mine, mine[1:]):
        restarted = m1 < m0 or s1 < s0
        missed += m1 if restarted else m1 - m0
        steps += s1 if restarted else s1 - s0
    return Deadlines(missed=missed, steps=steps, before=mine[0][1],
                     warnings=sum(1 for c in mine if c[3]), status=names[0])


def controller_limit(params_file, unit: str) -> float:
    """The controller's per-track command limit (u_max in voltage mode, speed_max in speed
    mode, unit "V" or "m/s") as the parameter file's controller_node section sets it (default:
    the package's config/params.yaml); ControllerConfig's default where it does not."""
    key = "speed_max" if unit == "m/s" else "u_max"
    pf = FilePath(params_file) if params_file else config_path("params.yaml")
    try:
        value = param_specs.ros_parameters(param_specs.load_yaml(pf), "controller_node", where=str(pf)).get(key)
    except param_specs.ParameterError:
        value = None
    default = ControllerConfig(output_mode="speed" if unit == "m/s" else "voltage").limit
    return float(value) if isinstance(value, (int, float)) and value > 0 else default


def _command_limit(params_file, bag: Bag, events: str | None, unit: str) -> float:
    """:func:`controller_limit`, overridden by what the bag's /parameter_events say
    controller_node ran with."""
    key = "speed_max" if unit == "m/s" else "u_max"
    value = controller_limit(params_file, unit)
    for _, ev in bag.messages.get(events, []) if events else []:
        if ev.node.rstrip("/").rsplit("/", 1)[-1] == "controller_node":
            for p in list(ev.new_parameters) + list(ev.changed_parameters):
                if p.name == key and int(p.value.type) in (2, 3):
                    given = p.value.double_value if int(p.value.type) == 3 else p.value.integer_value
                    value = float(given) if given > 0 else value
    return value


def hold(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``values`` (at ``t_src``) held onto times ``t`` (before the first sample: the first)."""
    if len(t_src) == 0:
        return np.full(len(t), np.nan)
    k = np.searchsorted(t_src, t, side="right") - 1
    return np.asarray(values)[np.clip(k, 0, None)]


# ---------------------------------------------------------------------------------------------
# Eq. 47

IMPROVED = tuple((k, h) for k, h, _ in metrics.TABLE_COLUMNS) + (("itae", "ITAE"),)


def improvements(runs: Sequence[Run], section: str = "whole") -> list[tuple[str, dict[str, float | None]]]:
    """Eq. 47 of every later run against the first, per column (None: undefined)."""
    def stats(r):   # a run without its start has no whole-run statistics
        return r.metrics[section] if r.metrics and (r.start_seen or section != "whole") else None

    base = stats(runs[0]) if runs else None
    out = []
    for r in runs[1:]:
        s = stats(r)
        row = {}
        for k, _ in IMPROVED:
            try:
                row[k] = None if base is None or s is None else metrics.improvement(base[k], s[k])
            except ValueError:
                row[k] = None
        out.append((r.name, row))
    return out


#: A path whose waypoints all lie within this of the paper's U or V path is that path.
SAME_PATH = 0.01   # m


def paper_path(path: Path | None) -> str | None:
    """'u' or 'v' when ``path`` is the paper's U or V path (the package's waypoint files, every
    point within SAME_PATH), else None: the paper's Tables 4/6 are of those paths only."""
    if path is None:
        return None
    for key in resources.PATH_FILES:
        ref = np.asarray(load_waypoints(resources.resolve_path_file(key)), dtype=float)
        if abs(path.length - Path(ref).length) > SAME_PATH:
            continue
        d = [paths.locate(path, px, py) for px, py in ref]   # each waypoint onto the path
        px, py = np.interp(d, path.s, path.x), np.interp(d, path.s, path.y)
        if np.all(np.hypot(px - ref[:, 0], py - ref[:, 1]) <= SAME_PATH):
            return key
    return None


def reference_path(path_file, params_file=None) -> Path:
    """The --path-file as a Path (the nodes' path.spacing/smooth); ReportError naming the file
    when it cannot be one (missing, empty, a single point, ...)."""
    f = report_path_file(path_file)
    try:
        pp = param_specs.validate(PathParams, {k[5:]: v for k, v in _parameter_file(params_file).items()
                                               if k.startswith("path.")}, where="path parameters")
        return Path(load_waypoints(f), spacing=pp.spacing, smooth=pp.smooth)
    except ValueError as exc:
        raise ReportError(f"--path-file '{path_file}': {exc}") from None


def _parameter_file(params_file) -> dict:
    pf = FilePath(params_file) if params_file else config_path("params.yaml")
    doc = param_specs.load_yaml(pf)          # an unreadable file is an error (ParameterError) ...
    try:
        return param_specs.ros_parameters(doc, "guidance_node", where=str(pf))
    except param_specs.ParameterError:       # ... a file without a guidance_node section is not
        return {}
