"""The logic of can_bridge_node without ROS: what to send, what was received, how healthy it is.

:class:`BridgeCore` is driven by four kinds of events, each a method safe to call from any thread
(the node's executor, the TX thread, python-can's Notifier thread):

- ``on_track_cmd([left, right])``: the latest setpoints (V or m/s) with their arrival time;
  NaN/inf or a wrong length is ignored and counted.
- ``next_command(now)``: the command frame to send now. Zero (enable off) while the estop is
  latched, the bus is down, no track_cmd has arrived within ``cmd_timeout`` (watchdog), or after
  an estop release or a bus recovery until a track_cmd newer than that event arrives. Otherwise
  the setpoints clamped to ``max_voltage``/``max_speed`` (counted), slew-limited if
  ``slew_rate`` > 0, then clamped again to the DBC range by the codec (counted there).
- ``on_frame(msg)``: decode, count rejections by reason, keep the last feedback per side, the
  board status, and the dead-reckoned wheel odometry. Never raises.
- ``bus_down(reason)`` / ``bus_up()``: reported by the bus supervisor (or by SocketCAN bus-off /
  restarted error frames).

and is read through ``joint_state``, ``odometry``, ``feedback`` and ``diagnostics`` (plain
dataclasses the node turns into JointState, Odometry and DiagnosticStatus). The clock is
injected: every method takes ``now`` (seconds, monotonic) or reads ``clock()``.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Sequence

import can

from ..core.params import positive, spec
from ..core.smadrc import ControllerConfig
from . import errorframe
from .codec import CommandFrame, FeedbackFrame, M8Codec, Reason, Rejection, StatusFrame
from ..interfaces import JOINTS
from .mapping import MODES, SIDES
from .odometry import DeadReckoning

JOINT_NAMES = JOINTS


@dataclass(frozen=True)
class BridgeParams:
    """Parameters of can_bridge_node (its ROS parameters, same names)."""

    interface: str = spec("socketcan", choices=tuple(sorted(can.VALID_INTERFACES)),
                          doc="python-can interface (socketcan, virtual, pcan, slcan, remote, ...)")
    channel: str = spec("can0", doc="python-can channel (can0, vcan0, PCAN_USBBUS1, ws://127.0.0.1:54701/)")
    bitrate: int = spec(500000, lo=0, unit="bit/s",
                        doc="0: leave it to the adapter (socketcan: set with ip link)")
    bus_options: str = spec("", doc="extra python-can Bus keyword arguments as a YAML mapping, "
                                    "e.g. '{receive_own_messages: false}'")
    dbc_file: str = spec("config/m8.dbc", doc="DBC of the board's frames (relative: package share)")
    mapping_file: str = spec("config/m8_mapping.yaml", doc="quantity -> DBC name mapping (relative: package share)")
    output_mode: str = spec("voltage", choices=MODES, doc="meaning of track_cmd: volts or track m/s")
    tx_rate_hz: float = positive(50.0, unit="Hz", hi=1000.0, doc="command frames per second, steady")
    cmd_timeout: float = positive(0.2, unit="s", doc="no track_cmd for this long: zero command (watchdog)")
    # The package's track limits have one home, the controller's ControllerConfig: the bridge
    # without a params file clamps where the controller limits (not at the 48 V battery).
    max_voltage: float = positive(ControllerConfig.u_max, unit="V",
                                  doc="setpoint clamp in voltage mode (default: the controller's u_max)")
    max_speed: float = positive(ControllerConfig.speed_max, unit="m/s",
                                doc="setpoint clamp in speed mode (default: the controller's speed_max)")
    slew_rate: float = spec(0.0, lo=0.0, unit="V/s or m/s^2",
                            doc="largest setpoint change per second; 0: no slew limit")
    feedback_timeout: float = positive(0.1, unit="s", doc="feedback older than this: board ERROR, odometry paused")
    status_timeout: float = positive(0.5, unit="s", doc="board status older than this: WARN")
    track_gauge: float = positive(0.5, unit="m", doc="track centre distance b, for wheel odometry")
    can_log_file: str = spec("", doc="raw capture (.asc, .blf, .log); empty: none. Relative: working directory")
    can_log_max_bytes: int = spec(50_000_000, lo=0, unit="B", doc="rotate the capture at this size; 0: never")
    reconnect_min: float = positive(0.1, unit="s", doc="first reconnect delay after a bus fault")
    reconnect_max: float = positive(5.0, unit="s", doc="reconnect delay cap (doubling backoff)")
    shutdown_zero_frames: int = spec(3, lo=1, hi=100, doc="zero command frames sent on shutdown")

    def __post_init__(self):
        if self.reconnect_max < self.reconnect_min:
            raise ValueError(f"'reconnect_max' ({self.reconnect_max}) must be >= 'reconnect_min' "
                             f"({self.reconnect_min})")

    def limit(self) -> float:
        """The setpoint clamp for the output mode (V or m/s)."""
        return self.max_voltage if self.output_mode == "voltage" else self.max_speed


class Level(enum.IntEnum):
    """diagnostic_msgs/DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass
