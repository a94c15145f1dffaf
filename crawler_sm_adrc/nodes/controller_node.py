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

Timing (core/control_clock.py): one step per period of the timer's grid, whatever the odometry
does. With ``sync_to_odom`` an odom stamped for the coming tick (in the second half of the
period before it) takes that period's step at once and the tick passes; it never adds a step.
A period that got no step (a busy CPU, a stalled executor) is missed: counted
(``missed_steps``; ``late_steps`` the steps after one), and the next step integrates the time
that passed on the grid, at most ``max_step_periods`` periods. Diagnostics say "deadline
missed" (WARN) for a second after a missed period, and only then; ``controller/timing``
carries the share of periods missed over ``timing_window`` (guidance slows down on it,
core/degradation.py). Odom that queued up behind a stall takes no step (``coalesced_odom``).
``stale_stops`` counts the watchdog stops.
"""

from __future__ import annotations

import dataclasses
import sys

from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core import resources
from crawler_sm_adrc.core.control_clock import ControlClock, ControlStep
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc.core.standstill import standstill
from crawler_sm_adrc.core.smadrc import GAIN_NAMES, ChannelGains, ControllerConfig, VelocityController
from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE, load_gains_file
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.interfaces import CHANNELS, DISTURBANCE_LABELS, TIMING_LABELS, TRACK_LABELS
from crawler_sm_adrc.nodes.base import (CrawlerNode, LabelledArray, StampedTrackCmd, node_main,
                                        wait_acked)
from crawler_sm_adrc.nodes.parameters import Changes
from crawler_sm_adrc.nodes.diagnostics import Diagnostics, finite
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, MONITOR_QOS, ODOM_SUB_QOS


@dataclasses.dataclass(frozen=True)
class ControllerNodeParams:
    """The node's own parameters (the controller's are ControllerConfig and ChannelGains)."""

    rate_hz: float = positive(100.0, unit="Hz", hi=1000.0,
                              doc="control rate; the observer's step is 1/rate_hz, longer after "
                              "a missed period (max_step_periods) (read-only)")
    odom_timeout: float = positive(0.2, unit="s", doc="odom older than this stops the robot: "
                                   "2-4 missed poses of a 10-20 Hz localisation")
    cmd_timeout: float = positive(0.5, unit="s", doc="cmd_vel older than this stops the robot "
                                  "(as twist_mux: 10 missed Nav2 commands at 20 Hz)")
    sync_to_odom: bool = spec(True, doc="take the control step as soon as an odom message arrives "
                              "within the last half of a period instead of at the timer's tick (that "
                              "tick then passes): the odom->track_cmd latency is the step's compute "
                              "time, not up to a period; false: every step at the timer")
    max_step_periods: int = spec(5, lo=1, hi=20, unit="periods", doc="a step after missed "
                                 "periods integrates the time that passed, at most this many "
                                 "periods (read-only)")
    timing_window: float = spec(1.0, unit="s", lo=0.05, hi=60.0, doc="window of the missed share "
                                "on controller/timing (read-only)")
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
                           "over linear.*/angular.* given at start; '' = use those parameters (a "
                           "gain set to another value than the file's sets it to '')")


class ControllerNode(CrawlerNode):
    NAME = "controller_node"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", ControllerNodeParams, ()), ("", ControllerConfig, ("dt",)),
                        ("linear", ChannelGains, ()), ("angular", ChannelGains, ()))

    def __init__(self, **kwargs):
        super().__init__(self.NAME, **kwargs)
        self.p: ControllerNodeParams = self.declare_group(
            ControllerNodeParams, key="node",
            read_only=("rate_hz", "max_step_periods", "timing_window"))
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
                raise param_specs.ParameterError(result.reason)
            self.parameter_gate.take_pending()
        self.parameter_gate.add_check(self._check_gains_file)
        self.add_pre_set_parameters_callback(self._gains_set_directly)
        self.get_logger().info(self._gains_source())
        self.controller = VelocityController(linear, angular, self.config)

        self.odom_watch = self.watchdog(self.p.odom_timeout)
        self.cmd_watch = self.watchdog(self.p.cmd_timeout)
        self._v = self._omega = self._v_d = self._omega_d = 0.0
        self._stopped_for: str | None = "starting"
        self._standstill = False      # zero command held at rest (standstill 'zero')
        self._u = (0.0, 0.0)
        self._steps = 0
        self._period_ns = round(1e9 / self.p.rate_hz)
        self.control_clock = ControlClock(    # a gap over 1 s is a clock jump
            self._period_ns, max_step_periods=self.p.max_step_periods,
            window=max(1, round(self.p.timing_window * self.p.rate_hz)),
            jump_periods=max(self.p.max_step_periods, round(self.p.rate_hz)))
        self._last_step_clock = None  # the node clock when the last step was taken
        self.stale_stops = 0
        self.longest_step_gap = 0.0   # s on the node clock, since start
        self._missed_at = None        # node clock of the last missed period (diagnostics)

        self.track_pub = self.create_publisher(Float64MultiArray, I.TRACK_CMD, COMMAND_QOS)
        self.track_stamped_pub = self.create_publisher(Vector3Stamped, I.TRACK_CMD_STAMPED,
                                                       COMMAND_QOS)
        self.disturbance_pub = self.create_publisher(Float64MultiArray, I.DISTURBANCE,
                                                     MONITOR_QOS)
        self.timing_pub = self.create_publisher(Float64MultiArray, I.TIMING, MONITOR_QOS)
        # one message per topic, refilled each period (no message built per step)
        self._track_msg, self._stamped_msg = LabelledArray(TRACK_LABELS), StampedTrackCmd()
        self._disturbance_msg = LabelledArray(DISTURBANCE_LABELS)
        self._timing_msg = LabelledArray(TIMING_LABELS)
        self.create_subscription(Odometry, I.ODOM, self._on_odom, ODOM_SUB_QOS)
        self.create_subscription(TwistStamped, I.CMD_VEL, self._on_cmd, COMMAND_QOS)
        self.create_service(Trigger, "~/reload_gains", self._on_reload_gains)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.diagnostics.values_fn = self._diagnostic_values
        self._node_clock = self.get_clock()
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
        now_ns = self._node_clock.now().nanoseconds   # the one clock read of this callback
        self.odom_watch.feed(now_ns)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.p.sync_to_odom and stamp:     # unstamped: the tick takes the step
            next_tick = now_ns + self.timer.time_until_next_call()
            step = self.control_clock.on_odom(stamp, next_tick, now_ns)
            if step is not None:
                self._step(step, now_ns)

    def _on_tick(self) -> None:
        now = self._node_clock.now().nanoseconds
        # the grid point of this tick: rcl's next call is one period on (it skips missed ones)
        step = self.control_clock.on_tick(
            now + self.timer.time_until_next_call() - self._period_ns, now)
        if step is not None:
            self._step(step, now)

    def _on_cmd(self, msg: TwistStamped) -> None:
        v_d, omega_d = msg.twist.linear.x, msg.twist.angular.z
        if not finite(v_d, omega_d):
            self.rejects.reject("cmd_vel", f"non-finite v_d={v_d}, omega_d={omega_d}")
            return
        self._v_d, self._omega_d = v_d, omega_d
        self.cmd_watch.feed()

    # -- one control period
    late_steps = property(lambda self: self.control_clock.late_steps,
                          doc="steps taken after a period that got none")
    missed_steps = property(lambda self: self.control_clock.missed_periods,
                            doc="periods without a step")
    control_steps = property(lambda self: self._steps,
                             doc="steps that ran the controller (not a stale or standstill zero)")
    coalesced_odom = property(lambda self: self.control_clock.queued_odom,
                              doc="odom that queued up behind a stall (no step of its own)")

    def _account_timing(self, step: ControlStep, now: int) -> bool:
        """The gap on the node clock, the timing report; True while a period was missed in the
        last second."""
        last, self._last_step_clock = self._last_step_clock, now
        if last is not None and now > last:
            self.longest_step_gap = max(self.longest_step_gap, (now - last) * 1e-9)
        if step.missed:
            self._missed_at = now
        clock = self.control_clock
        if clock.steps % 10 == 1:        # 10 reports a second at 100 Hz
            self.timing_pub.publish(self._timing_msg((clock.rate_share, clock.missed_share)))
        return self._missed_at is not None and 0 <= now - self._missed_at < 1_000_000_000

    def _step(self, step: ControlStep, now: int) -> None:
        self._apply_parameters()   # between two steps: never mid-step
        late = self._account_timing(step, now)
        reason = self._stale_reason(now)
        if reason:
            if self._stopped_for != reason:
                if self._stopped_for is None:
                    self.stale_stops += 1
                    self.get_logger().warning(f"{reason}: zero command, controller reset")
                self.controller.reset()
                self._stopped_for = reason
            self._publish(0.0, 0.0, now)
            self.diagnostics.update(Diagnostics.WARN, reason)
            return
        if self._stopped_for is not None:
            self.get_logger().info(f"odom and cmd_vel fresh after '{self._stopped_for}': running")
            self._stopped_for = None
            self._standstill = False
        if self._at_standstill():
            self._publish(0.0, 0.0, now)
            self.diagnostics.update(Diagnostics.OK, "standstill")
            return
        u_l, u_r = self.controller.step(self._v, self._omega, self._v_d, self._omega_d, step.dt)
        self._publish(u_l, u_r, now)
        self._steps += 1
        self.disturbance_pub.publish(self._disturbance_msg(self.controller.disturbance))
        if late:
            self.diagnostics.update(Diagnostics.WARN, "running, deadline missed")
        else:
            self.diagnostics.update(Diagnostics.OK, "running")

    def _at_standstill(self) -> bool:
        """True while the zero command of standstill 'zero' holds (core/standstill.py); on
        entry the controller resets, once."""
        r = standstill(self._standstill, self._v, self._omega, self._v_d, self._omega_d,
                       self.p.standstill, self.p.standstill_speed, self.p.standstill_yaw_rate)
        self._standstill = r.held
        if r.change == "entered":
            self.controller.reset()
            self.get_logger().info("zero cmd_vel at rest: zero track_cmd, controller reset "
                                   "(standstill 'zero')")
        elif r.change is not None:
            self.get_logger().info(f"{r.change}: leaving standstill, running")
        return r.held

    def _stale_reason(self, now: int | None = None) -> str | None:
        odom, cmd = self.odom_watch.stale(now), self.cmd_watch.stale(now)
        if odom and cmd:
            return "no odom and no cmd_vel"
        if odom:
            return "odom stale"
        if cmd:
            return "cmd_vel stale"
        return None

    def _publish(self, u_l: float, u_r: float, now: int | None = None) -> None:
        """track_cmd and track_cmd_stamped, stamped ``now`` (ns on the node clock: the step's
        time, read once at its start; None: read it here)."""
        self._u = (u_l, u_r)
        if now is None:
            now = self._node_clock.now().nanoseconds
        self.track_pub.publish(self._track_msg(self._u))
        self.track_stamped_pub.publish(self._stamped_msg(now, *self._u))

    def republish_held_command(self) -> None:
        """track_cmd again with the last command sent: what a motor board does when no new
        command comes (it holds the last one), for a period this node skipped."""
        self.track_pub.publish(self._track_msg(self._u))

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
                raise param_specs.ParameterError(f"{self.NAME}: '{name}' ({getattr(p, name)} s) is shorter than "
                                                 f"one control period ({period:g} s)")

    # -- gains files and services
    def _read_gains_file(self, value: str) -> tuple[ChannelGains, ChannelGains]:
        if not value:
            raise param_specs.ParameterError("parameter 'gains_file' is empty: no file to read")
        try:
            path = resources.resolve_parameter_file(value)
        except OSError as exc:
            raise param_specs.ParameterError(f"cannot resolve gains_file '{value}': {exc}") from exc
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

    def _gains_set_directly(self, parameters: list[Parameter]) -> list[Parameter]:
        """Pre-set step: a gain set to another value than gains_file's (``ros2 param set``, a
        ``ros2 param load`` of another gains file) also sets gains_file to '', so the parameters
        say which gains run: ``~/reload_gains`` then cannot go back to the file, and a ``ros2
        param dump`` restarts the node on the gains it ran."""
        if any(p.name == "gains_file" for p in parameters):
            return parameters                 # the set names the file itself: the file wins
        current = self.get_parameter("gains_file").value
        gains = [p for p in parameters if p.name.split(".", 1)[0] in CHANNELS]
        if not current or not gains:
            return parameters
        if self._file_gains is None or self._file_gains[0] != current:
            try:
                self._file_gains = (current, *self._read_gains_file(current))
            except param_specs.ParameterError:          # unreadable now: it is not what runs either
                return [*parameters, Parameter("gains_file", Parameter.Type.STRING, "")]
        in_file = {p.name: p.value for p in self._gain_parameters(*self._file_gains[1:])}
        if all(p.name not in in_file or p.value == in_file[p.name] for p in gains):
            return parameters
        return [*parameters, Parameter("gains_file", Parameter.Type.STRING, "")]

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

    @classmethod
    def startup_values(cls) -> dict[str, tuple[float, str]]:
        """{gain name: (value, source)}: the gains the node starts with when none is given (its
        default gains_file's), for ``--help``; {} when that file cannot be read."""
        try:
            linear, angular = load_gains_file(resources.resolve_parameter_file(DEFAULT_GAINS_FILE))
        except (param_specs.ParameterError, OSError):
            return {}
        return {p.name: (p.value, f"gains_file '{DEFAULT_GAINS_FILE}'")
                for p in cls._gain_parameters(linear, angular)}

    @staticmethod
    def _gain_parameters(linear: ChannelGains, angular: ChannelGains) -> list[Parameter]:
        return [Parameter(f"{ch}.{n}", Parameter.Type.DOUBLE, float(getattr(g, n)))
                for ch, g in zip(CHANNELS, (linear, angular)) for n in GAIN_NAMES]

    def _on_reload_gains(self, request, response):
        value = self.get_parameter("gains_file").value
        try:
            if not value:
                raise param_specs.ParameterError("gains_file is '': the gains that run are the linear.* / "
                                                 "angular.* parameters; set gains_file to load a file")
            linear, angular = self._read_gains_file(value)
            self._file_gains = (value, linear, angular)     # what the file holds now
        except param_specs.ParameterError as exc:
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
                "missed_share": self.control_clock.missed_share,
                "clock_jumps": self.control_clock.clock_jumps,
                "odom_steps": self.control_clock.odom_steps,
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
