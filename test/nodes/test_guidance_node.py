"""guidance_node over real DDS: lock-step sim time with an ideal velocity loop, paths, safety."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path as FsPath

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from conftest import odometry, undocumented_parameters
from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.core.localisation import Localiser, LocalisationParams
from crawler_sm_adrc.core.paths import Path, load_waypoints
from crawler_sm_adrc.nodes.diagnostics import Diagnostics
from crawler_sm_adrc.nodes.qos import MONITOR_QOS, PATH_QOS, STATE_PUB_QOS
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode

ROOT = FsPath(__file__).resolve().parents[2]
DT = 0.02


class Unicycle:
    """An ideal velocity loop: the robot moves exactly at the commanded v_d, omega_d."""

    def __init__(self, x=0.0, y=0.0, yaw=0.0):
        self.x, self.y, self.yaw, self.v, self.omega = x, y, yaw, 0.0, 0.0

    def apply(self, v_d, omega_d, dt):
        self.v, self.omega = v_d, omega_d
        self.x += v_d * math.cos(self.yaw + 0.5 * omega_d * dt) * dt
        self.y += v_d * math.sin(self.yaw + 0.5 * omega_d * dt) * dt
        self.yaw = math.atan2(math.sin(self.yaw + omega_d * dt), math.cos(self.yaw + omega_d * dt))

    def odometry(self, **kw):
        return odometry(self.x, self.y, self.yaw, self.v, self.omega, **kw)


def path_msg(points, frame="odom"):
    msg = PathMsg()
    msg.header.frame_id = frame
    for x, y in points:
        ps = PoseStamped()
        ps.header.frame_id = frame
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


class Loop:
    def __init__(self, harness, clock, node, robot=None):
        self.h, self.clock, self.node = harness, clock, node
        self.robot = robot or Unicycle(0.0, 0.2)
        self.cmds = harness.collect(TwistStamped, "cmd_vel", MONITOR_QOS)
        self.errors = harness.collect(Float64MultiArray, "guidance/tracking_error", MONITOR_QOS)
        self.odom_pub = harness.node.create_publisher(Odometry, "odom", STATE_PUB_QOS)
        self.path_pub = harness.node.create_publisher(PathMsg, "path", PATH_QOS)
        self.inputs = []
        clock.wait_matched(node)
        assert harness.spin_until(lambda: self.odom_pub.get_subscription_count() > 0
                                  and harness.node.count_publishers("cmd_vel") > 0)
        harness.spin_for(0.05)

    def send_path(self, msg, accepted=True):
        node = self.node
        before = (node.paths_accepted, node.rejects.counts.get("path", 0))
        self.path_pub.publish(msg)
        assert self.h.spin_until(lambda: (node.paths_accepted, node.rejects.counts.get("path", 0))
                                 != before, 3.0)
        assert (node.paths_accepted > before[0]) == accepted

    def step(self, odom=True, odom_msg=None, pose=None):
        """One period: odom now (stamped with the sim time; its pose the robot's or ``pose``, its
        twist the robot's), then the clock moves on by DT."""
        if odom:
            r = self.robot
            x, y, yaw = pose if pose is not None else (r.x, r.y, r.yaw)
            msg = odom_msg or odometry(x, y, yaw, r.v, r.omega)
            if odom_msg is None:
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.clock.ns, 10**9)
            self.odom_pub.publish(msg)
            assert self.h.spin_until(lambda: self.node.odom_watch.age() == 0.0 or odom_msg is not None, 2.0)
            if odom_msg is None:
                self.inputs.append((self.clock.t, x, y, yaw, r.v, r.omega))
        n, m = len(self.cmds), len(self.errors)
        w = self.node.odom_watch
        tracking = self.node.guidance is not None and w.age() + DT <= w.timeout
        self.clock.advance(DT)
        assert self.h.spin_until(lambda: len(self.cmds) > n, 2.0), "no cmd_vel for this step"
        if tracking:  # the tracking error of this same step
            assert self.h.spin_until(lambda: len(self.errors) > m, 2.0)
        c = self.cmds[-1].twist
        self.robot.apply(c.linear.x, c.angular.z, DT)
        return c.linear.x, c.angular.z


