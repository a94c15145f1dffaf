"""sim_node over real DDS: its outputs, lock-step with a controller, timeouts, parameters."""

from __future__ import annotations

import textwrap
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from conftest import undocumented_parameters
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.plant import CrawlerPlant, load_plant_params
from crawler_sm_adrc.core.sensors import SensorModel, load_sensor_params
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params
from crawler_sm_adrc.nodes.base import labelled_array
from crawler_sm_adrc.nodes.qos import COMMAND_QOS
from crawler_sm_adrc.nodes.sim_node import SimNode

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
DT = 0.01


def make(harness, **params):
    values = {"terrain": "flat", **params}
    return harness.add(SimNode(context=harness.context,
                               parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))


def stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def command(u_left, u_right) -> Float64MultiArray:
    return labelled_array(("left", "right"), (u_left, u_right))


class FakeController:
    """Answers each new /clock tick with one track_cmd, as controller_node's timer would."""

    def __init__(self, harness, u=(6.0, 6.0)):
        self.u, self.ticks, self.active = u, [], True
        self.pub = harness.node.create_publisher(Float64MultiArray, "track_cmd", COMMAND_QOS)
        harness.node.create_subscription(Clock, "/clock", self._on_clock, QOS)
        self.odom = harness.collect(Odometry, "odom", QOS)   # a controller reads odom

    def _on_clock(self, msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        if self.active and (not self.ticks or t > self.ticks[-1]):
            self.ticks.append(t)
            self.pub.publish(command(*self.u))


def test_outputs_frames_joints_and_the_sensor_models_rates(harness):
    odom = harness.collect(Odometry, "odom", QOS)
    truth = harness.collect(Odometry, "ground_truth", QOS)
    wheel = harness.collect(Odometry, "wheel_odom", QOS)
    joints = harness.collect(JointState, "joint_states", QOS)
    clock = harness.collect(Clock, "/clock", QOS)
    diags = harness.collect(DiagnosticArray, "/diagnostics", QOS)
    sim = make(harness, lockstep=False, real_time_factor=10.0)
    assert harness.spin_until(lambda: len(truth) > 120, 20.0)
    for m in (odom[-1], truth[-1], wheel[-1]):
        assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
    assert list(joints[-1].name) == ["left_track", "right_track"]
    assert len(joints[-1].velocity) == 2 and len(joints[-1].effort) == 2
    # start pose: 20 cm left of a path from the origin, at rest; sim time from start_time
    assert truth[0].pose.pose.position.y == pytest.approx(0.2)
    assert stamp(truth[0]) == pytest.approx(0.1)
    ticks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock]
    assert all(b >= a for a, b in zip(ticks, ticks[1:])) and ticks[-1] > 1.0
    # encoders at 100 Hz: an odom per step; the noisy LiDAR pose changes at 20 Hz only
    xs = [m.pose.pose.position.x for m in odom[:100]]
    changes = sum(1 for a, b in zip(xs, xs[1:]) if a != b)
    assert 15 <= changes <= 25, changes
    assert any(abs(x) > 1e-4 for x in xs)       # noise: not the true 0.0
    assert all(m.pose.pose.position.x == 0.0 for m in truth[:100])
    # no controller: zero input, and diagnostics say so
    assert sim.zero_input_steps > 0
    assert harness.spin_until(lambda: any(s.name.endswith("sim_node") and "no track_cmd" in s.message
                                          for d in diags for s in d.status), 5.0)


def test_lockstep_one_command_per_tick_and_the_core_plant_exactly(harness):
    truth = harness.collect(Odometry, "ground_truth", QOS)
    ctl = FakeController(harness, u=(6.0, 6.5))
    sim = make(harness, terrain="grass", terrain_seed=3, lockstep_timeout=30.0)   # patient: a busy CPU
    assert harness.spin_until(lambda: sim.steps >= 200, 30.0)
    ctl.active = False
    harness.spin_for(0.1)
    assert sim.lockstep_timeouts == 0 and sim.zero_input_steps == 0
    # Every tick waited for its command: the sim never ran ahead of the controller.
    assert sim.steps in (len(ctl.ticks), len(ctl.ticks) - 1)
    assert ctl.ticks[:3] == pytest.approx([0.1, 0.11, 0.12])
    # The node is the core's plant on the core's terrain, stepped with the same commands.
    plant = CrawlerPlant(load_plant_params("default"), Terrain(load_terrain_params("grass"), seed=3), DT)
    plant.reset(0.0, 0.2, 0.0)
    by_time = {round(stamp(m), 6): m for m in truth}
    for k in range(1, 151):
        plant.step(6.0, 6.5)
        m = by_time[round(0.1 + k * DT, 6)]
        assert m.pose.pose.position.x == pytest.approx(plant.x, abs=1e-12)
        assert m.pose.pose.position.y == pytest.approx(plant.y, abs=1e-12)
        assert m.twist.twist.linear.x == pytest.approx(plant.v, abs=1e-12)
    assert plant.v > 0.3 and plant.x > 0.3   # it drove off (0.5 V of difference: below the turning breakaway)


def test_odom_is_the_core_sensor_model_on_the_true_state(harness):
    truth = harness.collect(Odometry, "ground_truth", QOS)
    odom = FakeController(harness, u=(5.0, 5.0)).odom
    sim = make(harness, sensor_seed=7)
    assert harness.spin_until(lambda: sim.steps >= 60 and len(odom) >= 60, 30.0)
    sensors = SensorModel(load_sensor_params("default"), seed=7)
    plant = CrawlerPlant(load_plant_params("default"), None, DT)
    plant.reset(0.0, 0.2, 0.0)
    by_time = {round(stamp(m), 6): m for m in odom}   # the held start is re-sent until connected
    compared = 0
    for k in range(50):
        expected = sensors.measure(k * DT, plant)
        m = by_time.get(round(0.1 + k * DT, 6))
        if m is not None:
            assert m.pose.pose.position.x == pytest.approx(expected.x, abs=1e-12)
            assert m.twist.twist.linear.x == pytest.approx(expected.v, abs=1e-12)
            compared += 1
        plant.step(5.0, 5.0)
    assert compared >= 49 and len(truth) >= 50


