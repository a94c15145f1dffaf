"""can_bridge_node: track_cmd -> CAN command frames to the M8 board; its feedback -> ROS.

A thin wrapper over the pure bridge (``canbus/bridge.py`` :class:`BridgeCore`: watchdog, estop
latch, clamps, slew, zero-until-fresh, counters, dead reckoning, diagnostics data) and its bus
supervision (``canbus/bus.py`` :class:`BusSupervisor`: open, health checks, reconnect with
backoff, raw capture). This module adds the ROS side:

- ``track_cmd`` (Float64MultiArray ``[left, right]``, labelled or by position) feeds the core;
  NaN/inf or a wrong size is ignored and counted.
- A TX thread of its own sends command frames at a steady ``tx_rate_hz`` and supervises the
  bus; with ``send_on_track_cmd`` the track_cmd callback also sends one at once (then the
  steady grid restarts one period later, so the bus sees one frame per command and never a
  gap longer than a period). One lock serialises every send, so the alive counter is always
  in order and no frame goes out while the bus is being reopened or after the zeros.
- ``~/estop`` (std_srvs/SetBool): latch (true) or release (false); the reply says the state.
- Feedback decoded on python-can's Notifier thread is published there: ``joint_states`` (track
  travel, speed m/s, current A) and ``wheel_odom`` once both sides have reported again.
- ``/diagnostics``: the core's bus and board statuses folded into one, at 1 Hz and at once
  when the bus goes down or up or the estop changes.
- On shutdown the TX thread stops and ``shutdown_zero_frames`` zero commands are the last frames.

Timing: on wall time (``use_sim_time`` false) every age and period is time.monotonic; on sim
time they follow the node's clock, so the SIL's lock-step holds; reconnect backoff is always
wall time. ``sim_board`` (SIL only) adds :class:`~crawler_sm_adrc.nodes.lockstep_board.LockstepBoard`,
docs/can_bridge_node.md.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from typing import Callable

import can
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from crawler_sm_adrc.canbus.bridge import JOINT_NAMES, BridgeCore, BridgeParams, Level, SendGrid
from crawler_sm_adrc.canbus.bus import BusSupervisor
from crawler_sm_adrc.canbus.codec import FeedbackFrame, M8Codec
from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core.params import spec
from crawler_sm_adrc.interfaces import TRACK_LABELS
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.nodes.base import CrawlerNode, node_main
from crawler_sm_adrc.nodes.diagnostics import Diagnostics
from crawler_sm_adrc.nodes.lockstep_board import LockstepBoard
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, STATE_PUB_QOS


#: BridgeParams fields that change live (the rest define the bus, the protocol or the odometry,
#: and are fixed at start: changing them means reopening the bus or rebuilding the codec).
LIVE = ("tx_rate_hz", "cmd_timeout", "max_voltage", "max_speed", "slew_rate", "feedback_timeout",
        "status_timeout", "shutdown_zero_frames")
_POLL = 0.01           # s wall: longest TX-thread sleep on wall time (bus health checks)
_SIM_POLL = 0.002      # s wall: TX-thread poll of the sim clock (no wall deadline to sleep to)
_STATE_CHECK = 0.1     # s steady: bus up/down and estop checked for an immediate diagnostic
_BUS_ERROR_LOG = 10.0  # s: a bus that stays down is logged as ERROR at most this often


@dataclasses.dataclass(frozen=True)
class CanBridgeNodeParams:
    """The node's own parameters (the bridge's are BridgeParams)."""

    send_on_track_cmd: bool = spec(True, doc="send a command frame as soon as a track_cmd arrives "
                                   "(the steady tx_rate_hz grid restarts one period later); false: "
                                   "strictly tx_rate_hz frames, up to one period of latency")
    odom_frame: str = spec(I.ODOM_FRAME, doc="frame of wheel_odom's pose (read-only)")
    base_frame: str = spec(I.BASE_FRAME, doc="child frame of wheel_odom (read-only)")
    sim_board: bool = spec(False, doc="SIL only (read-only): a lock-step simulated M8 board on "
                           "the same virtual bus, fed by sim_node's joint_states remapped to "
                           "m8_board/encoders, driving sim_node through m8_board/motor_input")
    switch_interval: float = spec(0.001, unit="s", lo=0.0, hi=0.1, doc="read-only: Python's thread "
                                  "switch interval for this whole process (sys.setswitchinterval; "
                                  "0: leave Python's 5 ms). How long the TX thread can wait for the "
                                  "GIL while the receive thread decodes a flood of frames "
                                  "(docs/realtime.md)")

    def __post_init__(self):
        for name in ("odom_frame", "base_frame"):
            if not getattr(self, name):
                raise ValueError(f"'{name}' must not be empty")


class _NodeBridgeCore(BridgeCore):
    """BridgeCore that tells the node about each accepted feedback frame (Notifier thread)."""

    on_feedback: Callable[[FeedbackFrame], None] | None = None

    def on_frame(self, msg, now=None):
        event = super().on_frame(msg, now)
        if type(event) is FeedbackFrame and self.on_feedback is not None:
            self.on_feedback(event)
        return event


def _typed(value: str):
    """The core's diagnostic strings as numbers where they are numbers (formatted once, by C)."""
    for kind in (int, float):
        try:
            return kind(value)
        except (TypeError, ValueError):
            pass
    return value


