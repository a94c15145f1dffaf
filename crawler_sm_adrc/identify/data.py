"""Bags -> :class:`~.segments.Series`: what identification reads from a field or SIL bag.

Read (relative names, any namespace unless one is given): the commands, from
``track_cmd_stamped`` (geometry_msgs/Vector3Stamped, x left, y right, stamped with the time the
control step computed them) when the bag has it, else from ``track_cmd`` (labelled left/right,
timed by when the recorder received them: a caveat); volts or m/s per the controller's
``output_mode``, from the bag's parameter events or the caller. The body speeds from
``ground_truth`` (when there is one), else ``odom``, else ``wheel_odom`` (both twists come from
the track encoders: then the fit compares encoder speeds and the skid cannot be measured),
``joint_states`` (track surface speeds, motor currents), ``/diagnostics`` (an ``estop`` value
marks estop stretches). The long topics are decoded as numpy columns (.bagcolumns).

The steps, each a function of its own: :func:`read_run` reads a bag into time-stamped tracks on
the robot's clock (a :class:`RecordedRun`); :func:`run_period` says its control period and where
it came from (``--control-period``, the recorded ``rate_hz`` of controller_node or excite_node in
``/parameter_events``, or, last, an estimate from the command intervals); :func:`resample` puts
the run on that period. Every command acts from the period it was computed in, held (as the
driver holds it) until the next: a period without a command of its own is a missed period and is
counted, never filled in. Unstamped commands are timed by their receive times mapped onto the
speed source's stamps (piecewise linear through that topic's receive/stamp pairs).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FilePath

import numpy as np

from .. import interfaces as I
from .bagcolumns import Columns, read_columns
from .fit import IdentifyError
from .segments import Series

SPEED_SOURCES = (I.GROUND_TRUTH, I.ODOM, I.WHEEL_ODOM)
#: Nodes whose ``rate_hz`` is the rate of track_cmd: excite_node in voltage mode, else controller_node.
RATE_NODES = ("excite_node", "controller_node")
#: Receive times running this far from the stamps' rate (or this far off them) are another clock.
CLOCK_RATE_TOL = 0.02
CLOCK_OFFSET_TOL = 1.0       # s
PHASE_TOL = 1e-6             # of a period: a time this close before a period's start is in it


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


def _command(msg, labels=I.TRACK_LABELS):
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


def _stamped_command(msg):
    """track_cmd_stamped (Vector3Stamped): the stamp, x = left, y = right."""
    return {**_STAMP, "left": (("vector", "x"), "<f8"), "right": (("vector", "y"), "<f8")}


def _select(topic: str, msgtype: str):
    """What identification reads of a topic (bagcolumns.read_columns)."""
    rel = topic.rsplit("/", 1)[-1]
    if msgtype == "nav_msgs/msg/Odometry" and rel in SPEED_SOURCES:
        return ("sec", "nanosec", "v", "omega"), _odometry
    if msgtype == "sensor_msgs/msg/JointState" and rel == I.JOINT_STATES:
        return ("sec", "nanosec", "vl", "vr", "il", "ir"), _joints
    if msgtype == "std_msgs/msg/Float64MultiArray" and rel == I.TRACK_CMD:
        return ("left", "right"), _command
    if msgtype == "geometry_msgs/msg/Vector3Stamped" and rel == I.TRACK_CMD_STAMPED:
        return ("sec", "nanosec", "left", "right"), _stamped_command
    if topic in (I.DIAGNOSTICS, I.PARAMETER_EVENTS):
        return "messages"
    return None


def _stamps(c: Columns) -> np.ndarray:
    """Header stamps (s) of a column set, 0 where a message had none."""
    t = c.fields["sec"] + c.fields["nanosec"] * 1e-9
    return np.where(np.isfinite(t), t, 0.0)


def _caveat(notes: list, caveats: list, text: str) -> None:
    """A note the report lists and the console summary repeats."""
    notes.append(text)
    caveats.append(text)


def _one(bag, cols, name, namespace):
    found = [t for t in bag.find(name, namespace) if bag.count(t) or len(cols.get(t, ()))]
    if len(found) > 1:
        raise IdentifyError(f"{bag.path}: several '{name}' topics {found}: pick one with --namespace")
    return found[0] if found else None


# --------------------------------------------------------------------------------------------
# The recorded run: tracks on the robot's clock


@dataclasses.dataclass
class SpeedTrack:
    """The body speeds: from ``topic`` (key: ground_truth, odom or wheel_odom), stamps ``t``
    (s, robot clock, sorted) and their receive times ``t_rx`` (s, the recorder's clock)."""

    topic: str
    key: str
    t: np.ndarray
    t_rx: np.ndarray
    v: np.ndarray
    omega: np.ndarray

    def on_robot_clock(self, t_rx) -> np.ndarray:
        """Receive times mapped onto the stamps (piecewise linear; NaN outside the track)."""
        return np.interp(np.asarray(t_rx, float), self.t_rx, self.t, left=np.nan, right=np.nan)


@dataclasses.dataclass
class CommandTrack:
    """The commands (n, 2: left, right) and when they were computed, on the robot's clock."""

    topic: str
    t: np.ndarray
    u: np.ndarray
    stamped: bool             # True: the stamps of track_cmd_stamped; False: receive times mapped


@dataclasses.dataclass
class Clocks:
    """How the recorder's clock (receive times) relates to the robot's (the speed stamps)."""

    rate: float               # d(receive time) / d(stamp) over the run
    offset: float             # median receive time minus stamp, s

    @property
    def same(self) -> bool:
        return abs(self.rate - 1.0) <= CLOCK_RATE_TOL and abs(self.offset) <= CLOCK_OFFSET_TOL

    def describe(self) -> str:
        return (f"its receive times run at {self.rate:.3g}x the stamps' rate, {self.offset:+.3g} s "
                "from them")


@dataclasses.dataclass
class RecordedRun:
    """One bag read: its tracks on the robot's clock and what the bag says of the run."""

    path: FilePath
    name: str
    speeds: SpeedTrack
    commands: CommandTrack
    clocks: Clocks
    joints: tuple | None          # (t, (n, 2) track speeds, (n, 2) currents) or None
    estop_changes: list           # (t, on) on the robot's clock
    rates: dict                   # node name -> recorded rate_hz
    input_mode: str | None
    notes: list
    caveats: list                 # what the console summary must also say


def _speed_track(bag, cols, namespace, notes, name) -> SpeedTrack:
    src = None
    for key in SPEED_SOURCES:
        src = _one(bag, cols, key, namespace)
        if src is not None and len(cols[src]) >= 10:
            break
        src = None
    if src is None:
        raise IdentifyError(f"{bag.path}: no odometry: none of {', '.join(SPEED_SOURCES)} has 10 messages "
                            "or more, so the response to the commands is unknown")
    c = cols[src]
    t_rx, t = c.t * 1e-9, _stamps(c)
    if np.all(t == 0.0):
        t = t_rx.copy()
        notes.append(f"{name}: {src} has no stamps: receive times used")
    order = np.argsort(t, kind="stable")
    return SpeedTrack(src, src.rsplit("/", 1)[-1], t[order], t_rx[order],
                      c.fields["v"][order], c.fields["omega"][order])


def _clocks(s: SpeedTrack) -> Clocks:
    span = s.t[-1] - s.t[0]
    rate = float((s.t_rx[-1] - s.t_rx[0]) / span) if span > 0 else 1.0
    return Clocks(rate=rate, offset=float(np.median(s.t_rx - s.t)))


def _usable(u, name, topic, notes, path):
    usable = np.isfinite(u).all(axis=1)
    if (~usable).any():
        notes.append(f"{name}: {int((~usable).sum())} {topic} message(s) without left/right values ignored")
    if usable.sum() < 10:
        raise IdentifyError(f"{path}: fewer than 10 usable {topic} messages: no commands")
    return usable


def _command_track(bag, cols, namespace, speeds: SpeedTrack, clocks: Clocks, notes, caveats,
                   name) -> CommandTrack:
    stamped = _one(bag, cols, I.TRACK_CMD_STAMPED, namespace)
    plain = _one(bag, cols, I.TRACK_CMD, namespace)
    if stamped is None and plain is None:
        raise IdentifyError(f"{bag.path}: no track_cmd messages: no commands, nothing to identify "
                            f"(topics: {', '.join(sorted(bag.types)) or 'none'})")
    if stamped is not None:
        c = cols[stamped]
        u = np.stack([c.fields["left"], c.fields["right"]], axis=1)
        usable = _usable(u, name, stamped, notes, bag.path)
        t, u = _stamps(c)[usable], u[usable]
        inside = (t >= speeds.t[0]) & (t <= speeds.t[-1])
        if inside.sum() < 10:
            raise IdentifyError(
                f"{bag.path}: the stamps of {stamped} ({t.min():.3f} to {t.max():.3f} s) do not overlap "
                f"those of {speeds.topic} ({speeds.t[0]:.3f} to {speeds.t[-1]:.3f} s): the nodes ran on "
                "different clocks (use_sim_time on some of them only?)")
        order = np.argsort(t, kind="stable")
        return CommandTrack(stamped, t[order], u[order], True)
    c = cols[plain]
    u = np.stack([c.fields["left"], c.fields["right"]], axis=1)
    usable = _usable(u, name, plain, notes, bag.path)
    t = speeds.on_robot_clock(c.t[usable] * 1e-9)
    ok = np.isfinite(t)
    if ok.sum() < 10:
        raise IdentifyError(f"{bag.path}: the commands do not overlap the odometry in time")
    _caveat(notes, caveats, f"{name}: no {I.TRACK_CMD_STAMPED}: commands timed by when the recorder "
            f"received them, mapped onto the {speeds.key} stamps (a period's phase may be off)")
    if not clocks.same:
        _caveat(notes, caveats, f"{name}: recorded on another clock than the robot's ({clocks.describe()}: "
                       "sim time recorded on wall time?): the receive times place commands to a period "
                       "or so only; record track_cmd_stamped (crawler_record's preset) to time them exactly")
    order = np.argsort(t[ok], kind="stable")
    return CommandTrack(plain, t[ok][order], u[usable][ok][order], False)


def _joint_track(bag, cols, namespace, speeds: SpeedTrack, notes, name):
    joints = _one(bag, cols, I.JOINT_STATES, namespace)
    if not joints:
        notes.append(f"{name}: no joint_states: no track speeds (skid) nor currents (current limit)")
        return None
    c = cols[joints]
    t = _stamps(c)
    unstamped = t == 0.0
    t[unstamped] = np.interp(c.t[unstamped] * 1e-9, speeds.t_rx, speeds.t)
    have = np.isfinite(c.fields["vl"]) & np.isfinite(c.fields["vr"])
    if have.sum() < 2:
        return None
    o = np.argsort(t[have], kind="stable")
    vel = np.stack([c.fields["vl"], c.fields["vr"]], axis=1)[have][o]
    eff = np.stack([c.fields["il"], c.fields["ir"]], axis=1)[have][o]
    return t[have][o], vel, eff


def _estop_changes(bag, cols, speeds: SpeedTrack) -> list:
    diag = _one(bag, cols, I.DIAGNOSTICS, None)
    changes = []
    for tr, msg in bag.messages[diag] if diag else ():
        for st in msg.status:
            for kv in st.values:
                if kv.key == "estop":
                    changes.append((float(np.interp(tr * 1e-9, speeds.t_rx, speeds.t)),
                                    kv.value.lower() == "true"))
    return changes


def _recorded_parameters(bag, commands: CommandTrack):
    """(controller output_mode or None, {node: rate_hz}) from ``/parameter_events``: the nodes
    in the commands' namespace when any of them is there."""
    events = _one(bag, {}, I.PARAMETER_EVENTS, None)
    found: dict[str, dict] = {}
    for _, ev in bag.messages[events] if events else ():
        values = found.setdefault(ev.node.rstrip("/"), {})
        for p in list(ev.new_parameters) + list(ev.changed_parameters):
            if p.name == "output_mode" and p.value.string_value:
                values["output_mode"] = p.value.string_value
            elif p.name == "mode" and p.value.string_value:
                values["mode"] = p.value.string_value
            elif p.name == "rate_hz" and p.value.type in (2, 3):       # integer or double
                values["rate_hz"] = float(p.value.double_value if p.value.type == 3 else p.value.integer_value)
    ns = commands.topic.rsplit("/", 1)[0]
    here = {n: v for n, v in found.items() if n.rsplit("/", 1)[0] == ns}
    found = here or found
    mode = None
    for node, values in found.items():
        if node.rsplit("/", 1)[-1] == "controller_node" and "output_mode" in values:
            mode = values["output_mode"]
    rates = {}
    for short in RATE_NODES:
        for node, values in found.items():
            if node.rsplit("/", 1)[-1] == short and "rate_hz" in values and \
                    (short != "excite_node" or values.get("mode") == "voltage"):
                rates[node] = values["rate_hz"]
    return mode, rates


def read_run(path, *, namespace: str | None = None, output_mode: str | None = None) -> RecordedRun:
    """Read one bag; IdentifyError when it holds nothing to identify."""
    bag, cols = read_columns(path, _select)
    name = FilePath(path).name
    notes = [f"{name}: {n}" for n in bag.notes]
    caveats = list(notes)                      # a truncated or unclosed bag is said at the end too
    speeds = _speed_track(bag, cols, namespace, notes, name)
    clocks = _clocks(speeds)
    commands = _command_track(bag, cols, namespace, speeds, clocks, notes, caveats, name)
    mode, rates = _recorded_parameters(bag, commands)
    if output_mode is not None and mode is not None and output_mode != mode:
        raise IdentifyError(f"{path}: --output-mode {output_mode} but the bag's controller ran in {mode}")
    mode = output_mode or mode
    if mode is None:
        mode = "voltage"
        notes.append(f"{name}: no controller output_mode in the bag: track_cmd taken as volts "
                     "(give --output-mode)")
    return RecordedRun(path=FilePath(path), name=name, speeds=speeds, commands=commands, clocks=clocks,
                       joints=_joint_track(bag, cols, namespace, speeds, notes, name),
                       estop_changes=_estop_changes(bag, cols, speeds), rates=rates, input_mode=mode,
                       notes=notes, caveats=caveats)


# --------------------------------------------------------------------------------------------
# The control period


@dataclasses.dataclass(frozen=True)
class Period:
    """A control period (s) and where it came from; ``estimated`` when no rate was recorded."""

    dt: float
    source: str
    estimated: bool = False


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


def run_period(run: RecordedRun, given: float | None = None) -> Period:
    """The run's control period: ``given`` (--control-period), else the recorded ``rate_hz`` of
    the node that sent track_cmd (excite_node in voltage mode, else controller_node), else an
    estimate from the command intervals (then ``estimated``)."""
    if given is not None:
        if not given > 0:
            raise IdentifyError(f"--control-period must be positive, got {given}")
        return Period(float(given), "--control-period")
    for short in RATE_NODES:
        rates = {n: r for n, r in run.rates.items() if n.rsplit("/", 1)[-1] == short}
        if len(set(rates.values())) > 1:
            raise IdentifyError(f"{run.path}: several {short}s ran at different rates {rates}: "
                                "pick one with --namespace, or give --control-period")
        if rates:
            node, rate = next(iter(rates.items()))
            return Period(1.0 / rate, f"{node} rate_hz {rate:g} (/parameter_events)")
    return Period(control_period(run.commands.t), "estimated from the command intervals", estimated=True)


JOIN_TOL = 0.05     # estimated periods within 5 % of each other are one control rate


def join_periods(runs: list[RecordedRun], given: float | None = None) -> list[Period]:
    """One period for bags to be joined: each bag's (:func:`run_period`), made one.

    Recorded rates must agree (a different rate is another identification). An estimate (a bag
    without a recorded rate) jitters with the machine's load: it joins the recorded period, or
    the other estimates, when within 5 %; the estimate is then replaced by that period.
    """
    periods = [run_period(r, given) for r in runs]
    recorded = {p.dt for p in periods if not p.estimated}
    if len(recorded) > 1:
        raise IdentifyError("the bags were recorded at different control periods: " + "; ".join(
            f"{r.name}: {p.dt:g} s ({p.source})" for r, p in zip(runs, periods)) + ": identify each rate apart")
    dts = [p.dt for p in periods]
    common = recorded.pop() if recorded else sorted(dts)[len(dts) // 2]
    far = [(r, p) for r, p in zip(runs, periods) if abs(p.dt - common) > JOIN_TOL * common]
    if far:
        raise IdentifyError(f"the bags have different control periods {sorted(set(dts))} s: " + "; ".join(
            f"{r.name}: {p.dt:g} s ({p.source})" for r, p in far) + f" against {common:g} s; "
            "give --control-period if they were one rate")
    return [p if p.dt == common else dataclasses.replace(p, dt=common) for p in periods]


# --------------------------------------------------------------------------------------------
# On the control period


@dataclasses.dataclass
class HeldCommands:
    """The command acting in each period of a grid, and how the periods were served."""

    u_left: np.ndarray
    u_right: np.ndarray
    gap: np.ndarray            # bool: no fresh command (stale: over 3 periods old, or none yet)
    missed: int                # periods without a command computed in them (the last one held)
    superseded: int            # commands replaced in their own period by a later one


def _grid(speeds: SpeedTrack, commands: CommandTrack, dt: float, path) -> np.ndarray:
    """The periods' starts: the speed source's phase (its samples are the periods' starts), from
    the first command's period to the last command or speed sample, whichever is first."""
    t0 = speeds.t[0]
    first = math.floor((max(commands.t[0], t0) - t0) / dt + PHASE_TOL)
    n = int(math.floor((min(commands.t[-1], speeds.t[-1]) - t0) / dt + PHASE_TOL)) - first
    if n < 50:
        raise IdentifyError(f"{path}: commands and odometry overlap for {max(n, 0) * dt:.2f} s only")
    return t0 + dt * (first + np.arange(n))


def hold_commands(commands: CommandTrack, grid: np.ndarray, dt: float) -> HeldCommands:
    """Each command acts from the period it was computed in (its time at or after the period's
    start) until the next command; several in one period: the last acts."""
    rel = (commands.t - grid[0]) / dt
    period_of = np.floor(rel + PHASE_TOL).astype(np.int64)     # grid index each command acts from
    k = np.searchsorted(period_of, np.arange(len(grid)), side="right") - 1
    have = k >= 0
    kk = np.clip(k, 0, None)
    age = np.where(have, np.arange(len(grid)) - period_of[kk], np.inf)
    inside = period_of[(period_of >= 0) & (period_of < len(grid))]
    served = np.unique(inside)
    first = int(served[0]) if served.size else len(grid)
    return HeldCommands(u_left=np.where(have, commands.u[kk, 0], np.nan),
                        u_right=np.where(have, commands.u[kk, 1], np.nan),
                        gap=age > 3.0, missed=int(len(grid) - first - served.size),
                        superseded=int(inside.size - served.size))


def _estop_mask(changes, grid) -> np.ndarray:
    estop = np.zeros(len(grid), dtype=bool)
    for (t0, on), (t1, _) in zip(changes, changes[1:] + [(math.inf, False)]):
        if on:
            estop |= (grid >= t0) & (grid < t1)
    return estop


def noise_std(x) -> float:
    """White-noise std of a sampled smooth signal: the robust spread of its second differences
    (median absolute deviation; a smooth signal's second difference is negligible)."""
    d2 = np.diff(np.asarray(x, dtype=float), n=2)
    d2 = d2[np.isfinite(d2)]
    if d2.size < 10:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def resample(run: RecordedRun, period: Period) -> Series:
    """The run on ``period``'s grid: commands held, speeds interpolated."""
    dt, name, notes, caveats = period.dt, run.name, list(run.notes), list(run.caveats)
    grid = _grid(run.speeds, run.commands, dt, run.path)
    held = hold_commands(run.commands, grid, dt)
    if held.missed or held.superseded:
        notes.append(f"{name}: {held.missed} of {len(grid)} periods had no command of their own (the last "
                     f"one held, as the driver holds it); {held.superseded} command(s) replaced within "
                     "their period")
    s = run.speeds
    vv, ww = np.interp(grid, s.t, s.v), np.interp(grid, s.t, s.omega)
    nan = np.full(len(grid), np.nan)
    vt_l, vt_r, i_l, i_r = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    if run.joints is not None:
        t_j, vel, eff = run.joints
        vt_l, vt_r = np.interp(grid, t_j, vel[:, 0]), np.interp(grid, t_j, vel[:, 1])
        i_l, i_r = np.interp(grid, t_j, eff[:, 0]), np.interp(grid, t_j, eff[:, 1])
    # sensor noise: the encoders' (joint_states, as the sensor model's track_speed_noise), and
    # the twist's when it is not ground truth
    noise = {}
    if np.isfinite(vt_l).any():
        noise["track_speed"] = noise_std(np.concatenate([vt_l, vt_r]))
    if s.key != I.GROUND_TRUTH:
        noise["v"], noise["omega"] = noise_std(s.v), noise_std(s.omega)
    timing = "stamps" if run.commands.stamped else "receive times"
    notes.insert(0, f"{name}: {len(grid) * dt:.1f} s at dt {dt:g} s ({period.source}); speeds from "
                    f"{s.topic}; commands from {run.commands.topic} ({run.input_mode}, timed by their {timing})")
    if period.estimated:
        _caveat(notes, caveats, f"{name}: no rate_hz of controller_node or excite_node in the bag: control "
                f"period {dt:g} s estimated from the command intervals (give --control-period)")
    return Series(name=name, dt=dt, t=grid, u_left=held.u_left, u_right=held.u_right, v=vv, omega=ww,
                  vt_left=vt_l, vt_right=vt_r, i_left=i_l, i_right=i_r, input_mode=run.input_mode,
                  estop=_estop_mask(run.estop_changes, grid), gap=held.gap, speed_source=s.key,
                  noise=noise, notes=notes, caveats=caveats)


def load_series(path, *, namespace: str | None = None, output_mode: str | None = None,
                dt: float | None = None) -> Series:
    """One bag on its control period (``dt``, else :func:`run_period`'s); IdentifyError when it
    cannot identify anything."""
    run = read_run(path, namespace=namespace, output_mode=output_mode)
    return resample(run, run_period(run, dt))