def make(harness, **params):
    overrides = [Parameter("use_sim_time", value=True)]
    overrides += [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]
    return harness.add(GuidanceNode(context=harness.context, parameter_overrides=overrides))


STRAIGHT = [(0.0, 0.0), (2.0, 0.0)]


def test_follows_a_path_like_the_core_and_stops_at_its_end(harness, sim_clock):
    node = make(harness)
    diags = harness.collect(DiagnosticArray, "/diagnostics", 10)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    cmds = [loop.step() for _ in range(250)]
    assert node.guidance.done and cmds[-1] == (0.0, 0.0)
    assert abs(loop.robot.y) < 0.01 and loop.robot.x == pytest.approx(2.0, abs=0.06)
    assert [d.label for d in loop.errors[-1].layout.dim] == ["lateral", "longitudinal", "heading",
                                                             "progress"]
    assert harness.spin_until(lambda: any(s.message == "goal reached" and s.level == DiagnosticStatus.OK
                                          for a in diags for s in a.status), 3.0)
    # a thin wrapper: the core (localisation, then guidance) fed the same odometry gives the
    # same commands
    assert [c for pair in cmds for c in pair] == pytest.approx(core_commands(loop.inputs), abs=1e-12)


def test_held_late_noisy_fixes_are_filtered_as_the_core_does(harness, sim_clock):
    """odom as an RTK localiser gives it: a 2 cm fix at 10 Hz, 60 ms late, held in between."""
    latency = 0.06
    node = make(harness, localisation__fix_latency=latency)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    rng = np.random.default_rng(5)
    r = loop.robot
    taken, held, lateral, cmds = [], (r.x, r.y, r.yaw), [], []
    for k in range(250):
        t = sim_clock.t
        if k % 5 == 0:
            taken.append((t, (r.x + 0.02 * rng.standard_normal(), r.y + 0.02 * rng.standard_normal(),
                              r.yaw + 0.02 * rng.standard_normal())))
        while taken and taken[0][0] + latency <= t + 1e-9:
            held = taken.pop(0)[1]
        cmds.append(loop.step(pose=held))
        lateral.append(r.y)
    assert node.guidance.done and node.localiser.fixes == 1 + 50   # the pose at the start, 50 fixes
    got = np.array([w for _, w in cmds])
    filtered = core_commands(loop.inputs, LocalisationParams(fix_latency=latency))
    assert [c for pair in cmds for c in pair] == pytest.approx(filtered, abs=1e-12)
    assert np.mean(np.abs(lateral[100:])) < 0.01
    # the same odometry taken as it comes (lambda1 as set): a heading command jumps at each fix
    raw = core_commands(loop.inputs, LocalisationParams(mode="direct"), GuidanceParams(approach_noise=0.0))
    assert np.abs(np.diff(got)).sum() < 0.5 * np.abs(np.diff(raw[1::2])).sum()


def core_commands(inputs, localisation=LocalisationParams(), guidance=GuidanceParams()):
    """v_d, omega_d of the core fed odometry (stamp, x, y, yaw, v, omega) one period apart."""
    loc, core = Localiser(localisation), Guidance(Path(STRAIGHT), guidance)
    out = []
    for stamp, x, y, yaw, v, omega in inputs:
        loc.odometry(stamp, x, y, yaw, v, omega)
        pose = loc.pose(stamp + DT)
        core.position_noise = loc.position_std
        o = core.step(*pose, v, DT)
        out += [o.v_d, o.omega_d]
    return out