def test_no_track_cmd_means_zero_input_and_lockstep_steps_on(harness):
    truth = harness.collect(Odometry, "ground_truth", QOS)
    ctl = FakeController(harness, u=(8.0, 8.0))
    sim = make(harness, lockstep_timeout=0.01, cmd_timeout=0.05)
    assert harness.spin_until(lambda: sim.steps >= 100, 30.0)
    ctl.active = False                     # the controller goes quiet
    stopped_at = sim.steps
    v_then = truth[-1].twist.twist.linear.x
    assert harness.spin_until(lambda: sim.steps >= stopped_at + 80, 30.0)
    assert sim.lockstep_timeouts > 0
    assert sim.zero_input_steps >= 80 - 10   # cmd_timeout 0.05 s = 5 steps of held command
    assert v_then > 0.3 and truth[-1].twist.twist.linear.x < 0.05


def test_nonfinite_or_malformed_track_cmd_is_ignored_and_counted(harness):
    sim = make(harness, lockstep=False, real_time_factor=5.0)
    pub = harness.node.create_publisher(Float64MultiArray, "track_cmd", COMMAND_QOS)
    assert harness.spin_until(lambda: pub.get_subscription_count() > 0, 5.0)
    pub.publish(command(3.0, 3.0))
    assert harness.spin_until(lambda: sim.commands_taken == 1, 5.0)
    for k, bad in enumerate((command(float("nan"), 1.0), Float64MultiArray(data=[1.0]),
                             command(float("inf"), 0.0))):
        pub.publish(bad)            # one at a time: the command QoS keeps only the newest
        assert harness.spin_until(lambda: sim.rejects.counts.get("track_cmd", 0) == k + 1, 5.0)
    assert sim.held_command == (3.0, 3.0) and sim.commands_taken == 1


def test_bad_parameters_are_refused_with_their_names(harness):
    with pytest.raises(ParameterError, match="'dt' must be > 0"):
        SimNode(context=harness.context, parameter_overrides=[Parameter("dt", value=0.0)])
    with pytest.raises(ParameterError, match="no_such_plant"):
        SimNode(context=harness.context, parameter_overrides=[Parameter("plant", value="no_such_plant")])
    with pytest.raises(ParameterError, match="'output_mode' must be one of"):
        SimNode(context=harness.context, parameter_overrides=[Parameter("output_mode", value="torque")])
    sim = make(harness, lockstep=False, real_time_factor=2.0)
    bad = sim.set_parameters_atomically([Parameter("real_time_factor", value=-1.0)])
    assert not bad.successful and "real_time_factor" in bad.reason
    ro = sim.set_parameters_atomically([Parameter("terrain_seed", value=4)])
    assert not ro.successful
    ok = sim.set_parameters_atomically([Parameter("real_time_factor", value=50.0)])
    assert ok.successful
    assert harness.spin_until(lambda: sim.p.real_time_factor == 50.0, 5.0)   # applied between steps


def test_params_file_with_shared_section_reaches_sim_node(harness, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(textwrap.dedent("""
        /**:
          ros__parameters:
            use_sim_time: true
            odom_frame: field
            base_frame: crawler
        sim_node:
          ros__parameters:
            terrain: flat
            terrain_seed: 11
            initial_y: -0.3
            lockstep: false
            real_time_factor: 10.0
    """))
    odom = harness.collect(Odometry, "odom", QOS)
    sim = harness.add(SimNode(context=harness.context, cli_args=["--ros-args", "--params-file", str(f)]))
    assert (sim.p.odom_frame, sim.p.base_frame, sim.p.terrain_seed) == ("field", "crawler", 11)
    assert harness.spin_until(lambda: len(odom) > 3, 10.0)
    assert (odom[-1].header.frame_id, odom[-1].child_frame_id) == ("field", "crawler")
    assert sim.plant.y == pytest.approx(-0.3, abs=1e-6)
    # the /clock source does not follow its own clock (one callback a step saved)
    assert sim.get_parameter("use_sim_time").value is False


def test_real_time_mode_steps_at_the_wall_rate(harness):
    truth = harness.collect(Odometry, "ground_truth", QOS)
    sim = make(harness, publish_clock=False)
    harness.spin_for(1.0)
    sim.stop()
    # every period of the wall-clock grid since stepping began was stepped, or given up and
    # counted (a busy CPU), and the grid does not run ahead of the wall clock: not how fast
    # this machine is
    steps, skipped = sim.steps, sim.skipped_steps
    periods = round((sim.next_step_at - sim.real_time_start) / DT)
    assert steps > 0 and abs(steps + skipped - (periods - 1)) <= 1, (steps, skipped, periods)
    assert sim.next_step_at <= time.monotonic() + DT
    now = harness.node.get_clock().now().nanoseconds * 1e-9
    assert truth and abs(stamp(truth[-1]) - now) < 0.5   # stamped on the node's own clock


def test_params_yaml_documents_every_parameter_with_the_real_defaults(harness):
    sim = harness.add(SimNode(context=harness.context))   # no controller: holds at start_time
    assert undocumented_parameters(sim) == []
    harness.spin_for(0.3)
    assert sim.steps == 0 and sim.t == pytest.approx(0.1)