def fold_diagnostics(statuses) -> tuple[int, str, dict]:
    """(level, message, values) of the node from the core's ``CAN bus`` and ``M8 board`` data.

    ERROR if either is ERROR; STALE if the bus works but the board never answered; WARN if
    either warns; the message names the part that is not OK, with its reason.
    """
    levels = [s.level for s in statuses]
    if Level.ERROR in levels:
        level = Level.ERROR
    elif Level.STALE in levels:
        level = Level.STALE
    elif Level.WARN in levels:
        level = Level.WARN
    else:
        level = Level.OK
    parts = [f"{s.name}: {s.message}" for s in statuses if s.level != Level.OK]
    message = "; ".join(parts) if parts else "CAN bus up, board feedback fresh"
    values = {k: _typed(v) for s in statuses for k, v in s.values.items()}
    return int(level), message, values


class CanBridgeNode(CrawlerNode):
    NAME = "can_bridge_node"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", BridgeParams, ()), ("", CanBridgeNodeParams, ()))

    def __init__(self, *, open_bus: Callable[[], can.BusABC] | None = None, **kwargs):
        """``open_bus`` (tests, tools): a factory for the bus instead of python-can's
        ``can.Bus(interface, channel, bitrate)``; the supervisor calls it at every (re)open."""
        super().__init__(self.NAME, **kwargs)
        ro = tuple(f.name for f in dataclasses.fields(BridgeParams) if f.name not in LIVE)
        self.p: BridgeParams = self.declare_group(BridgeParams, key="bridge", read_only=ro)
        self.node_p: CanBridgeNodeParams = self.declare_group(
            CanBridgeNodeParams, key="node",
            read_only=("odom_frame", "base_frame", "sim_board", "switch_interval"))
        if self.node_p.switch_interval > 0.0:
            sys.setswitchinterval(self.node_p.switch_interval)
        self.parameter_gate.add_check(self._check)
        self._check({"bridge": self.p, "node": self.node_p})
        codec = M8Codec(self.p.dbc_file, self.p.mapping_file)   # a bad mapping stops the start here

        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        # Dead reckoning over the frames' receive stamps: the kernel's on a real bus (wall time);
        # on sim time only with the simulated board, whose frames carry the sim time of the
        # encoder reading they encode (the Notifier thread may decode them late under load).
        self.core = _NodeBridgeCore(codec, self.p, clock=self._ros_seconds if self.sim_time
                                    else time.monotonic,
                                    frame_time=not self.sim_time or self.node_p.sim_board)
        self.supervisor = BusSupervisor.from_params(self.core, self.p, clock=time.monotonic)
        if open_bus is not None:
            self.supervisor.open_fn = open_bus
        self.core.on_feedback = self._on_feedback

        self.joint_pub = self.create_publisher(JointState, I.JOINT_STATES, STATE_PUB_QOS)
        self.odom_pub = self.create_publisher(Odometry, I.WHEEL_ODOM, STATE_PUB_QOS)
        self.create_subscription(Float64MultiArray, I.TRACK_CMD, self._on_track_cmd, COMMAND_QOS)
        self.create_service(SetBool, "~/estop", self._on_estop)
        self._joint_msg = JointState(name=list(JOINT_NAMES))
        self._odom_msg = Odometry()
        self._odom_msg.header.frame_id = self.node_p.odom_frame
        self._odom_msg.child_frame_id = self.node_p.base_frame
        self._reported: set[str] = set()
        self._closing = False

        self.board = None
        if self.node_p.sim_board:
            self.board = LockstepBoard(self, M8Codec(self.p.dbc_file, self.p.mapping_file),
                                       self.p.channel, self.p.output_mode)

        self.diagnostics.hardware_id = self.p.channel     # the CAN channel: can0, PCAN_USBBUS1, ...
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_state = None
        self._bus_logged_down = False
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(_STATE_CHECK, self._check_state, clock=steady)
        self.check_unknown_parameters()

        # TX: one thread sends every frame (steady rate, commands at once, zeros last)
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._tx_lock = threading.Lock()  # one sender at a time: alive counter in order
        self.tx_grid = SendGrid(self.p.tx_rate_hz, self.sim_time)   # frames at once or on the grid
        self._tx_thread = threading.Thread(target=self._tx_loop, name="can_bridge-tx", daemon=True)
        self._zero_frames_sent: int | None = None
        self._tx_thread.start()
        self.get_logger().info(
            f"{self.p.interface} bus on {self.p.channel!r}"
            + (f" at {self.p.bitrate} bit/s" if self.p.bitrate else "")
            + f", {self.p.output_mode} mode, ±{self.p.limit():g} {'V' if self.p.output_mode == 'voltage' else 'm/s'}"
            f", {self.p.tx_rate_hz:g} Hz{' + on each track_cmd' if self.node_p.send_on_track_cmd else ''}"
            f", cmd_timeout {self.p.cmd_timeout:g} s, {'sim' if self.sim_time else 'wall'} time"
            + (f", capture {self.p.can_log_file}" if self.p.can_log_file else "")
            + (", simulated board" if self.board else ""))

    # ------------------------------------------------------------------ parameters
    def _check(self, groups) -> None:
        p, n = groups["bridge"], groups["node"]
        if p.cmd_timeout < 1.0 / p.tx_rate_hz:
            raise param_specs.ParameterError(f"{self.NAME}: 'cmd_timeout' ({p.cmd_timeout} s) is shorter than "
                                             f"one TX period ({1.0 / p.tx_rate_hz:g} s)")
        if n.sim_board and p.interface != "virtual":
            raise param_specs.ParameterError(f"{self.NAME}: 'sim_board' needs interface 'virtual' (the board "
                                             f"shares the bridge's in-process bus), got '{p.interface}'")

    def _apply_parameters(self) -> None:
        changes = self.parameter_gate.take_pending()
        if changes is None:
            return
        if "bridge" in changes.groups:
            self.p = self.core.params = changes.groups["bridge"]   # read on the next frame
            self.tx_grid.rate_hz = self.p.tx_rate_hz
        if "node" in changes.groups:
            self.node_p = changes.groups["node"]
        self._wake.set()                  # a new tx period starts from now
        self.get_logger().info(f"parameters applied: {changes.describe()}")

    # ------------------------------------------------------------------ time
    def _ros_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ inputs
    def _on_track_cmd(self, msg: Float64MultiArray) -> None:
        try:
            values = I.unpack_array(msg, TRACK_LABELS)
        except ValueError as exc:
            self.core.on_track_cmd(())     # counted as ignored: not two values
            self.rejects.reject("track_cmd", str(exc))
            return
        if not self.core.on_track_cmd(values):
            self.rejects.reject("track_cmd", f"non-finite command {list(values)}")
            return
        if self.node_p.send_on_track_cmd:
            self._send_now()

    def _on_estop(self, request, response):
        response.message = self.core.set_estop(bool(request.data))
        response.success = True
        self._send_now()                  # the next frame (zero when latched) goes out now
        if request.data:       # rclpy fixes a call site's severity: one call per level
            self.get_logger().warning(f"estop service: {response.message}")
        else:
            self.get_logger().info(f"estop service: {response.message}")
        self._publish_diagnostics()
        return response

    # ------------------------------------------------------------------ TX thread
    def _send_now(self) -> bool:
        """A frame at once from the caller's thread (a track_cmd or estop callback): no thread
        hand-off, which under the GIL costs more than the frame. If the TX thread holds the bus
        (sending, or reopening it), it is woken to send instead. True if the frame went out
        here, before this returned."""
        if self._stop.is_set():
            return False
        if self._tx_lock.acquire(blocking=False):
            try:
                sent = self.core.counters.tx
                self._send_if_due(wake=True)
                return self.core.counters.tx > sent
            finally:
                self._tx_lock.release()
        self._wake.set()
        return False

    def _send_if_due(self, wake: bool) -> float:
        """Send the frame due now (``wake``: at once); call with ``_tx_lock`` held. Returns now."""
        now = self.core.clock()
        if self.tx_grid.due(now, wake) and self.supervisor.state == "connected":
            self.supervisor.send(self.core.next_command(now))
        return now

    def _tx_loop(self) -> None:
        sup, core = self.supervisor, self.core
        seen = (sup.state, sup.last_error)
        try:
            while not self._stop.is_set():
                with self._tx_lock:
                    sup.poll(time.monotonic())
                    changed = (sup.state, sup.last_error) != seen   # down, up, down for a new reason
                    seen = (sup.state, sup.last_error)
                    wake = self._wake.is_set()
                    if wake:
                        self._wake.clear()
                    now = self._send_if_due(wake)
                if changed:
                    self._bus_changed()
                self._wake.wait(self._sleep(now))
        except Exception as exc:  # never leave the tracks on a live command silently
            self.get_logger().fatal(f"TX thread failed: {exc!r}")
            raise
        finally:
            with self._tx_lock:       # the zero frames are the last: nothing sends after them
                self._zero_frames_sent = sup.close(core.params.shutdown_zero_frames)

    def _sleep(self, now: float) -> float:
        if self.sim_time:
            return _SIM_POLL
        return self.tx_grid.wait_time(now, _POLL)

    # ------------------------------------------------------------------ feedback (Notifier thread)
    def _on_feedback(self, event: FeedbackFrame) -> None:
        self._reported.add(event.side)
        if len(self._reported) < len(TRACK_LABELS) or self._closing:
            return
        self._reported.clear()
        try:
            self._publish_feedback()
        except Exception as exc:  # the node is going away under the Notifier: nothing to publish to
            if not self._closing:
                self.get_logger().error(f"feedback publish failed: {exc!r}",
                                        throttle_duration_sec=1.0)

    def _publish_feedback(self) -> None:
        js = self.core.joint_state()
        if js is None:
            return
        stamp = self.get_clock().now().to_msg()
        msg = self._joint_msg
        msg.header.stamp = stamp
        msg.name = list(js.name)
        msg.position = [float(v) for v in js.position]
        msg.velocity = [float(v) for v in js.velocity]
        msg.effort = [float(v) for v in js.effort]
        self.joint_pub.publish(msg)
        o = self.core.odometry()
        if not o.valid:
            return
        om = self._odom_msg
        om.header.stamp = stamp
        om.pose.pose.position.x, om.pose.pose.position.y = float(o.x), float(o.y)
        q = om.pose.pose.orientation
        q.x, q.y, q.z, q.w = I.quaternion_from_yaw(float(o.theta))
        om.twist.twist.linear.x, om.twist.twist.angular.z = float(o.v), float(o.omega)
        self.odom_pub.publish(om)

    # ------------------------------------------------------------------ diagnostics
    def _bus_changed(self) -> None:
        """The bus went down or came back (TX thread): say so now, so that even a fault the
        supervisor recovers from within milliseconds shows on /diagnostics as ERROR."""
        if self._closing or self._stop.is_set():
            return
        try:
            self._publish_diagnostics()
        except Exception as exc:  # never let diagnostics stop the frames
            self.get_logger().error(f"diagnostics failed: {exc!r}", throttle_duration_sec=1.0)

    def _state_key(self):
        return self.core.bus_ok, self.core.estop, self.supervisor.state

    def _check_state(self) -> None:
        self._apply_parameters()
        self._log_bus_state()
        if self._state_key() != self._diag_state:
            self._publish_diagnostics()

    def _log_bus_state(self) -> None:
        """A bus that is down is an ERROR on the console too (not only on /diagnostics): at
        once, then every ``_BUS_ERROR_LOG`` s while the supervisor keeps retrying."""
        sup = self.supervisor
        if sup.state == "waiting" and not self._stop.is_set():
            self._bus_logged_down = True
            self.get_logger().error(
                f"CAN bus {self.p.interface} '{self.p.channel}' down: {sup.last_error}; zero "
                f"commands, retrying ({sup.backoff.failures} failed attempts so far)",
                throttle_duration_sec=_BUS_ERROR_LOG)
        elif sup.state == "connected" and self._bus_logged_down:
            self._bus_logged_down = False
            self.get_logger().info(f"CAN bus {self.p.interface} '{self.p.channel}' up")

    def _publish_diagnostics(self) -> None:
        self._diag_state = self._state_key()
        level, message, values = fold_diagnostics(self.core.diagnostics())
        sup = self.supervisor
        values.update({"supervisor": sup.state, "bus_opens": sup.opens,
                       "tx_rate_setting_hz": self.p.tx_rate_hz, "output_mode": self.p.output_mode,
                       "send_on_track_cmd": self.node_p.send_on_track_cmd,
                       "tx_periods_skipped": self.tx_grid.skipped,
                       "ignored_track_cmd": self.rejects.counts.get("track_cmd", 0)})
        if not self._tx_thread.is_alive() and not self._stop.is_set():
            level, message = Diagnostics.ERROR, "TX thread died: no frames are sent"
        self.diagnostics.update(level, message, values)

    # ------------------------------------------------------------------ shutdown
    def close(self, timeout: float = 2.0) -> int | None:
        """Stop the TX thread (it sends the zero frames last) and the simulated board; returns
        the number of zero frames sent. Idempotent."""
        if self._stop.is_set() and not self._tx_thread.is_alive():
            return self._zero_frames_sent
        self._stop.set()
        self._wake.set()
        self._tx_thread.join(timeout)
        self._closing = True
        if self.board is not None:
            self.board.close()
        return self._zero_frames_sent

    def on_shutdown(self) -> None:
        sent = self.close()
        self.get_logger().info(f"bus closed after {sent or 0} zero command frames")

    def destroy_node(self):
        self.close()          # no thread may touch the node or the bus after this
        return super().destroy_node()


def main(args=None) -> int:
    return node_main(CanBridgeNode, sys.argv if args is None else args)


if __name__ == "__main__":
    sys.exit(main())
