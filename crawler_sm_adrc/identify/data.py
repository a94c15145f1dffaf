"""Bags -> :class:`~.segments.Series`: what identification reads from a field or SIL bag.

Read (relative names, any namespace unless one is given): ``track_cmd`` (the commands, labelled
left/right; volts or m/s per the controller's ``output_mode``, from the bag's parameter events or
the caller), the body speeds from ``ground_truth`` (when there is one), else ``odom``, else
``wheel_odom`` (both twists come from the track encoders: then the fit compares encoder speeds
and the skid cannot be measured),
``joint_states`` (track surface speeds, motor currents), ``/diagnostics`` (an ``estop`` value
marks estop stretches). The long topics are decoded as numpy columns (.bagcolumns). Everything is put on the control period: commands held as the driver
holds them, speeds interpolated. track_cmd carries no stamp: its receive times are mapped onto
the speed source's stamps (piecewise linear through that topic's receive/stamp pairs).
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath

import numpy as np

from .bagcolumns import read_columns
from .fit import IdentifyError
from .segments import Series

SPEED_SOURCES = ("ground_truth", "odom", "wheel_odom")


_STAMP = {"sec": (("header", "stamp", "sec"), "<i4"), "nanosec": (("header", "stamp", "nanosec"), "<u4")}


def _odometry(msg):
    """nav_msgs/Odometry: the stamp and the twist's v, omega."""
    return {**_STAMP, "v": (("twist", "twist", "linear", "x"), "<f8"),
            "omega": (("twist", "twist", "angular", "z"), "<f8")}


def _joints(msg):
    """sensor_msgs/JointState: the stamp, each track's speed and (when there) effort."""
    names = list(msg.name)
    il, ir = ((names.index("left_track"), names.index("right_track"))
              if "left_track" in names and "right_track" in names else (0, 1))
    if len(msg.velocity) <= max(il, ir):
        return None
    f = {**_STAMP, "vl": (("velocity", il), "<f8"), "vr": (("velocity", ir), "<f8")}
    if len(msg.effort) > max(il, ir):
        f.update(il=(("effort", il), "<f8"), ir=(("effort", ir), "<f8"))
    return f


def _command(msg, labels=("left", "right")):
    """track_cmd (Float64MultiArray): its left and right values, by label (unlabelled: the
    first two); None when the labels do not name both."""
    n, given = len(msg.data), [d.label for d in msg.layout.dim]
    if len(given) == n and all(given):
        if not all(k in given for k in labels):
            return None
        idx = [given.index(k) for k in labels]
    elif n >= len(labels):
        idx = list(range(len(labels)))
    else:
        return None
    return {k: (("data", i), "<f8") for k, i in zip(labels, idx)}


def _select(topic: str, msgtype: str):
    """What identification reads of a topic (bagcolumns.read_columns)."""
    rel = topic.rsplit("/", 1)[-1]
    if msgtype == "nav_msgs/msg/Odometry" and rel in SPEED_SOURCES:
        return ("sec", "nanosec", "v", "omega"), _odometry
    if msgtype == "sensor_msgs/msg/JointState" and rel == "joint_states":
        return ("sec", "nanosec", "vl", "vr", "il", "ir"), _joints
    if msgtype == "std_msgs/msg/Float64MultiArray" and rel == "track_cmd":
        return ("left", "right"), _command
    if topic in ("/diagnostics", "/parameter_events"):
        return "messages"
    return None


def _stamps(c) -> np.ndarray:
    """Header stamps (s) of a column set, 0 where a message had none."""
    t = c.fields["sec"] + c.fields["nanosec"] * 1e-9
    return np.where(np.isfinite(t), t, 0.0)


def _one(bag, cols, name, namespace):
    found = [t for t in bag.find(name, namespace) if bag.count(t) or len(cols.get(t, ()))]
    if len(found) > 1:
        raise IdentifyError(f"{bag.path}: several '{name}' topics {found}: pick one with --namespace")
    return found[0] if found else None


