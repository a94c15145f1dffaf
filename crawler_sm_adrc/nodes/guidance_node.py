"""guidance_node: vector-field guidance (core/guidance.py) as a ROS 2 node.

path (latched) + odom -> cmd_vel (v_d, omega_d) and guidance/tracking_error at ``rate_hz``.
Guidance runs on the pose of the localisation filter (core/localisation.py): each odom message
goes in with its stamp, and each period takes the pose predicted for that time (between fixes,
from the odom twist; a late fix compensated). No fix for ``localisation.fix_timeout``: zero
cmd_vel and WARN, like stale odom.
A new path replaces the old one and guidance restarts at its beginning; a path that cannot be
followed (empty, one point, non-finite, or in another frame than ``path_frame``) is refused with
a logged reason and the current path is kept. At the path's end the node commands zero and says
"goal reached" in its diagnostics. Stale odom (``odom_timeout``) -> zero cmd_vel and WARN; the
reference point waits meanwhile (the robot was stopped, its reference should not run away).

Without a path the node commands zero and says so: a WARN at the first step, then every
``_WAITING_LOG`` s, until a path arrives (logged with its source). A ``path_file`` is published
on ``path`` (latched), so a bag or rviz started later has the reference the robot follows; the
node does not take that publication of its own for a new path.

A controller that misses its periods (``controller/timing``, core/degradation.py) slows the
robot: v0 scaled by the controller's achieved share of periods above ``degradation.slow_share``
missed, zero cmd_vel above ``degradation.stop_share`` (the reference point waits), back with
hysteresis; diagnostics say so (WARN "slow: controller missing periods", "stopped: controller
missing periods"). No or stale timing (another velocity controller, Nav2's) never slows it.
"""

from __future__ import annotations

import dataclasses
import math
import sys

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc.core import degradation as D
from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core import resources
from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.core.localisation import Localiser, LocalisationParams
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc.core.paths import Path, PathParams, load_waypoints
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.interfaces import TIMING_LABELS, TRACKING_ERROR_LABELS as ERROR_LABELS
from crawler_sm_adrc.nodes.base import CrawlerNode, LabelledArray, node_main, wait_acked
from crawler_sm_adrc.nodes.diagnostics import Diagnostics, finite
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, MONITOR_QOS, ODOM_SUB_QOS, PATH_QOS

#: s between two "waiting for a path" lines (the first at the first step without one)
_WAITING_LOG = 10.0


@dataclasses.dataclass(frozen=True)
class GuidanceNodeParams:
    """The node's own parameters (the guidance law's are GuidanceParams)."""

    rate_hz: float = positive(50.0, unit="Hz", hi=1000.0, doc="rate of cmd_vel and tracking_error "
                              "(read-only)")
    odom_timeout: float = positive(0.2, unit="s", doc="odom older than this -> zero cmd_vel, WARN")
    path_file: str = spec("", doc="CSV (x, y) or YAML waypoints loaded at start, in path_frame; "
                          "relative: against the package share; '' = wait for 'path' (read-only)")
    path_frame: str = spec(I.ODOM_FRAME, doc="frame of paths and odometry poses; a path or odom in another "
                           "frame is refused (no tf2 here) (read-only)")