class DiagnosticData:
    name: str
    level: Level
    message: str
    values: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class JointStateData:
    name: tuple[str, str]
    position: tuple[float, float]   # m of track travelled (integrated speed)
    velocity: tuple[float, float]   # m/s track surface
    effort: tuple[float, float]     # A motor current (NaN: not reported)


@dataclass(frozen=True)
class OdometryData:
    x: float
    y: float
    theta: float
    v: float
    omega: float
    valid: bool                     # both sides' feedback fresh


@dataclass(frozen=True)
class SideFeedback:
    speed: float
    rpm: float
    current: float
    faults: int
    fault_names: tuple[str, ...]
    age: float


@dataclass
class Counters:
    tx: int = 0                     # command frames sent
    tx_failed: int = 0              # sends that raised
    rx: int = 0                     # accepted feedback and status frames
    cmd_clamped: int = 0            # setpoints clamped to max_voltage / max_speed
    cmd_ignored: int = 0            # track_cmd with NaN/inf or not two values
    unknown: int = 0                # frames with an id not in the mapping
    error_frames: int = 0
    foreign_commands: int = 0       # command frames from another sender on the bus
    bus_faults: int = 0
    reconnects: int = 0
    dropped: Counter = field(default_factory=Counter)   # by Reason value

    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class RateSchedule:
    """Ticks on a fixed grid (no drift). A caller late by up to ``catch_up`` periods gets the
    missed ticks back to back, so the average rate holds through a short stall (a busy CPU, the
    GIL); later than that, the ticks already past are given up instead of bursting (counted in
    ``skipped``) and the grid goes on at its next point: ticks taken + ``skipped`` = the grid
    points passed."""

    def __init__(self, rate_hz: float, start: float, catch_up: int = 2):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self.period = 1.0 / rate_hz
        self.next_time = float(start)
        self.catch_up = catch_up
        self.skipped = 0

    def due(self, now: float) -> bool:
        """True (and advance) if a tick is due at ``now``."""
        if now < self.next_time:
            return False
        self.next_time += self.period
        if now - self.next_time >= self.catch_up * self.period:   # hopelessly late: skip ahead
            passed = int((now - self.next_time) / self.period + 1e-9) + 1
            self.skipped += passed
            self.next_time += passed * self.period
        return True

    def wait_time(self, now: float) -> float:
        return max(0.0, self.next_time - now)