def _output_mode(bag, given):
    events = _one(bag, {}, "/parameter_events", None)
    mode = None
    if events:
        for _, ev in bag.messages[events]:
            if ev.node.rstrip("/").rsplit("/", 1)[-1] == "controller_node":
                for p in list(ev.new_parameters) + list(ev.changed_parameters):
                    if p.name == "output_mode" and p.value.string_value:
                        mode = p.value.string_value
    if given is not None and mode is not None and given != mode:
        raise IdentifyError(f"{bag.path}: --output-mode {given} but the bag's controller ran in {mode}")
    return given or mode


def control_period(t_cmd) -> float:
    """The control period of commands stamped ``t_cmd`` (s): their mean interval, gaps left out.

    Not the median interval: a command's receive time, mapped onto the speed source's stamps,
    lands anywhere within its period (it is sent when the controller has run), so single
    intervals spread over 0.5-1.5 periods and their median is skewed by a percent, and a grid
    one percent off the true period slips one period every hundred. The mean over a run is the
    period to a few parts in 10^5; rounded to 0.1 ms.
    """
    d = np.diff(np.asarray(t_cmd, dtype=float))
    d = d[d > 0]
    if d.size == 0:
        return 0.01
    d = d[d < 2.0 * np.median(d)]            # a gap (a stop, a lost message) is not a period
    return round(float(d.mean()), 4) if d.size else 0.01


