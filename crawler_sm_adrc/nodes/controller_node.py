"""controller_node: the SM-ADRC velocity controller (core/smadrc.py) as a ROS 2 node.

cmd_vel (v_d, omega_d) + odom (v, omega) -> track_cmd [left, right] at ``rate_hz``, plus the two
ESOs' total-disturbance estimates on controller/disturbance. A velocity controller first: any
TwistStamped source (guidance_node, Nav2, teleop) drives it.

Safety: stale odom (``odom_timeout``) or stale cmd_vel (``cmd_timeout``) -> zero command from
the next control step on, observers and integrators reset; when both are fresh again the
observer restarts at the measurement (no jump). A non-finite message is ignored and counted.
SIGINT/SIGTERM publish a final zero command.

Standstill (``standstill``): a zero cmd_vel (both components exactly 0, as guidance_node at the
goal, Nav2 and teleop send) first brakes the robot in closed loop; once it is at rest (below
``standstill_speed`` and ``standstill_yaw_rate``) 'zero' (the default) commands zero and resets
the observers and integrals until a non-zero cmd_vel comes, so no estimate drifts and no
integral winds up at rest; 'hold' keeps closing the loop on zero speed (a slope the robot would
otherwise roll down, at the cost of a command that follows the observer's drift).

Under load (a busy CPU, a slow executor) the loop degrades without bursts: one step per period
at most (rclpy's timer skips the periods it missed; an odom stamped over a period before the
node's clock, one that queued up during a stall, updates the measurement but takes no step of
its own: the tick takes it); a step taken more than 1.5 periods after
the previous one is counted in ``late_steps`` and the periods it skipped in ``missed_steps``
(the observer takes its fixed step once: skipped periods are not caught up); diagnostics say
"deadline missed" (WARN) for a second after one. ``stale_stops`` counts the watchdog stops.
"""

from __future__ import annotations

import dataclasses
import sys

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from crawler_sm_adrc.core import params as P
from crawler_sm_adrc.core import resources
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc.core.smadrc import GAIN_NAMES, ChannelGains, ControllerConfig, VelocityController
from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE, load_gains_file
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.interfaces import CHANNELS, DISTURBANCE_LABELS, TRACK_LABELS
from crawler_sm_adrc.nodes.base import CrawlerNode, labelled_array, node_main, wait_acked
from crawler_sm_adrc.nodes.parameters import Changes
from crawler_sm_adrc.nodes.diagnostics import Diagnostics, finite
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, MONITOR_QOS, ODOM_SUB_QOS


@dataclasses.dataclass(frozen=True)
class ControllerNodeParams:
    """The node's own parameters (the controller's are ControllerConfig and ChannelGains)."""

    rate_hz: float = positive(100.0, unit="Hz", hi=1000.0,
                              doc="control rate; the observer's step is 1/rate_hz (read-only)")
    odom_timeout: float = positive(0.2, unit="s", doc="odom older than this stops the robot: "
                                   "2-4 missed poses of a 10-20 Hz localisation")
    cmd_timeout: float = positive(0.5, unit="s", doc="cmd_vel older than this stops the robot "
                                  "(as twist_mux: 10 missed Nav2 commands at 20 Hz)")
    sync_to_odom: bool = spec(True, doc="take the control step as soon as an odom message arrives "
                              "within the last half of a period instead of at the timer's tick (that "
                              "tick then passes): the odom->track_cmd latency is the step's compute "
                              "time, not up to a period; false: every step at the timer")
    standstill: str = spec("zero", choices=("zero", "hold"), doc="at a zero cmd_vel with the "
                           "robot at rest: 'zero' = zero track_cmd, observers and integrals reset "
                           "until a non-zero cmd_vel; 'hold' = keep controlling to zero speed")
    standstill_speed: float = positive(0.02, unit="m/s", doc="|v| below this (with a zero cmd_vel) "
                                       "counts as at rest")
    standstill_yaw_rate: float = positive(0.05, unit="rad/s", doc="|omega| below this (with a zero "
                                          "cmd_vel) counts as at rest")
    gains_file: str = spec(DEFAULT_GAINS_FILE, doc="gains YAML (ROS parameter format, "
                           "config/gains/*.yaml) loaded at start, when set (a file that cannot be "
                           "read, or holds invalid gains, refuses the set and keeps the gains) and "
                           "by ~/reload_gains; relative: against the package share; the file wins "
                           "over linear.*/angular.* given at start; '' = use those parameters")