class SendGrid:
    """When the bridge sends a command frame: at once on a wake-up (a fresh ``track_cmd``, an
    estop), else on a :class:`RateSchedule` grid at ``rate_hz``.

    The grid starts one period after time starts (``sim_time``: the first non-zero clock, since
    a sim clock reads 0 until ``/clock`` arrives), restarts one period after a wake-up send or a
    clock jump back of over two periods, catches up two periods and skips ahead after a longer
    stall instead of bursting: frames + ``skipped`` = the grid points passed. A change of
    ``rate_hz`` (a live parameter) takes effect from the next point on."""

    CATCH_UP = 2

    def __init__(self, rate_hz: float, sim_time: bool = False):
        self.rate_hz = rate_hz
        self.sim_time = sim_time
        self._grid: RateSchedule | None = None
        self._skipped_before = 0      # given up by grids that have since restarted

    @property
    def next_time(self) -> float | None:
        """The next grid point, or None before the grid has started."""
        return None if self._grid is None else self._grid.next_time

    @property
    def skipped(self) -> int:
        """Grid periods given up after stalls, since start."""
        return self._skipped_before + (self._grid.skipped if self._grid is not None else 0)

    def _stop_grid(self) -> None:
        if self._grid is not None:
            self._skipped_before += self._grid.skipped
            self._grid = None

    def _restart(self, now: float) -> None:
        self._stop_grid()
        self._grid = RateSchedule(self.rate_hz, now + 1.0 / self.rate_hz, self.CATCH_UP)

    def due(self, now: float, wake: bool = False) -> bool:
        """True if a frame is due at ``now``: at once on a wake-up, else on the grid."""
        if self.sim_time and now <= 0.0:
            self._stop_grid()            # sim time has not started: nothing to send yet
            return False
        period = 1.0 / self.rate_hz
        if self._grid is None or now < self._grid.next_time - self.CATCH_UP * period:
            self._restart(now)
            return wake
        if wake:
            self._restart(now)
            return True
        self._grid.period = period
        return self._grid.due(now)

    def wait_time(self, now: float, poll: float) -> float:
        """How long the sender may sleep: to the next point, at most ``poll``."""
        if self._grid is None:
            return poll
        return min(self._grid.wait_time(now), poll)