def noise_std(x) -> float:
    """White-noise std of a sampled smooth signal: the robust spread of its second differences
    (median absolute deviation; a smooth signal's second difference is negligible)."""
    d2 = np.diff(np.asarray(x, dtype=float), n=2)
    d2 = d2[np.isfinite(d2)]
    if d2.size < 10:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def load_series(path, *, namespace: str | None = None, output_mode: str | None = None,
                dt: float | None = None) -> Series:
    """One bag on its control period; IdentifyError when it cannot identify anything."""
    bag, cols = read_columns(path, _select)
    name = FilePath(path).name
    notes = [f"{name}: {n}" for n in bag.notes]
    cmd_topic = _one(bag, cols, "track_cmd", namespace)
    if cmd_topic is None:
        raise IdentifyError(f"{path}: no track_cmd messages: no commands, nothing to identify "
                            f"(topics: {', '.join(sorted(bag.types)) or 'none'})")
    src = None
    for key in SPEED_SOURCES:
        src = _one(bag, cols, key, namespace)
        if src is not None and len(cols[src]) >= 10:
            break
        src = None
    if src is None:
        raise IdentifyError(f"{path}: no odometry: none of {', '.join(SPEED_SOURCES)} has 10 messages "
                            "or more, so the response to the commands is unknown")
    key = src.rsplit("/", 1)[-1]
    c = cols[src]
    tb = c.t * 1e-9
    ts = _stamps(c)
    if np.all(ts == 0.0):
        ts = tb.copy()
        notes.append(f"{name}: {src} has no stamps: receive times used")
    order = np.argsort(ts, kind="stable")
    tb, ts = tb[order], ts[order]
    v, w = c.fields["v"][order], c.fields["omega"][order]
    c = cols[cmd_topic]
    u = np.stack([c.fields["left"], c.fields["right"]], axis=1)
    usable = np.isfinite(u).all(axis=1)
    if (~usable).any():
        notes.append(f"{name}: {int((~usable).sum())} track_cmd message(s) without left/right values ignored")
    if usable.sum() < 10:
        raise IdentifyError(f"{path}: fewer than 10 usable track_cmd messages: no commands")
    t_cmd = np.interp(c.t[usable] * 1e-9, tb, ts, left=np.nan, right=np.nan)
    ok = np.isfinite(t_cmd)
    u = u[usable][ok]
    t_cmd = t_cmd[ok]
    if len(t_cmd) < 10:
        raise IdentifyError(f"{path}: the commands do not overlap the odometry in time")
    order = np.argsort(t_cmd, kind="stable")
    t_cmd, u = t_cmd[order], u[order]
    if dt is None:
        dt = control_period(t_cmd)
    # The grid keeps the speed source's phase: its samples are the periods' starts, and every
    # command received within a period (wherever the mapping puts it in there) acts from it.
    start = ts[0] + math.floor((max(t_cmd[0], ts[0]) - ts[0]) / dt + 1e-6) * dt   # the first command's period
    grid = start + dt * np.arange(max(0, int(math.floor((min(t_cmd[-1], ts[-1]) - start) / dt + 1e-6))))
    if len(grid) < 50:
        raise IdentifyError(f"{path}: commands and odometry overlap for {len(grid) * dt:.2f} s only")
    # a command acts from the control period it arrived in: it answers that period's odometry
    k = np.searchsorted(t_cmd, grid + (1.0 - 1e-6) * dt, side="right") - 1
    have = k >= 0
    kk = np.clip(k, 0, None)
    age = np.where(have, grid - t_cmd[kk], np.inf)
    ul = np.where(have, u[kk, 0], np.nan)
    ur = np.where(have, u[kk, 1], np.nan)
    gap = age > 3.0 * dt
    vv, ww = np.interp(grid, ts, v), np.interp(grid, ts, w)
    nan = np.full(len(grid), np.nan)
    vt_l, vt_r, i_l, i_r = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    joints = _one(bag, cols, "joint_states", namespace)
    if joints:
        c = cols[joints]
        t_j = _stamps(c)
        unstamped = t_j == 0.0
        t_j[unstamped] = np.interp(c.t[unstamped] * 1e-9, tb, ts)
        have_j = np.isfinite(c.fields["vl"]) & np.isfinite(c.fields["vr"])
        if have_j.sum() >= 2:
            o = np.argsort(t_j[have_j], kind="stable")
            t_j = t_j[have_j][o]
            vel = np.stack([c.fields["vl"], c.fields["vr"]], axis=1)[have_j][o]
            eff = np.stack([c.fields["il"], c.fields["ir"]], axis=1)[have_j][o]
            vt_l, vt_r = np.interp(grid, t_j, vel[:, 0]), np.interp(grid, t_j, vel[:, 1])
            i_l, i_r = np.interp(grid, t_j, eff[:, 0]), np.interp(grid, t_j, eff[:, 1])
    else:
        notes.append(f"{name}: no joint_states: no track speeds (skid) nor currents (current limit)")
    estop = np.zeros(len(grid), dtype=bool)
    diag = _one(bag, cols, "/diagnostics", None)
    if diag:
        changes = []
        for tr, msg in bag.messages[diag]:
            for st in msg.status:
                for kv in st.values:
                    if kv.key == "estop":
                        changes.append((float(np.interp(tr * 1e-9, tb, ts)), kv.value.lower() == "true"))
        for (t0, on), (t1, _) in zip(changes, changes[1:] + [(math.inf, False)]):
            if on:
                estop |= (grid >= t0) & (grid < t1)
    # sensor noise: the encoders' (joint_states, as the sensor model's track_speed_noise), and
    # the twist's when it is not ground truth
    noise = {}
    if np.isfinite(vt_l).any():
        noise["track_speed"] = noise_std(np.concatenate([vt_l, vt_r]))
    if key != "ground_truth":
        noise["v"], noise["omega"] = noise_std(v), noise_std(w)
    mode = _output_mode(bag, output_mode)
    if mode is None:
        mode = "voltage"
        notes.append(f"{name}: no controller output_mode in the bag: track_cmd taken as volts "
                     "(give --output-mode)")
    notes.insert(0, f"{name}: {len(grid) * dt:.1f} s at dt {dt:g} s; speeds from {src}; "
                    f"commands from {cmd_topic} ({mode})")
    return Series(name=name, dt=dt, t=grid, u_left=ul, u_right=ur, v=vv, omega=ww, vt_left=vt_l,
                  vt_right=vt_r, i_left=i_l, i_right=i_r, input_mode=mode, estop=estop, gap=gap,
                  speed_source=key, noise=noise, notes=notes)
