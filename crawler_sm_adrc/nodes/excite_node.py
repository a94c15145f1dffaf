"""excite_node (crawler_excite): drive the identification sequence, within the user's limits.

The sequence (identify/excitation.py: steps, chirps and a PRBS in v and omega, both signs) starts
at the first fresh odom, from that pose. ``mode: reference`` publishes it on cmd_vel for
controller_node (closed loop, run guidance_node NOT at the same time); ``mode: voltage`` publishes
channel voltages as track volts on track_cmd (open loop: run the bridge WITHOUT controller_node).

In reference mode each channel's first step is a probe at ``probe_scale`` of its amplitude,
watched (identify/excitation.py ``ChannelWatch``): clean, the channel goes on at full amplitude;
an overshoot beyond ``overshoot_limit`` or ringing scales it down (``ring_scale``, to
``min_scale`` at least) and the run goes on; the log and the diagnostics say so.

Safety: every tick checks the limits (max_speed, max_turn_rate, max_duration, max_radius from
the start pose; track volts are clipped to max_voltage): the first limit reached ends the run at
zero, and the diagnostics say which. Stale odom (``odom_timeout``) ends it too. After the end,
and on SIGINT/SIGTERM, the node publishes zero (the bridge's own watchdog and estop stay in
charge of the tracks). With ``exit_when_done`` (the default) the executable then exits: 0 when
the sequence completed, 3 when a limit or stale odom stopped it, so a script or a launch file's
OnProcessExit can end the recording with it. config/excite.yaml; docs/identify.md.
"""

from __future__ import annotations

import dataclasses
import sys

from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc.identify.excitation import ChannelWatch, Excitation, ExcitationParams, limit_reason
from crawler_sm_adrc.interfaces import TRACK_LABELS
from crawler_sm_adrc.nodes.base import (CrawlerNode, labelled_array, node_main, stamped_track_cmd,
                                        wait_acked)
from crawler_sm_adrc.nodes.diagnostics import Diagnostics, finite
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, ODOM_SUB_QOS


@dataclasses.dataclass(frozen=True)
class ExciteNodeParams:
    """The node's own parameters (the sequence and limits are ExcitationParams)."""

    rate_hz: float = positive(50.0, unit="Hz", hi=1000.0, doc="rate of the published commands "
                              "(reference mode: cmd_vel; voltage mode: track_cmd, use the control rate)")
    odom_timeout: float = positive(0.2, unit="s", doc="odom older than this ends the run at zero")
    exit_when_done: bool = spec(True, doc="exit once the run has ended at zero (exit code 0: sequence "
                                "complete; 3: stopped at a limit or on stale odom)")


class RunEnded(Exception):
    """Raised out of the executor when the run has ended and ``exit_when_done``: the exit code."""

    def __init__(self, code: int):
        super().__init__(f"excitation ended (exit {code})")
        self.code = code