class ControllerNode(CrawlerNode):
    NAME = "controller_node"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", ControllerNodeParams, ()), ("", ControllerConfig, ("dt",)),
                        ("linear", ChannelGains, ()), ("angular", ChannelGains, ()))

    def __init__(self, **kwargs):
        super().__init__(self.NAME, **kwargs)
        self.p: ControllerNodeParams = self.declare_group(ControllerNodeParams, key="node",
                                                          read_only=("rate_hz",))
        self.config: ControllerConfig = self.declare_group(
            ControllerConfig, key="config", base=ControllerConfig(dt=1.0 / self.p.rate_hz),
            exclude=("dt",), read_only=True)  # mode, limits, ESO order: fixed while running
        linear = self.declare_group(ChannelGains, "linear")
        angular = self.declare_group(ChannelGains, "angular")
        self.parameter_gate.add_check(self._check_timeouts)
        self._check_timeouts({"node": self.p})
        self._file_gains: tuple[str, ChannelGains, ChannelGains] | None = None
        if self.p.gains_file:  # the file wins over linear.* / angular.* given as parameters
            linear, angular = self._read_gains_file(self.p.gains_file)
            self._file_gains = (self.p.gains_file, linear, angular)
            self._warn_replaced_gains(linear, angular)
            result = self.set_parameters_atomically(self._gain_parameters(linear, angular))
            if not result.successful:
                raise P.ParameterError(result.reason)
            self.parameter_gate.take_pending()
        self.parameter_gate.add_check(self._check_gains_file)
        self.get_logger().info(self._gains_source())
        self.controller = VelocityController(linear, angular, self.config)

        self.odom_watch = self.watchdog(self.p.odom_timeout)
        self.cmd_watch = self.watchdog(self.p.cmd_timeout)
        self._v = self._omega = self._v_d = self._omega_d = 0.0
        self._stopped_for: str | None = "starting"
        self._standstill = False      # zero command held at rest (standstill 'zero')
        self._u = (0.0, 0.0)
        self._steps = 0
        self._last_step_ns = None     # when the last step was due: its tick, or its odom's stamp
        self._last_step_clock = None  # the node clock when the last step was taken
        self.late_steps = self.missed_steps = self.stale_stops = self.coalesced_odom = 0
        self.longest_step_gap = 0.0   # s on the node clock, since start
        self._missed_at = None        # node clock of the last late step (diagnostics)

        self.track_pub = self.create_publisher(Float64MultiArray, I.TRACK_CMD, COMMAND_QOS)
        self.disturbance_pub = self.create_publisher(Float64MultiArray, I.DISTURBANCE,
                                                     MONITOR_QOS)
        self.create_subscription(Odometry, I.ODOM, self._on_odom, ODOM_SUB_QOS)
        self.create_subscription(TwistStamped, I.CMD_VEL, self._on_cmd, COMMAND_QOS)
        self.create_service(Trigger, "~/reload_gains", self._on_reload_gains)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.diagnostics.values_fn = self._diagnostic_values
        self._period_ns = round(1e9 / self.p.rate_hz)
        self.timer = self.create_timer(1.0 / self.p.rate_hz, self._on_tick)
        self.check_unknown_parameters()
        self.get_logger().info(
            f"SM-ADRC at {self.p.rate_hz:g} Hz, {self.config.output_mode} mode, "
            f"limit ±{self.config.limit:g}, eso_order {self.config.eso_order}")

    # -- inputs
    def _on_odom(self, msg: Odometry) -> None:
        v, omega = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        if not finite(v, omega):
            self.rejects.reject("odom", f"non-finite twist v={v}, omega={omega}")
            return
        self._v, self._omega = v, omega
        self.odom_watch.feed()
        if self.p.sync_to_odom and self._last_step_ns is not None:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            now = self.get_clock().now().nanoseconds
            if self._odom_is_due(stamp, now):
                if stamp < now - self._period_ns:
                    self.coalesced_odom += 1    # queued behind a stall: no burst of steps
                    return
                self._last_step_ns = stamp
                self._step()

    def _odom_is_due(self, stamp: int, now: int) -> bool:
        """This odom is the measurement of the next step: stamped at least half a period after
        the last step was due, and not implausibly far ahead of the node's clock. The stamp, not
        the clock: in a lock-step simulation the odom of step k comes before the /clock that
        fires tick k. A stamp from a skewed clock (past, or over 2 periods ahead) never
        triggers: the timer alone paces the steps then."""
        half = self._period_ns // 2
        return stamp - self._last_step_ns >= half and stamp <= now + 4 * half

    def _on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self._last_step_ns is not None and now - self._last_step_ns < self._period_ns // 2:
            return                   # this period's step was taken when its odom came
        self._last_step_ns = now
        self._step()

    def _on_cmd(self, msg: TwistStamped) -> None:
        v_d, omega_d = msg.twist.linear.x, msg.twist.angular.z
        if not finite(v_d, omega_d):
            self.rejects.reject("cmd_vel", f"non-finite v_d={v_d}, omega_d={omega_d}")
            return
        self._v_d, self._omega_d = v_d, omega_d
        self.cmd_watch.feed()

    # -- one control period
    def _account_timing(self) -> bool:
        """Count a late step and the periods it skipped; True while a deadline was missed in
        the last second."""
        now = self.get_clock().now().nanoseconds
        last, self._last_step_clock = self._last_step_clock, now
        if last is not None and now > last:
            gap = now - last
            self.longest_step_gap = max(self.longest_step_gap, gap * 1e-9)
            if 2 * gap > 3 * self._period_ns:
                self.late_steps += 1
                self.missed_steps += max(1, round(gap / self._period_ns) - 1)
                self._missed_at = now
        return self._missed_at is not None and 0 <= now - self._missed_at < 1_000_000_000

    def _step(self) -> None:
        self._apply_parameters()   # between two steps: never mid-step
        late = self._account_timing()
        reason = self._stale_reason()
        if reason:
            if self._stopped_for != reason:
                if self._stopped_for is None:
                    self.stale_stops += 1
                    self.get_logger().warning(f"{reason}: zero command, controller reset")
                self.controller.reset()
                self._stopped_for = reason
            self._publish(0.0, 0.0)
            self.diagnostics.update(Diagnostics.WARN, reason)
            return
        if self._stopped_for is not None:
            self.get_logger().info(f"odom and cmd_vel fresh after '{self._stopped_for}': running")
            self._stopped_for = None
            self._standstill = False
        if self._at_standstill():
            self._publish(0.0, 0.0)
            self.diagnostics.update(Diagnostics.OK, "standstill")
            return
        u_l, u_r = self.controller.step(self._v, self._omega, self._v_d, self._omega_d)
        self._publish(u_l, u_r)
        self._steps += 1
        z3_v, z3_w = self.controller.disturbance
        self.disturbance_pub.publish(labelled_array(DISTURBANCE_LABELS, (z3_v, z3_w)))
        if late:
            self.diagnostics.update(Diagnostics.WARN, "running, deadline missed")
        else:
            self.diagnostics.update(Diagnostics.OK, "running")

    def _at_standstill(self) -> bool:
        """True while the zero command of standstill 'zero' holds: entered when cmd_vel is zero
        and the robot at rest (the controller reset then, once), left at the first non-zero
        cmd_vel (the observer restarts at the measurement). Odom noise at rest cannot toggle it."""
        zero_cmd = self._v_d == 0.0 and self._omega_d == 0.0
        if self._standstill:
            if zero_cmd and self.p.standstill == "zero":
                return True
            self._standstill = False
            why = "standstill is 'hold'" if zero_cmd else "cmd_vel non-zero"
            self.get_logger().info(f"{why}: leaving standstill, running")
            return False
        if (zero_cmd and self.p.standstill == "zero" and abs(self._v) < self.p.standstill_speed
                and abs(self._omega) < self.p.standstill_yaw_rate):
            self.controller.reset()
            self._standstill = True
            self.get_logger().info("zero cmd_vel at rest: zero track_cmd, controller reset "
                                   "(standstill 'zero')")
            return True
        return False

    def _stale_reason(self) -> str | None:
        odom, cmd = self.odom_watch.stale(), self.cmd_watch.stale()
        if odom and cmd:
            return "no odom and no cmd_vel"
        if odom:
            return "odom stale"
        if cmd:
            return "cmd_vel stale"
        return None

    def _publish(self, u_l: float, u_r: float) -> None:
        self._u = (u_l, u_r)
        self.track_pub.publish(labelled_array(TRACK_LABELS, self._u))

    def _apply_parameters(self) -> None:
        changes = self.parameter_gate.take_pending()
        if changes is None:
            return
        if "node" in changes.groups:
            new = changes.groups["node"]
            if new.gains_file and new.gains_file != self.p.gains_file:
                more = self._take_file_gains(new.gains_file)
                if more is not None:
                    changes = Changes({**changes.groups, **more.groups}, changes.diffs + more.diffs)
        if "linear" in changes.groups or "angular" in changes.groups:
            self.controller.set_gains(linear=changes.groups.get("linear"),
                                      angular=changes.groups.get("angular"))  # bumpless
        if "node" in changes.groups:
            gains_file_changed = changes.groups["node"].gains_file != self.p.gains_file
            self.p = changes.groups["node"]
            if gains_file_changed:
                self.get_logger().info(self._gains_source())
            self.odom_watch.timeout, self.cmd_watch.timeout = self.p.odom_timeout, self.p.cmd_timeout
        self.get_logger().info(f"parameters applied: {changes.describe()}")

    def _check_timeouts(self, groups) -> None:
        p = groups["node"]
        period = 1.0 / p.rate_hz
        for name in ("odom_timeout", "cmd_timeout"):
            if getattr(p, name) < period:
                raise P.ParameterError(f"{self.NAME}: '{name}' ({getattr(p, name)} s) is shorter than "
                                       f"one control period ({period:g} s)")

    # -- gains files and services
    def _read_gains_file(self, value: str) -> tuple[ChannelGains, ChannelGains]:
        if not value:
            raise P.ParameterError("parameter 'gains_file' is empty: no file to read")
        try:
            path = resources.resolve_parameter_file(value)
        except OSError as exc:
            raise P.ParameterError(f"cannot resolve gains_file '{value}': {exc}") from exc
        return load_gains_file(path, self.get_fully_qualified_name())

    def _gains_source(self) -> str:
        if not self.p.gains_file:
            return "gains from the linear.* / angular.* parameters (gains_file '')"
        return (f"gains from {resources.resolve_parameter_file(self.p.gains_file)} "
                f"(gains_file '{self.p.gains_file}')")

    def _check_gains_file(self, groups) -> None:
        """Validate step of a gains_file change: the file must read and hold valid gains (the
        set is refused otherwise); they are kept for the apply step (no file I/O there)."""
        value = groups["node"].gains_file
        if value and (self._file_gains is None or self._file_gains[0] != value):
            self._file_gains = (value, *self._read_gains_file(value))

    def _take_file_gains(self, value: str) -> Changes | None:
        """Apply step of a gains_file change: its gains become the linear.* / angular.*
        parameters (so they show what is in use) and are taken at once."""
        assert self._file_gains is not None and self._file_gains[0] == value
        result = self.set_parameters_atomically(self._gain_parameters(*self._file_gains[1:]))
        if not result.successful:   # validated with the file; cannot happen, never half-apply
            self.get_logger().error(f"gains of gains_file '{value}' refused: {result.reason}")
            return None
        return self.parameter_gate.take_pending()

    def _warn_replaced_gains(self, linear: ChannelGains, angular: ChannelGains) -> None:
        given = self.parameter_gate.started_with
        replaced = [f"{p.name} {given[p.name]:g} -> {p.value:g}"
                    for p in self._gain_parameters(linear, angular)
                    if p.name in given and float(given[p.name]) != p.value]
        if replaced:
            self.get_logger().warning(
                f"gains_file '{self.p.gains_file}' wins over the gains given as parameters: "
                f"{', '.join(replaced)} (gains_file:='' to use the given ones)")

    @staticmethod
    def _gain_parameters(linear: ChannelGains, angular: ChannelGains) -> list[Parameter]:
        return [Parameter(f"{ch}.{n}", Parameter.Type.DOUBLE, float(getattr(g, n)))
                for ch, g in zip(CHANNELS, (linear, angular)) for n in GAIN_NAMES]

    def _on_reload_gains(self, request, response):
        value = self.get_parameter("gains_file").value
        try:
            linear, angular = self._read_gains_file(value)
        except P.ParameterError as exc:
            response.success, response.message = False, f"refused, gains unchanged: {exc}"
            self.get_logger().warning(f"reload_gains {response.message}")
            return response
        wanted = self._gain_parameters(linear, angular)
        changed = [p for p in wanted if self.get_parameter(p.name).value != p.value]
        if not changed:
            response.success, response.message = True, f"no change: '{value}' holds the gains in use"
            return response
        diff = ", ".join(f"{p.name}: {self.get_parameter(p.name).value:g} -> {p.value:g}" for p in changed)
        result = self.set_parameters_atomically(changed)
        if not result.successful:
            response.success, response.message = False, f"refused, gains unchanged: {result.reason}"
        else:
            response.success = True
            response.message = f"from '{value}', applied at the next control step: {diff}"
        self.get_logger().info(f"reload_gains {response.message}")
        return response

    def _on_reset(self, request, response):
        self.controller.reset()
        response.success, response.message = True, "observers and sliding integrals zeroed"
        self.get_logger().info("reset: " + response.message)
        return response

    def _diagnostic_values(self):
        z3_v, z3_w = self.controller.disturbance
        return {"odom_age": self.odom_watch.age(), "cmd_age": self.cmd_watch.age(),
                "u_left": self._u[0], "u_right": self._u[1], "z3_linear": z3_v, "z3_angular": z3_w,
                "saturated": bool(self.controller.last_step_saturated), "steps": self._steps,
                "late_steps": self.late_steps, "missed_steps": self.missed_steps,
                "longest_step_gap": self.longest_step_gap, "stale_stops": self.stale_stops,
                "coalesced_odom": self.coalesced_odom,
                "ignored_odom": self.rejects.counts.get("odom", 0),
                "ignored_cmd_vel": self.rejects.counts.get("cmd_vel", 0),
                "output_mode": self.config.output_mode, "gains_file": self.p.gains_file,
                "standstill": self.p.standstill}

    def on_shutdown(self) -> None:
        self._publish(0.0, 0.0)   # the last word on the tracks is zero
        wait_acked(self.track_pub)
        self.get_logger().info("final zero track_cmd sent")


def main(args=None) -> int:
    return node_main(ControllerNode, sys.argv if args is None else args)


if __name__ == "__main__":
    sys.exit(main())