def test_a_new_path_replaces_the_old_one(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    for _ in range(50):
        loop.step()
    assert loop.errors[-1].data[3] > 0.3                     # progress along the first path
    loop.send_path(path_msg([(loop.robot.x, loop.robot.y), (loop.robot.x, 3.0)]))
    assert node.guidance.path.waypoints[-1].tolist() == [loop.robot.x, 3.0]
    loop.step()
    assert loop.errors[-1].data[3] < 0.05                    # restarted at the new path's start
    x0 = loop.robot.x
    for _ in range(100):
        loop.step()
    assert loop.robot.y > 0.5 and abs(loop.robot.x - x0) < 0.15 and node.paths_accepted == 2


@pytest.mark.parametrize("msg, reason", [
    (path_msg([]), "empty"),
    (path_msg([(0.0, 0.0), (math.nan, 1.0)]), "not finite"),
    (path_msg([(1.0, 1.0)]), "at least two distinct points"),
    (path_msg([(0.0, 0.0), (0.0, 0.0)]), "same point"),
    (path_msg(STRAIGHT, frame="map"), "frame 'map' but path_frame is 'odom'"),
    (path_msg([(-1e308, 0.0), (1e308, 0.0)]), "path length overflows"),   # finite, far apart
    (path_msg([(0.0, 0.0), (1e5, 0.0)]), "samples"),                      # 10^7 samples at 1 cm
])
def test_a_bad_path_is_refused_with_its_reason_and_the_old_one_kept(harness, sim_clock, msg, reason):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    old = node.guidance.path
    loop.send_path(msg, accepted=False)
    assert reason in node.last_refusal
    assert node.guidance.path is old and node.rejects.counts["path"] == 1
    assert loop.step() != (0.0, 0.0)                          # still following the old path


def test_a_bad_first_path_leaves_the_node_waiting(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg([]), accepted=False)
    assert loop.step() == (0.0, 0.0) and node.diagnostics.message == "no path"


def test_a_latched_path_reaches_a_node_started_later(harness, sim_clock):
    pub = harness.node.create_publisher(PathMsg, "path", PATH_QOS)
    pub.publish(path_msg(STRAIGHT))
    node = make(harness)
    assert harness.spin_until(lambda: node.guidance is not None, 5.0)
    assert node.guidance.path.length == pytest.approx(2.0)


def test_stale_odom_gives_zero_cmd_vel_and_warn(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    for _ in range(20):
        loop.step()
    s_ref = node.guidance.s_ref
    steps = [loop.step(odom=False) for _ in range(15)]
    zero_from = next(k for k, c in enumerate(steps) if c == (0.0, 0.0))
    assert (zero_from + 1) * DT <= 0.2 + DT + 1e-9 and zero_from >= 8
    assert node.diagnostics.level == Diagnostics.WARN and node.diagnostics.message == "odom stale"
    held = node.guidance.s_ref
    assert loop.step() != (0.0, 0.0)                          # odom back: tracking again
    assert node.guidance.s_ref == pytest.approx(held + 0.5 * DT)   # the reference waited
    assert held > s_ref


def test_bad_odometry_is_ignored_and_counted(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    loop.step()
    loop.odom_pub.publish(odometry(x=math.nan))
    loop.odom_pub.publish(odometry(frame="map"))
    assert harness.spin_until(lambda: node.rejects.counts.get("odom", 0) == 2, 2.0)
    assert loop.step() != (0.0, 0.0)


@pytest.mark.parametrize("q_xyzw", [(1e200, -1e200, 1e200, 1e200),   # finite; the yaw is inf - inf
                                    (0.0, 0.0, 0.0, 0.0),              # an unset orientation
                                    (0.0, 0.0, 3.0, 3.0)])             # not a unit quaternion
def test_an_odometry_without_a_heading_is_ignored_and_counted(harness, sim_clock, q_xyzw):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    bad = odometry()
    q = bad.pose.pose.orientation
    q.x, q.y, q.z, q.w = q_xyzw
    loop.odom_pub.publish(bad)
    assert harness.spin_until(lambda: node.rejects.counts.get("odom", 0) == 1, 2.0)
    n = len(loop.errors)
    assert loop.step(odom=False) == (0.0, 0.0)        # it did not count as a pose: no odom yet
    assert node.diagnostics.message == "odom stale" and len(loop.errors) == n
    assert loop.step() != (0.0, 0.0)                  # a good odom is taken
    assert all(math.isfinite(v) for v in loop.errors[-1].data)


def test_live_parameters_validated_and_applied(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))
    loop.step()

    def set_(*pairs):
        req = SetParameters.Request(parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in pairs])
        return harness.call(SetParameters, "/guidance_node/set_parameters", req).results

    r = set_(("v0", 0.3), ("lambda1", 0.0))
    assert not any(x.successful for x in r) and "'lambda1' must be > 0.0" in r[0].reason
    r = set_(("path_frame", "map"))
    assert not r[0].successful and "read-only" in r[0].reason
    assert all(x.successful for x in set_(("v0", 0.3), ("k_s", 0.0)))
    loop.step()
    assert node.guidance.params.v0 == 0.3 and node.guidance.params.k_s == 0.0


def test_path_file_and_params_file_with_shared_section(harness, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(textwrap.dedent("""
        /**:
          ros__parameters:
            use_sim_time: true
            odom_timeout: 0.5
        guidance_node:
          ros__parameters:
            path_file: config/paths/v_path.yaml
            v0: 0.4
            path: {spacing: 0.02}
    """))
    node = harness.add(GuidanceNode(context=harness.context,
                                    cli_args=["--ros-args", "--params-file", str(f)]))
    assert node.get_parameter("use_sim_time").value is True
    assert node.odom_watch.timeout == 0.5 and node.guidance.params.v0 == 0.4
    expected = Path(load_waypoints(ROOT / "config" / "paths" / "v_path.yaml"), spacing=0.02)
    assert node.guidance.path.length == pytest.approx(expected.length)
    assert node.guidance.path.spacing == pytest.approx(expected.spacing)


def test_an_unreadable_path_file_refuses_to_start(harness):
    with pytest.raises(ValueError, match="cannot read waypoint file"):
        GuidanceNode(context=harness.context,
                     parameter_overrides=[Parameter("path_file", value="config/paths/none.csv")])


def test_the_default_params_file_starts_the_node_waiting_for_a_path(harness, sim_clock):
    node = harness.add(GuidanceNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(ROOT / "config" / "params.yaml")]))
    assert node.p.rate_hz == 50.0 and node.p.path_frame == "odom" and node.guidance is None
    assert harness.spin_until(lambda: node.diagnostics.message == "no path", 2.0)