class ExciteNode(CrawlerNode):
    NAME = "excite_node"
    PARAMS_FILE = "excite.yaml"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", ExciteNodeParams, ()), ("", ExcitationParams, ()))

    def __init__(self, **kwargs):
        super().__init__(self.NAME, **kwargs)
        self.p: ExciteNodeParams = self.declare_group(ExciteNodeParams, key="node", read_only=True)
        self.x: ExcitationParams = self.declare_group(ExcitationParams, key="excite", read_only=True)
        self.sequence = Excitation(self.x)
        self.watches = (ChannelWatch(self.sequence, 0), ChannelWatch(self.sequence, 1))
        self.watch_events: list[str] = []
        self.odom_watch = self.watchdog(self.p.odom_timeout)
        self._odom = None            # (x, y, v, omega) of the last good odom
        self._start = None           # (t0 ns, x0, y0) once running
        self.state, self.stop_reason, self.phase = "waiting for odom", "", ""
        self.clock_note = ""         # said at the start: on the wall clock beside a /clock
        self.cmd_pub = self.create_publisher(TwistStamped, I.CMD_VEL, COMMAND_QOS) \
            if self.x.mode == "reference" else None
        self.track_pub = self.create_publisher(Float64MultiArray, I.TRACK_CMD, COMMAND_QOS) \
            if self.x.mode == "voltage" else None
        self.track_stamped_pub = self.create_publisher(Vector3Stamped, I.TRACK_CMD_STAMPED, COMMAND_QOS) \
            if self.x.mode == "voltage" else None
        self.create_subscription(Odometry, I.ODOM, self._on_odom, ODOM_SUB_QOS)
        self.diagnostics.values_fn = self._diagnostic_values
        self.timer = self.create_timer(1.0 / self.p.rate_hz, self._on_tick)
        self.check_unknown_parameters()
        self.get_logger().info(f"excitation of {self.sequence.duration:.0f} s in {self.x.mode} mode; "
                               f"limits |v| {self.x.max_speed:g} m/s, |omega| {self.x.max_turn_rate:g} "
                               f"rad/s, {self.x.max_voltage:g} V, {self.x.max_duration:g} s, "
                               f"{self.x.max_radius:g} m")

    def _on_odom(self, msg: Odometry) -> None:
        x, y, _, v, omega = I.odom_state(msg)
        if not finite(x, y, v, omega):
            self.rejects.reject("odom", f"non-finite odom x={x}, y={y}, v={v}, omega={omega}")
            return
        self._odom = (x, y, v, omega)
        self.odom_watch.feed()

    def _on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.state == "waiting for odom":
            if self._odom is None or self.odom_watch.stale():
                self._publish(0.0, 0.0)
                return
            self._start = (now, self._odom[0], self._odom[1])
            self.state = "running"
            self.get_logger().info("odom fresh: excitation started here")
            self._check_clock()
        if self.state != "running":
            self._publish(0.0, 0.0)
            return
        t = (now - self._start[0]) * 1e-9
        x, y, v, omega = self._odom
        reason = "odom stale" if self.odom_watch.stale() else limit_reason(
            self.x, t, v, omega, x - self._start[1], y - self._start[2])
        a, b, self.phase = self.sequence.at(t)
        if reason is None and self.phase == "done":
            reason = f"sequence complete ({self.sequence.duration:.0f} s)"
        if reason is not None:
            self._finish(reason)
            return
        for watch, asked, measured in zip(self.watches, (a, b), (v, omega)):
            event = watch.check(asked, measured, self.phase)
            if event:
                self.watch_events.append(event)
                if watch.reduced:          # rclpy: one severity per call site
                    self.get_logger().warning(event)
                else:
                    self.get_logger().info(event)
        a, b, _ = self.sequence.at(t)          # at the amplitude the watch left
        self._publish(a, b)
        scaled = [f"{n} at {k:.2g}" for n, k in zip(("v", "omega"), self.sequence.scale) if k != 1.0]
        self.diagnostics.update(Diagnostics.WARN if any(w.reduced for w in self.watches) else Diagnostics.OK,
                                f"running: {self.phase}" + (f" ({', '.join(scaled)} of the amplitude)"
                                                            if scaled else ""))

    def _check_clock(self) -> None:
        """The sequence's times are the node clock's: on the wall clock beside a simulation
        (someone publishes the clock topic) they are not the sim's, which runs at the speed
        the machine allows, so the excitation would differ from run to run. Say so."""
        if self.get_parameter("use_sim_time").value:
            return
        if self.count_publishers(self.clock_sources.topic):
            self.clock_note = (
                f"'{self.clock_sources.topic}' is published (a simulation or a bag) but this node "
                "runs on the wall clock: the sequence's steps and chirps are wall seconds, not "
                "sim seconds; in the SIL give -p use_sim_time:=true")
            self.get_logger().warning(self.clock_note)

    def _finish(self, reason: str) -> None:
        self.state, self.stop_reason = "done", reason
        self._publish(0.0, 0.0)
        complete = reason.startswith("sequence complete")
        if complete:               # rclpy: one severity per call site
            self.get_logger().info(f"stopped at zero: {reason}")
        else:
            self.get_logger().warning(f"stopped at zero: {reason}")
        self.diagnostics.update(Diagnostics.OK if complete else Diagnostics.WARN,
                                f"stopped at zero: {reason}")
        if self.p.exit_when_done:
            wait_acked(self.cmd_pub or self.track_pub)
            raise RunEnded(0 if complete else 3)

    def _publish(self, a: float, b: float) -> None:
        if self.cmd_pub is not None:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.twist.linear.x, msg.twist.angular.z = float(a), float(b)
            self.cmd_pub.publish(msg)
        else:
            volts = self.sequence.track_volts(a, b)
            self.track_pub.publish(labelled_array(TRACK_LABELS, volts))
            self.track_stamped_pub.publish(stamped_track_cmd(self.get_clock().now().to_msg(), *volts))

    def _diagnostic_values(self):
        t = 0.0 if self._start is None else (self.get_clock().now().nanoseconds - self._start[0]) * 1e-9
        return {"state": self.state, "phase": self.phase, "t": t, "stop_reason": self.stop_reason,
                "mode": self.x.mode, "ignored_odom": self.rejects.counts.get("odom", 0),
                "v_scale": self.sequence.scale[0], "omega_scale": self.sequence.scale[1]}

    def on_shutdown(self) -> None:
        self._publish(0.0, 0.0)   # the last word is zero
        wait_acked(self.cmd_pub or self.track_pub)


def main(args=None) -> int:
    try:
        return node_main(ExciteNode, sys.argv if args is None else args)
    except RunEnded as end:          # the node was shut down on the way out (zero sent)
        return end.code


if __name__ == "__main__":
    sys.exit(main())
