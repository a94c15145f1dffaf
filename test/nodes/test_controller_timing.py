"""controller_node's timing over real DDS on sim time: one step per period of its timer's grid
whatever the odometry does, no false "deadline missed" in a lock-step SIL, and guidance_node
slowing, stopping and recovering on the timing of a controller that misses periods."""

from __future__ import annotations

import random

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from conftest import TrackPlant, twist
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import degradation as D
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, MONITOR_QOS, STATE_PUB_QOS
from crawler_sm_adrc.sil.run import prepare_sil

P = 10_000_000                      # ns: the controller's period at 100 Hz
GAINS = str(config_path("gains", "u_spsma.yaml"))


def _stamped(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
    return msg


def _controller(harness, **params):
    overrides = [Parameter("use_sim_time", value=True), Parameter("gains_file", value=GAINS)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return harness.add(ControllerNode(context=harness.context, parameter_overrides=overrides))


def _statuses(diags, name):
    return [s.message for a in diags for s in a.status if name in s.name]


def _move_clock(harness, clock, node, ns):
    """/clock on by ``ns``; spin until ``node`` follows it and its timer had its chance."""
    clock.ns += ns
    clock.publish()
    assert harness.spin_until(lambda: node.get_clock().now().nanoseconds == clock.ns, 2.0)
    harness.spin_for(0.003)


def test_coarse_clock_and_odom_at_any_phase_give_one_step_per_period(harness, sim_clock):
    """/clock in 5 ms steps; each period's odom stamped at 0.3-0.7 of it with jitter, sent as
    the clock passes its stamp or up to one clock step late: exactly one track_cmd per period
    (odom takes the step when stamped in the period's second half), none missed, no "deadline
    missed"."""
    node = _controller(harness, sync_to_odom=True)
    diags = harness.collect(DiagnosticArray, "/diagnostics", 50)
    track = harness.collect(Float64MultiArray, I.TRACK_CMD, MONITOR_QOS)
    odom_pub = harness.node.create_publisher(Odometry, I.ODOM, STATE_PUB_QOS)
    cmd_pub = harness.node.create_publisher(TwistStamped, I.CMD_VEL, COMMAND_QOS)
    sim_clock.wait_matched(node)
    assert harness.spin_until(lambda: odom_pub.get_subscription_count() > 0
                              and cmd_pub.get_subscription_count() > 0
                              and harness.node.count_publishers(I.TRACK_CMD) > 0)
    plant, rnd = TrackPlant(), random.Random(3)
    t0 = sim_clock.ns = sim_clock.ns - sim_clock.ns % P
    _move_clock(harness, sim_clock, node, P)
    n0, stamps = len(track), []
    for k in range(200):
        period = t0 + (k + 1) * P
        stamps.append(period + int((rnd.uniform(0.3, 0.7) + rnd.uniform(-0.05, 0.05)) * P))
        if k % 10 == 0:
            cmd_pub.publish(twist(0.5, 0.3))
        for _ in range(2):                        # two 5 ms clock steps per period
            _move_clock(harness, sim_clock, node, P // 2)
            while stamps and stamps[0] <= sim_clock.ns + rnd.choice((0, 0, P // 2)):
                odom_pub.publish(_stamped(plant.odometry(), stamps.pop(0)))
                assert harness.spin_until(lambda: node.odom_watch.age() == 0.0, 2.0)
                harness.spin_for(0.002)
        if len(track) > n0:
            plant.step(*I.unpack_array(track[-1], ("left", "right")), P * 1e-9)
    harness.spin_for(0.05)
    periods = (sim_clock.ns - t0) // P - 1
    assert len(track) - n0 == pytest.approx(periods, abs=1)     # within 1 % of the rate
    assert node.missed_steps == 0 and node.late_steps == 0
    assert node.control_clock.odom_steps > 30 and node.control_clock.tick_steps > 30
    assert not any("deadline missed" in m for m in _statuses(diags, "controller_node"))


def test_lock_step_sil_synchronised_to_odom_no_false_deadline_missed():
    """The lock-step SIL with sync_to_odom (the robot's setting): one controller step per sim
    step, never a missed period, and /diagnostics never says "deadline missed"."""
    seen = []
    with prepare_sil("u", gains_file=GAINS, seed=1, sim_config=simulate.SimConfig(t_max=3.0),
                     node_overrides={"controller_node": {"sync_to_odom": True},
                                     "sim_node": {"lockstep_timeout": 30.0}}) as trial:
        trial.nodes["recorder"].create_subscription(DiagnosticArray, "/diagnostics",
                                                    lambda m: seen.append(m), 200)
        ctrl = trial.nodes["controller"]
        r = trial.run(timeout=None, stall_timeout=60.0)
    assert r.lockstep_timeouts == 0
    assert ctrl.missed_steps == 0 and ctrl.control_clock.clock_jumps == 0
    assert ctrl.control_clock.odom_steps > 0.9 * ctrl.control_clock.steps
    assert ctrl.control_clock.steps == pytest.approx(r.steps, abs=2)
    assert len(r.topics["track_cmd"]["t"]) / r.sim_time == pytest.approx(100.0, rel=0.01)
    messages = _statuses(seen, "controller_node")
    assert "running" in messages and not any("deadline missed" in m for m in messages)


class Unicycle:
    """The robot as an ideal velocity loop on guidance's cmd_vel."""

    def __init__(self):
        import math
        self.m, self.x, self.y, self.yaw, self.v, self.omega = math, 0.0, 0.0, 0.0, 0.0, 0.0

    def apply(self, v, omega, dt):
        m = self.m
        self.v, self.omega = v, omega
        self.x += v * m.cos(self.yaw) * dt
        self.y += v * m.sin(self.yaw) * dt
        self.yaw += omega * dt


def test_guidance_slows_then_stops_on_a_starved_controller_and_recovers(harness, sim_clock):
    """The clock skips periods of the controller: one in five (20 % missed), then every other
    one (50 %), then none. Guidance scales v0 by the achieved share, then stops the robot, then
    goes back to the path's speed once the controller's window has recovered."""
    from conftest import odometry
    ctrl = _controller(harness, sync_to_odom=False)
    guidance = harness.add(GuidanceNode(context=harness.context, parameter_overrides=[
        Parameter("use_sim_time", value=True),
        Parameter("path_file", value=str(config_path("paths", "u_path.csv")))]))
    timing = harness.collect(Float64MultiArray, I.TIMING, MONITOR_QOS)
    cmds = harness.collect(TwistStamped, I.CMD_VEL, MONITOR_QOS)
    odom_pub = harness.node.create_publisher(Odometry, I.ODOM, STATE_PUB_QOS)
    sim_clock.wait_matched(ctrl)
    sim_clock.wait_matched(guidance)
    assert harness.spin_until(lambda: odom_pub.get_subscription_count() >= 2
                              and harness.node.count_publishers(I.TIMING) > 0
                              and harness.node.count_publishers(I.CMD_VEL) > 0)
    robot = Unicycle()
    robot.y = 0.0
    sim_clock.ns -= sim_clock.ns % (2 * P)

    def run(seconds, pattern):
        """The clock moves by the pattern's periods in turn; odom every move; returns the
        guidance levels and v_d seen, per move."""
        out, moves, k = [], 0, 0
        while moves < seconds * 1e9:
            gap = pattern[k % len(pattern)]
            k += 1
            msg = odometry(robot.x, robot.y, robot.yaw, robot.v, robot.omega)
            odom_pub.publish(_stamped(msg, sim_clock.ns))
            assert harness.spin_until(lambda: ctrl.odom_watch.age() == 0.0
                                      and guidance.odom_watch.age() == 0.0, 2.0)
            n = len(cmds)
            _move_clock(harness, sim_clock, ctrl, gap * P)
            harness.spin_until(lambda: len(cmds) > n, 0.3)
            c = cmds[-1].twist
            robot.apply(c.linear.x, c.angular.z, gap * P * 1e-9)
            t = sim_clock.ns * 1e-9
            out.append((guidance.degradation.level(t), c.linear.x, guidance.guidance.params.v0))
            moves += gap * P
        return out

    nominal = run(1.0, [1])
    assert {lv for lv, _, _ in nominal[-20:]} == {D.NOMINAL}
    assert nominal[-1][2] == 0.5
    slow = run(2.0, [1, 1, 1, 2])                 # 4 steps in 5 periods: 20 % missed
    assert ctrl.missed_steps > 0 and timing[-1].data[1] == pytest.approx(0.2, abs=0.03)
    assert {lv for lv, _, _ in slow[-20:]} == {D.SLOW}
    assert slow[-1][2] == pytest.approx(0.5 * 0.8, abs=0.02)   # v0 x the achieved share
    assert max(v for _, v, _ in slow[-20:]) < 0.45
    assert guidance.diagnostics.message == "slow: controller missing periods"
    assert ctrl.diagnostics.message == "running, deadline missed"
    stop = run(1.5, [2])                          # every other period missed
    assert {lv for lv, _, _ in stop[-20:]} == {D.STOP}
    assert {v for _, v, _ in stop[-20:]} == {0.0}
    assert guidance.diagnostics.message == "stopped: controller missing periods"
    back = run(3.0, [1])
    assert {lv for lv, _, _ in back[-20:]} == {D.NOMINAL}
    assert back[-1][2] == 0.5 and back[-1][1] > 0.3
    assert guidance.diagnostics.message == "tracking"
    levels = [lv for lv, _, _ in back]            # through slow, with the hysteresis
    assert levels.index(D.SLOW) < levels.index(D.NOMINAL)