def test_without_a_path_it_says_it_waits_once_then_throttled_and_logs_the_path(harness, sim_clock,
                                                                             capfd):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    for _ in range(20):
        assert loop.step() == (0.0, 0.0)
    err = capfd.readouterr().err
    waiting = [line for line in err.splitlines() if "waiting for one on '/path'" in line]
    assert len(waiting) == 1 and waiting[0].startswith("[WARN]"), err
    loop.send_path(path_msg(STRAIGHT))
    err = capfd.readouterr().err
    assert "new path from topic 'path' (2 poses)" in err and "waiting for one" not in err


def test_a_path_file_is_published_latched_on_path_and_not_taken_for_a_new_one(harness, sim_clock):
    node = make(harness, path_file="config/paths/u_path.csv")
    late = harness.collect(PathMsg, "path", PATH_QOS)      # subscribed after the publication
    assert harness.spin_until(lambda: late, 5.0)
    msg = late[-1]
    expected = load_waypoints(ROOT / "config" / "paths" / "u_path.csv")
    assert msg.header.frame_id == "odom"
    assert [(p.pose.position.x, p.pose.position.y) for p in msg.poses] == \
        [tuple(map(float, p)) for p in expected]
    harness.spin_for(0.2)
    assert node.paths_accepted == 1 and node.rejects.total == 0   # its own message came back
    loop = Loop(harness, sim_clock, node)
    loop.send_path(path_msg(STRAIGHT))                            # another source still replaces it
    assert node.guidance.path.length == pytest.approx(2.0)


def test_params_yaml_documents_every_parameter_with_the_real_defaults(harness):
    node = harness.add(GuidanceNode(context=harness.context))
    assert undocumented_parameters(node) == []