class GuidanceNode(CrawlerNode):
    NAME = "guidance_node"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", GuidanceNodeParams, ()), ("path", PathParams, ()),
                        ("", GuidanceParams, ()), ("localisation", LocalisationParams, ()),
                        ("degradation", D.DegradationParams, ()))

    def __init__(self, **kwargs):
        super().__init__(self.NAME, **kwargs)
        self.p: GuidanceNodeParams = self.declare_group(
            GuidanceNodeParams, key="node", read_only=("rate_hz", "path_file", "path_frame"))
        self.path_params: PathParams = self.declare_group(PathParams, "path")
        params: GuidanceParams = self.declare_group(GuidanceParams, key="guidance")
        self.localiser = Localiser(self.declare_group(LocalisationParams, "localisation"))
        self.degradation = D.Degradation(self.declare_group(D.DegradationParams, "degradation"))
        self._speed_scale = 1.0        # the factor on v0 in use (degradation)
        self.parameter_gate.add_check(self._check_timeout)
        self._check_timeout({"node": self.p})
        self.guidance: Guidance | None = None
        self._params = params
        self.period = 1.0 / self.p.rate_hz
        self.odom_watch = self.watchdog(self.p.odom_timeout)
        self._v = 0.0                  # forward speed of the last good odom
        self._child_frame = ""
        self._last_step = None         # node-clock time [ns] of the last guidance step
        self._out = None
        self._state = "no path"
        self.last_refusal = ""
        self.paths_accepted = 0
        self._file_path_msg: PathMsg | None = None   # what this node published from path_file
        waypoints = None
        if self.p.path_file:
            path = resources.resolve_parameter_file(self.p.path_file)
            waypoints = load_waypoints(path)
            self._set_path(Path(waypoints, spacing=self.path_params.spacing,
                                smooth=self.path_params.smooth), f"file {path}")

        self.cmd_pub = self.create_publisher(TwistStamped, I.CMD_VEL, COMMAND_QOS)
        self.error_pub = self.create_publisher(Float64MultiArray, I.TRACKING_ERROR,
                                               MONITOR_QOS)
        # one message per topic, refilled each period (no message built per step)
        self._cmd_msg, self._error_msg = TwistStamped(), LabelledArray(ERROR_LABELS)
        if waypoints is not None:
            # Latched, as the subscription below: every bag and late rviz gets the reference.
            self.path_pub = self.create_publisher(PathMsg, I.PATH, PATH_QOS)
            self._file_path_msg = self._path_message(waypoints)
            self.path_pub.publish(self._file_path_msg)
        sub = self.create_subscription(PathMsg, I.PATH, self._on_path, PATH_QOS)
        self.path_topic = sub.topic_name    # resolved: the namespace and remaps a user gave
        self.create_subscription(Odometry, I.ODOM, self._on_odom, ODOM_SUB_QOS)
        self.create_subscription(Float64MultiArray, I.TIMING, self._on_timing, MONITOR_QOS)
        self.diagnostics.values_fn = self._diagnostic_values
        self._node_clock = self.get_clock()
        self.timer = self.create_timer(self.period, self._step)
        self.check_unknown_parameters()

    speed_scale = property(lambda self: self._speed_scale,
                           doc="the factor on v0 in use (1: none; degradation slows on missed periods)")
    path_file_message = property(lambda self: self._file_path_msg,
                                 doc="the path this node published from path_file (None: no file)")
    status = property(lambda self: self._state, doc="what guidance is doing, as its diagnostics say it")

    def _path_message(self, waypoints) -> PathMsg:
        """The waypoints as given (not resampled) in ``path_frame``, stamped now."""
        msg = PathMsg()
        msg.header.frame_id = self.p.path_frame
        msg.header.stamp = self.get_clock().now().to_msg()
        for x, y in waypoints:
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        return msg

    # -- inputs
    def _on_path(self, msg: PathMsg) -> None:
        if self._file_path_msg is not None and msg == self._file_path_msg:
            return          # our own path_file coming back: already followed, not a new path
        frame = msg.header.frame_id
        if frame and frame != self.p.path_frame:
            self._refuse(f"path in frame '{frame}' but path_frame is '{self.p.path_frame}': "
                         "transform it first (this node has no tf2)")
            return
        points = [(ps.pose.position.x, ps.pose.position.y) for ps in msg.poses]
        try:
            path = Path(points, spacing=self.path_params.spacing, smooth=self.path_params.smooth)
        except ValueError as exc:
            self._refuse(str(exc))
            return
        self._set_path(path, f"topic 'path' ({len(points)} poses)")

    def _refuse(self, reason: str) -> None:
        kept = "keeping the current path" if self.guidance is not None else "no path yet"
        self.last_refusal = reason
        self.rejects.reject("path", reason)
        self.get_logger().error(f"path refused: {reason}; {kept}")

    def _set_path(self, path: Path, source: str) -> None:
        if self.guidance is None:
            self.guidance = Guidance(path, self._params)
            self._speed_scale = 1.0
        else:
            self.guidance.set_path(path)   # restart at the new path's beginning
        self._last_step = None
        self._state = "tracking"
        self.paths_accepted += 1
        self.get_logger().info(f"new path from {source}: {path!r}")

    def _on_odom(self, msg: Odometry) -> None:
        frame = msg.header.frame_id
        if frame and frame != self.p.path_frame:
            self.rejects.reject("odom", f"pose in frame '{frame}', path_frame is '{self.p.path_frame}'")
            return
        x, y, theta, v, _ = I.odom_state(msg)
        q = msg.pose.pose.orientation
        if not finite(x, y, theta, v, (q.x, q.y, q.z, q.w)):  # theta: a huge q overflows to NaN
            self.rejects.reject("odom", f"non-finite pose or twist x={x}, y={y}, theta={theta}, v={v}")
            return
        norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
        if abs(norm - 1.0) > 0.1:  # all-zero (an unset orientation) or garbage: no heading at all
            self.rejects.reject("odom", f"orientation quaternion has norm {norm:.3g}, not 1")
            return
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        if t == 0.0:    # unstamped: it was taken when it arrived
            t = self.get_clock().now().nanoseconds * 1e-9
        self.localiser.odometry(t, x, y, theta, v, msg.twist.twist.angular.z)
        self._v = v
        self._child_frame = msg.child_frame_id
        self.odom_watch.feed()

    def _on_timing(self, msg: Float64MultiArray) -> None:
        try:
            rate_share, missed_share = I.unpack_array(msg, TIMING_LABELS)
            self.degradation.report(self.get_clock().now().nanoseconds * 1e-9, rate_share,
                                    missed_share)
        except ValueError as exc:
            self.rejects.reject("controller/timing", str(exc))

    def _degrade(self, t: float) -> str:
        """The degradation level at ``t``; v0 scaled as it says (a new scale only on change)."""
        level = self.degradation.level(t)
        scale = self.degradation.speed_scale(t)
        if scale != self._speed_scale and self.guidance is not None:
            if level != D.STOP:
                self.guidance.params = (self._params if scale == 1.0 else dataclasses.replace(
                    self._params, v0=self._params.v0 * scale))
            if (scale == 1.0) != (self._speed_scale == 1.0) or level == D.STOP:
                self.get_logger().warning(
                    f"controller timing: {self.degradation.missed_share:.0%} of its periods "
                    f"missed: {level}, v0 x {scale:.2f}")
            self._speed_scale = scale
        return level

    # -- one period
    def _step(self) -> None:
        self._apply_parameters()
        now = self._node_clock.now().nanoseconds    # the one clock read of a period
        if self.guidance is None:
            self._publish_zero(now)
            self.diagnostics.update(Diagnostics.WARN, "no path")
            self.get_logger().warning(
                f"no path: waiting for one on '{self.path_topic}' (nav_msgs/Path, latched) or "
                f"set 'path_file'; zero cmd_vel", throttle_duration_sec=_WAITING_LOG)
            return
        if self.odom_watch.stale(now):
            if self._state != "odom stale":
                self.get_logger().warning(f"odom stale ({self.odom_watch.age(now):.3g} s): "
                                          "zero cmd_vel")
            self._state = "odom stale"
            self._last_step = None     # the reference point waits while the robot is stopped
            self.localiser.reset()     # and the next fix starts the estimate afresh
            self._publish_zero(now)
            self.diagnostics.update(Diagnostics.WARN, "odom stale")
            return
        t = now * 1e-9
        x, y, theta = self.localiser.pose(t)
        if not finite(x, y, theta):   # odom flows, but no fix for fix_timeout
            if self._state != "no fix":
                self.get_logger().warning(f"no localisation fix for {self.localiser.fix_age(t):.3g} s "
                                          f"(fix_timeout {self.localiser.params.fix_timeout:g} s): "
                                          "zero cmd_vel")
            self._state = "no fix"
            self._last_step = None
            self._publish_zero(now)
            self.diagnostics.update(Diagnostics.WARN, "no fix")
            return
        level = self._degrade(t)
        if level == D.STOP:            # the controller misses too many periods: stand still
            self._state = "stopped: controller missing periods"
            self._last_step = None     # the reference point waits
            self._publish_zero(now)
            self.diagnostics.update(Diagnostics.WARN, self._state)
            return
        dt = self.period if self._last_step is None else (now - self._last_step) * 1e-9
        self._last_step = now
        self.guidance.position_noise = self.localiser.position_std
        out = self.guidance.step(x, y, theta, self._v, min(max(dt, 0.0), 2.0 * self.period))
        self._out = out
        self._publish_cmd(out.v_d, out.omega_d, now)
        self.error_pub.publish(self._error_msg(
            (out.lateral, out.longitudinal, out.heading, out.progress)))
        if out.done:
            if self._state != I.GOAL_REACHED:
                self.get_logger().info(f"goal reached at s = {out.progress:.3f} m of "
                                       f"{self.guidance.path.length:.3f} m: zero cmd_vel")
            self._state = I.GOAL_REACHED
            self.diagnostics.update(Diagnostics.OK, self._state)
        elif level == D.SLOW:
            self._state = "slow: controller missing periods"
            self.diagnostics.update(Diagnostics.WARN, self._state)
        else:
            self._state = "tracking"
            self.diagnostics.update(Diagnostics.OK, self._state)

    def _publish_cmd(self, v_d: float, omega_d: float, now: int | None = None) -> None:
        """cmd_vel stamped ``now`` (ns on the node clock: the period's time, read once at its
        start; None: read it here)."""
        msg = self._cmd_msg
        if now is None:
            now = self._node_clock.now().nanoseconds
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        if msg.header.frame_id != self._child_frame:
            msg.header.frame_id = self._child_frame
        msg.twist.linear.x, msg.twist.angular.z = float(v_d), float(omega_d)
        self.cmd_pub.publish(msg)

    def _publish_zero(self, now: int | None = None) -> None:
        self._publish_cmd(0.0, 0.0, now)

    def _apply_parameters(self) -> None:
        changes = self.parameter_gate.take_pending()
        if changes is None:
            return
        if "guidance" in changes.groups:
            self._params = changes.groups["guidance"]
            self._speed_scale = 1.0    # the degradation's scale goes on the new v0 next
            if self.guidance is not None:
                self.guidance.params = self._params
        if "degradation" in changes.groups:
            self.degradation.params = changes.groups["degradation"]
        if "localisation" in changes.groups:
            self.localiser.params = changes.groups["localisation"]
        if "path" in changes.groups:
            self.path_params = changes.groups["path"]   # for the next path
        if "node" in changes.groups:
            self.p = changes.groups["node"]
            self.odom_watch.timeout = self.p.odom_timeout
        self.get_logger().info(f"parameters applied: {changes.describe()}")

    def _check_timeout(self, groups) -> None:
        p = groups["node"]
        if p.odom_timeout < 1.0 / p.rate_hz:
            raise param_specs.ParameterError(f"{self.NAME}: 'odom_timeout' ({p.odom_timeout} s) is shorter "
                                             f"than one period ({1.0 / p.rate_hz:g} s)")

    def _diagnostic_values(self):
        values = {"odom_age": self.odom_watch.age(), "paths_accepted": self.paths_accepted,
                  "ignored_odom": self.rejects.counts.get("odom", 0),
                  "refused_paths": self.rejects.counts.get("path", 0),
                  "fixes": self.localiser.fixes, "refused_old_fixes": self.localiser.old_fixes,
                  "position_std": self.localiser.position_std,
                  "fix_noise_in_use": math.sqrt(self.localiser.fix_variances[0]),
                  "fix_heading_noise_in_use": math.sqrt(self.localiser.fix_variances[1]),
                  "controller_timing": self.degradation.level(self.get_clock().now().nanoseconds
                                                              * 1e-9),
                  "controller_missed_share": self.degradation.missed_share,
                  "speed_scale": self._speed_scale}
        if self.last_refusal:
            values["last_refusal"] = self.last_refusal
        if self.guidance is not None:
            values["path_length"] = self.guidance.path.length
        if self._out is not None:
            o = self._out
            values.update(lateral=o.lateral, longitudinal=o.longitudinal, heading=o.heading,
                          progress=o.progress, v_d=o.v_d, omega_d=o.omega_d)
        return values

    def on_shutdown(self) -> None:
        self._publish_zero()
        wait_acked(self.cmd_pub)


def main(args=None) -> int:
    return node_main(GuidanceNode, sys.argv if args is None else args)


if __name__ == "__main__":
    sys.exit(main())