class BridgeCore:
    """See the module docstring. ``clock`` gives monotonic seconds (injected for tests).

    ``frame_time``: dead reckoning integrates over the frames' own receive timestamps
    (``msg.timestamp``: socketcan's kernel time) where they have one, so a receive thread
    that falls behind and decodes a burst late still integrates 10 ms per feedback period;
    false (sim time or an injected clock, where frames carry another time): over the clock at
    decoding. Default: true with the wall clock ``time.monotonic`` only."""

    def __init__(self, codec: M8Codec, params: BridgeParams = BridgeParams(),
                 clock: Callable[[], float] = time.monotonic, frame_time: bool | None = None):
        self.codec = codec
        self.frame_time = (clock is time.monotonic) if frame_time is None else frame_time
        self.params = params
        self.clock = clock
        self._lock = threading.RLock()
        self.counters = Counters()
        now = clock()
        self.tx_schedule = RateSchedule(params.tx_rate_hz, now)
        self._cmd: tuple[float, float, float] | None = None   # left, right, arrival time
        self._cmd_seq = 0                    # accepted track_cmds so far
        self._fresh_seq = 0                  # a track_cmd must be numbered above this to be used
        self._estop = False
        self._out = (0.0, 0.0)               # setpoints of the last frame (slew state)
        self._last_tx_time: float | None = None
        self._counter = 0
        self.zero_reason: str | None = "no track_cmd yet"
        self._bus_ok = False
        self._bus_ever_up = False
        self._bus_error = "bus not opened yet"
        self._fb: dict[str, tuple[FeedbackFrame, float] | None] = {s: None for s in SIDES}
        self._status: tuple[StatusFrame, float] | None = None
        self._odom = DeadReckoning(params.track_gauge)
        self._odom_time: float | None = None
        self._fb_time: dict[str, float | None] = {s: None for s in SIDES}   # integration times
        self.odom_paused = 0.0            # s of feedback gaps over which odometry did not move
        self._travel = {s: 0.0 for s in SIDES}
        self._snapshot = (now, 0, 0, 0, 0, 0)   # t, tx, rx, dropped, unknown, error frames

    def _now(self, now: float | None) -> float:
        return self.clock() if now is None else now

    # ------------------------------------------------------------------ commands
    def on_track_cmd(self, values: Sequence[float], now: float | None = None) -> bool:
        """Take ``[left, right]``; False (counted in ``cmd_ignored``) if it is not two finite numbers."""
        try:
            left, right = (float(v) for v in values)
            ok = math.isfinite(left) and math.isfinite(right)
        except (TypeError, ValueError):
            ok = False
        with self._lock:
            if not ok:
                self.counters.cmd_ignored += 1
                return False
            self._cmd = (left, right, self._now(now))
            self._cmd_seq += 1
            return True

    def set_estop(self, active: bool) -> str:
        """Latch (True) or release (False) the estop; the reply text for the SetBool service."""
        with self._lock:
            if active:
                was, self._estop = self._estop, True
                return "estop already latched" if was else "estop latched: zero command until released"
            if not self._estop:
                return "estop was not latched"
            self._estop = False
            self._fresh_seq = self._cmd_seq
            return "estop released: zero command until a fresh track_cmd arrives"

    @property
    def estop(self) -> bool:
        return self._estop

    def _zero_reason(self, now: float) -> str | None:
        if self._estop:
            return "estop latched"
        if not self._bus_ok:
            return "bus down"
        if self._cmd is None:
            return "no track_cmd yet"
        t = self._cmd[2]
        if self._cmd_seq <= self._fresh_seq:
            return "waiting for a fresh track_cmd"
        if now - t > self.params.cmd_timeout:
            return f"watchdog: no track_cmd for {now - t:.3f} s"
        # A clock that jumped back (sim time restarted) makes the age negative: a command from
        # before the jump is stale. A small negative age is a track_cmd stamped just after the
        # TX thread read the clock, so only more than a timeout back counts.
        if t - now > self.params.cmd_timeout:
            return f"watchdog: clock jumped back {t - now:.3f} s since the last track_cmd"
        return None

    def command_setpoints(self, now: float | None = None) -> tuple[float, float, bool]:
        """The (left, right, enable) the next frame would carry, without sending or counting."""
        with self._lock:
            return self._setpoints(self._now(now), commit=False)

    def _setpoints(self, now: float, commit: bool) -> tuple[float, float, bool]:
        reason = self._zero_reason(now)
        if reason is not None:
            if commit:
                self.zero_reason = reason
            return 0.0, 0.0, False
        limit = self.params.limit()
        out = []
        dt = now - self._last_tx_time if self._last_tx_time is not None else self.tx_schedule.period
        for target, prev in zip(self._cmd[:2], self._out):
            u = min(max(target, -limit), limit)
            if commit and u != target:
                self.counters.cmd_clamped += 1
            if self.params.slew_rate > 0.0:
                step = self.params.slew_rate * max(dt, 0.0)
                u = min(max(u, prev - step), prev + step)
            out.append(u)
        if commit:
            self.zero_reason = None
        return out[0], out[1], True

    def next_command(self, now: float | None = None) -> can.Message:
        """The command frame to send at ``now`` (advances the alive counter)."""
        with self._lock:
            now = self._now(now)
            left, right, enable = self._setpoints(now, commit=True)
            msg = self.codec.encode_command(left, right, self.params.output_mode, enable, self._counter)
            self._counter += 1
            self._out = (left, right)
            self._last_tx_time = now
            return msg

    def zero_command(self, now: float | None = None) -> can.Message:
        """A zero, drivers-disabled command frame (shutdown), advancing the counter."""
        with self._lock:
            msg = self.codec.encode_command(0.0, 0.0, self.params.output_mode, False, self._counter)
            self._counter += 1
            self._out = (0.0, 0.0)
            self._last_tx_time = self._now(now)
            self.zero_reason = "shutdown"
            return msg

    def count_tx(self, ok: bool) -> None:
        with self._lock:
            if ok:
                self.counters.tx += 1
            else:
                self.counters.tx_failed += 1

    # ------------------------------------------------------------------ bus state
    def bus_down(self, reason: str, fault: bool = True) -> None:
        """The bus is unusable (``fault`` False: closed on purpose, not counted)."""
        with self._lock:
            if self._bus_ok and fault:
                self.counters.bus_faults += 1
            self._bus_ok = False
            self._bus_error = str(reason)

    def bus_up(self) -> None:
        """The bus works (again): commands stay zero until a track_cmd newer than this arrives."""
        with self._lock:
            if self._bus_ok:
                return
            if self._bus_ever_up:
                self.counters.reconnects += 1
            self._bus_ok = self._bus_ever_up = True
            self._bus_error = ""
            self._fresh_seq = self._cmd_seq
            self.codec.reset_counters()

    @property
    def bus_ok(self) -> bool:
        return self._bus_ok

    @property
    def bus_error(self) -> str:
        return self._bus_error

    # ------------------------------------------------------------------ receive
    def on_frame(self, msg: can.Message, now: float | None = None):
        """Decode and account for one received frame; returns the decoded event. Never raises."""
        with self._lock:
            try:
                now = self._now(now)
                event = self.codec.decode(msg)
                self._account(event, msg, now)
            except Exception as exc:  # a frame must never take the node down
                event = Rejection(Reason.DECODE_ERROR, getattr(msg, "arbitration_id", -1), repr(exc))
                self.counters.dropped[Reason.DECODE_ERROR.value] += 1
            return event

    def _account(self, event, msg: can.Message, now: float) -> None:
        if isinstance(event, Rejection):
            if event.reason is Reason.ERROR_FRAME:
                self.counters.error_frames += 1
                kind = errorframe.error_frame_kind(msg)
                if kind == errorframe.BUS_OFF:
                    self.bus_down("bus-off (controller error frame)")
                elif kind == errorframe.RESTARTED and not self._bus_ok:
                    self.bus_up()
            elif event.reason is Reason.UNKNOWN_ID:
                self.counters.unknown += 1
            else:
                self.counters.dropped[event.reason.value] += 1
        elif isinstance(event, FeedbackFrame):
            self.counters.rx += 1
            stamp = getattr(msg, "timestamp", 0.0) if self.frame_time else 0.0
            t = stamp if stamp and stamp > 0.0 else now
            self._integrate(t)
            self._fb[event.side] = (event, now)
            self._fb_time[event.side] = t
        elif isinstance(event, StatusFrame):
            self.counters.rx += 1
            self._status = (event, now)
        elif isinstance(event, CommandFrame):
            self.counters.foreign_commands += 1

    def _fresh(self, side: str, now: float) -> bool:
        fb = self._fb[side]
        return fb is not None and now - fb[1] <= self.params.feedback_timeout

    def _integrate(self, t: float) -> None:
        """Dead-reckon from the last update to this frame's time ``t`` (its receive stamp, else
        the clock at decoding) with the speeds held since then. Both sides' speeds must be fresh
        on that same timeline: a burst decoded late (a starved receive thread) is judged by its
        stamps, not by how long ago the previous frame was decoded."""
        t0, self._odom_time = self._odom_time, t
        if t0 is None:
            return
        dt = t - t0
        timeout = self.params.feedback_timeout
        fresh = all(ft is not None and t - ft <= timeout for ft in self._fb_time.values())
        if not (0.0 < dt <= timeout and fresh):
            if 0.0 < dt < 1e6:
                self.odom_paused += dt   # a feedback gap: no motion is made up for it
            return
        vl, vr = self._fb["left"][0].speed, self._fb["right"][0].speed
        self._odom.step(vl, vr, dt)
        self._travel["left"] += vl * dt
        self._travel["right"] += vr * dt

    # ------------------------------------------------------------------ outputs
    def feedback(self, now: float | None = None) -> dict[str, SideFeedback | None]:
        with self._lock:
            now = self._now(now)
            out = {}
            for side in SIDES:
                fb = self._fb[side]
                if fb is None:
                    out[side] = None
                    continue
                ev, t = fb
                names = tuple(self.codec.mapping.fault_names("feedback_" + side, ev.faults))
                out[side] = SideFeedback(ev.speed, ev.rpm, ev.current, ev.faults, names, now - t)
            return out

    def joint_state(self) -> JointStateData | None:
        """Track speeds, travel and currents; None before both sides have reported."""
        with self._lock:
            if any(self._fb[s] is None for s in SIDES):
                return None
            l, r = self._fb["left"][0], self._fb["right"][0]
            return JointStateData(JOINT_NAMES, (self._travel["left"], self._travel["right"]),
                                  (l.speed, r.speed), (l.current, r.current))

    def odometry(self, now: float | None = None) -> OdometryData:
        with self._lock:
            now = self._now(now)
            valid = all(self._fresh(s, now) for s in SIDES)
            o = self._odom
            if valid:
                o.set_speeds(self._fb["left"][0].speed, self._fb["right"][0].speed)
            v, w = (o.v, o.omega) if valid else (0.0, 0.0)
            return OdometryData(o.x, o.y, o.theta, v, w, valid)

    def reset_odometry(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        with self._lock:
            self._odom.reset(x, y, theta)

    def diagnostics(self, now: float | None = None) -> list[DiagnosticData]:
        """Two statuses: ``CAN bus`` and ``M8 board``; rates are since the previous call.

        Messages are short fixed texts (they change only when the situation does); numbers are
        in ``values``.
        """
        with self._lock:
            now = self._now(now)
            return [self._bus_status(now), self._board_status(now)]

    def _bus_status(self, now: float) -> DiagnosticData:
        c = self.counters
        t0, tx0, rx0, drop0, unk0, err0 = self._snapshot
        dt = now - t0
        dropped = c.dropped_total()
        self._snapshot = (now, c.tx, c.rx, dropped, c.unknown, c.error_frames)
        rate = (lambda n: n / dt) if dt > 0 else (lambda n: 0.0)
        new_drops, new_err = dropped - drop0, c.error_frames - err0
        values = {
            "bus_state": "up" if self._bus_ok else f"down: {self._bus_error}",
            "tx_rate_hz": f"{rate(c.tx - tx0):.1f}",
            "rx_rate_hz": f"{rate(c.rx - rx0):.1f}",
            "unknown_rate_hz": f"{rate(c.unknown - unk0):.1f}",
            "tx_frames": str(c.tx), "tx_failed": str(c.tx_failed), "rx_frames": str(c.rx),
            "unknown_frames": str(c.unknown), "error_frames": str(c.error_frames),
            "dropped_frames": str(dropped),
            **{f"dropped_{r.value}": str(c.dropped.get(r.value, 0))
               for r in Reason if r not in (Reason.UNKNOWN_ID, Reason.ERROR_FRAME)},
            "clamped_to_limit": str(c.cmd_clamped), "clamped_to_dbc": str(self.codec.clamped),
            "track_cmd_ignored": str(c.cmd_ignored), "foreign_command_frames": str(c.foreign_commands),
            "bus_faults": str(c.bus_faults), "reconnects": str(c.reconnects),
            "estop": str(self._estop).lower(),
            "command": self.zero_reason or "forwarding track_cmd",
            "track_cmd_age": f"{now - self._cmd[2]:.3f}" if self._cmd else "never",
        }
        if not self._bus_ok:
            return DiagnosticData("CAN bus", Level.ERROR, self._bus_error, values)
        warnings = []
        if self._estop:
            warnings.append("estop latched")
        if new_drops:
            warnings.append("malformed frames dropped")
        if new_err:
            warnings.append("error frames on the bus")
        if c.foreign_commands:
            warnings.append("another sender puts command frames on the bus")
        if warnings:
            return DiagnosticData("CAN bus", Level.WARN, "; ".join(warnings), values)
        return DiagnosticData("CAN bus", Level.OK, "bus up", values)

    def _board_status(self, now: float) -> DiagnosticData:
        values: dict[str, str] = {}
        problems, warnings, lost = [], [], []
        fb = self.feedback(now)
        for side in SIDES:
            f = fb[side]
            if f is None:
                values[f"{side}_feedback_age"] = "never"
                continue
            values.update({f"{side}_speed": f"{f.speed:.4f}", f"{side}_rpm": f"{f.rpm:.1f}",
                           f"{side}_current": f"{f.current:.2f}", f"{side}_faults": f"0x{f.faults:X}",
                           f"{side}_feedback_age": f"{f.age:.3f}"})
            if f.age > self.params.feedback_timeout:
                lost.append(side)
            if f.faults:
                problems.append(f"{side} driver fault: {', '.join(f.fault_names)}")
        if lost:
            problems.insert(0, "feedback lost: " + ", ".join(lost))
        if self._status is None:
            values["status_age"] = "never"
            warnings.append("no board status frame yet")
        else:
            st, t = self._status
            names = self.codec.mapping.fault_names("status", st.faults)
            values.update({"battery_voltage": f"{st.battery:.2f}", "board_faults": f"0x{st.faults:X}",
                           "heartbeat": str(st.heartbeat), "status_age": f"{now - t:.3f}"})
            if st.faults:
                problems.append(f"board fault: {', '.join(names)}")
            if now - t > self.params.status_timeout:
                warnings.append("board status stale")
        if all(fb[s] is None for s in SIDES):
            return DiagnosticData("M8 board", Level.STALE, "no feedback from the board yet", values)
        if problems:
            return DiagnosticData("M8 board", Level.ERROR, "; ".join(problems), values)
        if any(fb[s] is None for s in SIDES):
            warnings.insert(0, "feedback from one side only")
        if warnings:
            return DiagnosticData("M8 board", Level.WARN, "; ".join(warnings), values)
        return DiagnosticData("M8 board", Level.OK, "feedback fresh, no faults", values)
