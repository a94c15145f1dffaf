"""sim_node: the core's crawler (plant + seeded terrain + sensor model) as a ROS 2 node.

track_cmd [left, right] (V, or m/s in speed mode) -> odom (the sensor model's noisy pose and
twist, at its rate), ground_truth (true pose), joint_states (track speeds, motor currents),
wheel_odom (dead reckoning from the track speeds), /diagnostics, and /clock when
``publish_clock``.

Stepping runs in a thread of its own, one plant step of ``dt`` (one control period) at a time,
in the order of the core's closed loop (core/simulate.py): measure at t, publish, /clock = t,
take the command the controller computed from that measurement, step the plant to t + dt.
With ``lockstep`` the sim waits, after publishing /clock = t, until a new track_cmd arrives (at
most ``lockstep_timeout`` of wall time, re-publishing /clock meanwhile since /clock is best
effort): the controller's timer then fires exactly once per sim step, however fast the machine.
Sim time does not advance until a track_cmd publisher (a controller) exists, and with
``wait_for_recorder`` until crawler_record subscribes to the run's topics (its bag then holds the
run from rest). Without a command for ``cmd_timeout`` of sim time the tracks get zero input.
With ``end_at_goal`` the run ends once guidance_node (of this namespace) reports "goal reached"
on /diagnostics and the robot is at rest: stepping stops and the node's executable exits 0.
docs/sil.md explains the timing.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc.core.kinematics import body_twist, track_speeds_of_twist, unicycle_one
from crawler_sm_adrc.core.params import SimNodeParams
from crawler_sm_adrc.core.sensors import SensorModel, load_sensor_params
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params
from crawler_sm_adrc.standin import load_robot_params, make_robot
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.interfaces import JOINTS, TRACK_LABELS
from crawler_sm_adrc.nodes.base import CrawlerNode, node_main
from crawler_sm_adrc.nodes.diagnostics import Diagnostics, finite
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, STATE_PUB_QOS
_HOLD_PERIOD = 0.1        # s wall: state and /clock re-published while sim time is held
_REPUBLISH_PERIOD = 0.02  # s wall: /clock re-published while waiting for a lock-step command
_RECORDER = "crawler_record"   # the recorder node wait_for_recorder waits for
#: Topics the recorder must subscribe to before sim time starts (the rest of its preset is
#: created with these at its start).
_RECORDED = (I.ODOM, I.GROUND_TRUTH, I.JOINT_STATES, I.TRACK_CMD, I.CMD_VEL)
_RECORDER_SETTLE = 0.5    # s wall after the recorder is seen: the other nodes discover it too
_REST_SPEED, _REST_YAW_RATE = 0.002, 0.005   # m/s, rad/s: the robot counts as at rest below both
_REST_HOLD = 0.5          # s sim at rest after the goal: the run has ended
_GOAL_SETTLE = 5.0        # s sim after the goal: the run ends even if the robot still creeps

#: Parameters that may change while running (the rest are read-only: they define the world).
LIVE = ("real_time_factor", "lockstep", "lockstep_timeout", "cmd_timeout")


def _stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimNode(CrawlerNode):
    NAME = "sim_node"
    #: (prefix, dataclass, excluded fields) as __init__ declares them: the --help table
    PARAMETER_GROUPS = (("", SimNodeParams, ()),)

    def __init__(self, *, autostart: bool = True, **kwargs):
        super().__init__(self.NAME, **kwargs)
        ro = tuple(f.name for f in dataclasses.fields(SimNodeParams) if f.name not in LIVE)
        self.p: SimNodeParams = self.declare_group(SimNodeParams, key="node", read_only=ro)
        p = self.p
        self.plant_params = load_robot_params(p.plant)     # a core preset or a stand-in robot
        self.terrain = Terrain(load_terrain_params(p.terrain), seed=p.terrain_seed)
        self.sensor_params = load_sensor_params(p.sensors)
        self.plant = make_robot(self.plant_params, self.terrain, p.dt, input_mode=p.output_mode)
        self.plant.reset(p.initial_x, p.initial_y, p.initial_theta, v=p.initial_speed)
        self.sensors = SensorModel(self.sensor_params, seed=p.sensor_seed)
        self._dt_ns = int(round(p.dt * 1e9))
        self._t0_ns = int(round(p.start_time * 1e9)) if p.publish_clock else 0
        self.steps = 0                        # plant steps taken; sim time = start_time + steps * dt
        self._wheel = (p.initial_x, p.initial_y, p.initial_theta)   # dead-reckoned pose
        self._travel = [0.0, 0.0]             # track travel (m) for joint positions
        self._last_meas = None                    # the sensor model's last reading
        self._enc = None                          # (time, v_left, v_right) of the encoders
        self._odom_pending = False
        self._odom_msg, self._truth_msg, self._wheel_msg = (self._new_odometry() for _ in range(3))
        self._joint_msg = JointState(name=list(JOINTS))

        # Command shared between the executor (callback) and the stepping thread.
        self._cv = threading.Condition()
        self._cmd = (0.0, 0.0)
        self._cmd_seq = 0
        self._cmd_t_ns: int | None = None     # sim time of the last accepted track_cmd
        self.lockstep_timeouts = 0
        self.zero_input_steps = 0
        self.skipped_steps = 0          # real-time mode: periods given up when over a period late
        self.real_time_start: float | None = None
        self.run_ended = False                # end_at_goal: goal reached and at rest
        self._goal_status = I.guidance_status_name(self.get_namespace())
        self._goal_t_ns: int | None = None    # sim time at which guidance reported the goal
        self._rest_since_ns: int | None = None
        self.next_step_at: float | None = None   # real-time mode: wall time of the next step
        self._state = "starting"

        if p.publish_clock and self.get_parameter("use_sim_time").value:
            # The clock's source never follows itself: its stamps are its own step count. Not
            # subscribing to its own /clock saves a callback per step (docs/sil.md).
            self.set_parameters([Parameter("use_sim_time", value=False)])
            self.get_logger().info("publish_clock: this node is the /clock source, use_sim_time off")
        # No default QoS-event handlers: each would join every wait of the executor, for
        # messages (incompatible QoS/type) that the graph check at start already covers.
        quiet_pub = PublisherEventCallbacks(use_default_callbacks=False)
        qos = STATE_PUB_QOS

        def pub(msg_type, topic, q=qos):
            return self.create_publisher(msg_type, topic, q, event_callbacks=quiet_pub)

        self.odom_pub = pub(Odometry, I.ODOM)
        self.truth_pub = pub(Odometry, I.GROUND_TRUTH)
        self.wheel_pub = pub(Odometry, I.WHEEL_ODOM)
        self.joint_pub = pub(JointState, I.JOINT_STATES)
        self.clock_pub = pub(Clock, I.CLOCK, 10) if p.publish_clock else None
        self.create_subscription(Float64MultiArray, I.TRACK_CMD, self._on_track_cmd, COMMAND_QOS,
                                 event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        if p.end_at_goal:
            self.create_subscription(DiagnosticArray, I.DIAGNOSTICS, self._on_diagnostics, 10,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.diagnostics.values_fn = self._diagnostic_values
        self.check_unknown_parameters()
        if p.lockstep and not p.publish_clock:
            self.get_logger().warning("lockstep needs publish_clock: stepping at real time instead")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim_node-stepping", daemon=True)
        self._started = False
        self.get_logger().info(
            f"plant '{p.plant}', terrain '{p.terrain}' seed {p.terrain_seed}, sensors '{p.sensors}' "
            f"seed {p.sensor_seed}, dt {p.dt:g} s, {p.output_mode} input, start "
            f"({p.initial_x:g}, {p.initial_y:g}, {p.initial_theta:g})"
            + (f", /clock, lockstep {p.lockstep}, rtf {p.real_time_factor:g}" if p.publish_clock
               else ", real time on the node clock"))
        if autostart:
            self.start()

    # -- public control (bringup starts at once; crawler_sm_adrc.sil starts when its recorder is ready)
    @property
    def t(self) -> float:
        """Sim time (s) of the state last published (start_time + steps * dt)."""
        return self._t_ns() * 1e-9

    @property
    def elapsed(self) -> float:
        """Seconds of simulated run (steps * dt): the core simulator's t."""
        return self.steps * self._dt_ns * 1e-9

    @property
    def held_command(self) -> tuple[float, float]:
        """The track command (left, right) the plant applies until the next one comes."""
        with self._cv:
            return self._cmd

    @property
    def commands_taken(self) -> int:
        """Good track_cmd messages taken so far (the rejected ones are in ``rejects``)."""
        with self._cv:
            return self._cmd_seq

    def _t_ns(self) -> int:
        return self._t0_ns + self.steps * self._dt_ns

    def start(self) -> None:
        if not self._started:
            self._started = True
            self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop stepping (the state stays as it is); idempotent."""
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        if self._started and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    # -- input
    def _on_track_cmd(self, msg: Float64MultiArray) -> None:
        try:
            u_l, u_r = I.unpack_array(msg, TRACK_LABELS)
        except ValueError as exc:
            self.rejects.reject("track_cmd", str(exc))
            return
        if not finite(u_l, u_r):
            self.rejects.reject("track_cmd", f"non-finite command left={u_l}, right={u_r}")
            return
        with self._cv:
            self._cmd = (float(u_l), float(u_r))
            self._cmd_seq += 1
            self._cmd_t_ns = self._t_ns()
            self._cv.notify_all()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self._goal_status:
                if status.message != I.GOAL_REACHED:
                    self._goal_t_ns = None        # a new path: tracking again
                elif self._goal_t_ns is None:
                    self._goal_t_ns = self._t_ns()
                    self.get_logger().info(f"{self._goal_status} reports the goal at t = {self.t:.3f} s: "
                                           "ending the run once the robot is at rest")

    def _ended_at_goal(self) -> bool:
        """end_at_goal: True (once) when the robot has been at rest ``_REST_HOLD`` since the goal
        was reported, or ``_GOAL_SETTLE`` after it."""
        if not self.p.end_at_goal or self._goal_t_ns is None:
            return False
        t = self._t_ns()
        pl = self.plant
        if abs(pl.v) < _REST_SPEED and abs(pl.omega) < _REST_YAW_RATE:
            if self._rest_since_ns is None:
                self._rest_since_ns = t
        else:
            self._rest_since_ns = None
        rested = self._rest_since_ns is not None and (t - self._rest_since_ns) * 1e-9 >= _REST_HOLD
        if not (rested or (t - self._goal_t_ns) * 1e-9 >= _GOAL_SETTLE):
            return False
        self._state = "ended at the goal"
        self.get_logger().info(
            f"run ended at the goal at t = {self.t:.3f} s ({'at rest' if rested else 'settle time over'}, "
            f"v {pl.v:.4f} m/s, at x {pl.x:.4f}, y {pl.y:.4f} m): simulation stopped")
        self.diagnostics.update(Diagnostics.OK, self._state)
        self.run_ended = True
        return True

    # -- the stepping thread
    def _run(self) -> None:
        try:
            if self.p.publish_clock:
                self._run_sim_time()
            else:
                self._run_real_time()
        except Exception as exc:  # a node or context shut down under us ends the thread quietly
            if self.context.ok() and not self._stop.is_set():
                self.get_logger().error(f"stepping stopped: {exc!r}")
                self._state = "failed"
                raise

    def _run_sim_time(self) -> None:
        self._measure()
        self._publish_odom()
        if self.p.lockstep and not self._hold_for_controller():
            return
        if self.p.wait_for_recorder and not self._hold_for_recorder():
            return
        wall0, sim0 = time.monotonic(), self.steps
        while not self._stop.is_set():
            p = self._apply_parameters()
            with self._cv:
                seq = self._cmd_seq
            # odom, then /clock: the controller's timer fires on the clock with this odom in hand;
            # the rest of the state after, off the controller's critical path.
            self._publish_odom()
            self._publish_clock()
            self._publish_state()
            if p.lockstep and not self._await_command(seq, p.lockstep_timeout):
                if self.count_publishers(I.TRACK_CMD) == 0 and not self._hold_for_controller():
                    break
            self._step_plant()
            self._measure()
            if self._ended_at_goal():
                self._publish_odom()
                self._publish_clock()
                self._publish_state()
                break
            if p.real_time_factor > 0.0:
                sim_elapsed = (self.steps - sim0) * self._dt_ns * 1e-9
                delay = wall0 + sim_elapsed / p.real_time_factor - time.monotonic()
                if delay > 0.0:
                    self._stop.wait(delay)
                elif delay < -0.5:    # too slow to keep up: do not sprint to catch up later
                    wall0, sim0 = time.monotonic(), self.steps

    def _connected(self) -> bool:
        return self.count_publishers(I.TRACK_CMD) > 0 and self.count_subscribers(I.ODOM) > 0

    def _hold_for_controller(self) -> bool:
        """Hold sim time until a controller is connected (a track_cmd publisher and an odom
        subscriber exist); False when stopped meanwhile.

        No /clock meanwhile: the nodes' clocks stay where they are (0 at start), so their timers
        first fire on the first tick, all together; odom is re-published for late subscribers.
        """
        if self._connected():
            return True
        self.get_logger().info("waiting for a controller (track_cmd publisher, odom subscriber): "
                               f"sim time held at {self.t:.3f} s")
        self._state = "waiting for controller"
        self.diagnostics.update(Diagnostics.WARN, self._state)
        while not self._stop.is_set():
            self._publish_odom(again=True)
            if self._stop.wait(_HOLD_PERIOD):
                return False
            if self._connected():
                self.get_logger().info(f"controller connected: stepping from t = {self.t:.3f} s")
                self._publish_odom(again=True)   # once more, for the subscribers just matched
                return True
        return False

    def _recorder_ready(self) -> bool:
        for topic in _RECORDED:
            infos = self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic))
            if not any(i.node_name == _RECORDER for i in infos):
                return False
        return True

    def _hold_for_recorder(self) -> bool:
        """wait_for_recorder: hold sim time until crawler_record subscribes to the run's topics
        (then ``_RECORDER_SETTLE`` of wall time, for the other nodes to discover it too); False
        when stopped meanwhile."""
        if not self._recorder_ready():
            self.get_logger().info(f"waiting for {_RECORDER} (wait_for_recorder): sim time held at "
                                   f"{self.t:.3f} s")
            self._state = "waiting for recorder"
            self.diagnostics.update(Diagnostics.WARN, self._state)
            while not self._recorder_ready():
                self._publish_odom(again=True)
                if self._stop.wait(_HOLD_PERIOD):
                    return False
        if self._stop.wait(_RECORDER_SETTLE):
            return False
        self.get_logger().info(f"{_RECORDER} subscribed: stepping from t = {self.t:.3f} s")
        self._publish_odom(again=True)
        return True

    def _await_command(self, seq: int, timeout: float) -> bool:
        """Until a track_cmd newer than ``seq`` arrives (True) or ``timeout`` s of wall time
        pass (False)."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._cmd_seq == seq and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self.lockstep_timeouts += 1
                    self.get_logger().warning(
                        f"no track_cmd within {timeout:g} s wall at t = {self.t:.3f} s: stepping on "
                        f"({self.lockstep_timeouts} so far)", throttle_duration_sec=1.0)
                    return False
                if not self._cv.wait(min(left, _REPUBLISH_PERIOD)):
                    self._publish_clock()   # /clock is best effort: a lost tick would stall us
        return True

    def _run_real_time(self) -> None:
        self._measure()
        self._publish_odom()
        self._publish_state()
        period = self._dt_ns * 1e-9
        self.real_time_start = time.monotonic()
        next_wall = self.real_time_start + period
        while not self._stop.is_set():
            self._apply_parameters()
            if self._stop.wait(max(0.0, next_wall - time.monotonic())):
                break
            # over a period late (a busy CPU): one step to catch up, the rest given up, counted
            now = time.monotonic()
            behind = int((now - period - (next_wall + period)) / period + 1e-9) + 1 \
                if now - period > next_wall + period else 0
            self.skipped_steps += behind
            next_wall += (1 + behind) * period
            self.next_step_at = next_wall
            self._step_plant()
            self._measure()
            self._publish_odom()
            self._publish_state()
            if self._ended_at_goal():
                break

    def _step_plant(self) -> None:
        t_ns = self._t_ns()
        with self._cv:
            u_l, u_r = self._cmd
            fresh = self._cmd_t_ns is not None and \
                (t_ns - self._cmd_t_ns) * 1e-9 <= self.p.cmd_timeout + 1e-12
        if not fresh:
            u_l = u_r = 0.0
            self.zero_input_steps += 1
            state = "no track_cmd: zero input" if self._cmd_t_ns is not None else "no track_cmd yet"
            if state != self._state:
                self.get_logger().warning(f"{state} at t = {self.t:.3f} s")
            self._state = state
            self.diagnostics.update(Diagnostics.WARN, state)
        else:
            if self._state != "running":
                self.get_logger().info(f"track_cmd flowing at t = {self.t:.3f} s")
            self._state = "running"
            self.diagnostics.update(Diagnostics.OK, "running")
        self.plant.step(u_l, u_r)
        self.steps += 1

    # -- outputs
    def _now_ns(self) -> int:
        if self.p.publish_clock:
            return self._t_ns()
        return self.get_clock().now().nanoseconds

    def _publish_clock(self) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=_stamp(self._t_ns())))

    def _measure(self) -> None:
        """Read the core's sensor model once per step, at the core's t (time since the start),
        as core/simulate.py does: the same noise stream for the same seed."""
        m = self.sensors.measure(self.elapsed, self.plant)
        if m is not self._last_meas:    # a new reading (at the sensors' odom_rate)
            self._encoders(m)
            self._last_meas, self._odom_pending = m, True

    def _publish_odom(self, again: bool = False) -> None:
        """The last reading on odom, stamped when its newest part was sampled; once per new
        sample (``again``: re-send it, while sim time is held)."""
        m = self._last_meas
        if m is None or not (self._odom_pending or again):
            return
        self._odom_pending = False
        if self.p.publish_clock:
            stamp = _stamp(self._t0_ns + int(round(m.stamp * 1e9)))
        else:
            stamp = _stamp(self._now_ns())
        self.odom_pub.publish(self._odometry(self._odom_msg, stamp, m.x, m.y, m.theta, m.v, m.omega))

    def _publish_state(self) -> None:
        """ground_truth, joint_states and wheel_odom at time t."""
        stamp = _stamp(self._now_ns())
        self._publish_truth(stamp)
        self._publish_joints(stamp)
        self._publish_wheel_odom(stamp)

    def _encoders(self, m) -> None:
        """Track speeds as the encoders read them (eq. 3 from the measured v, omega), and the
        dead reckoning and track travel integrated from them: each track at its mean speed
        between samples (trapezoid), the pose on the arc of that mean twist (eq. 1, as the CAN
        bridge's wheel odometry integrates it)."""
        b = self.plant_params.b
        vl, vr = track_speeds_of_twist(m.v, m.omega, b)
        if self._enc is not None:
            t_prev, vl0, vr0 = self._enc
            h = m.twist_time - t_prev
            if h > 0.0:
                ml, mr = 0.5 * (vl0 + vl), 0.5 * (vr0 + vr)
                v, w = body_twist(ml, mr, b)
                self._wheel = unicycle_one(*self._wheel, v, w, h)
                self._travel[0] += ml * h
                self._travel[1] += mr * h
        self._enc = (m.twist_time, vl, vr)

    def _new_odometry(self) -> Odometry:
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = self.p.odom_frame, self.p.base_frame
        return msg

    @staticmethod
    def _odometry(msg: Odometry, stamp, x, y, theta, v, omega) -> Odometry:
        """Fill a reused message (publish serialises at once; building one costs more)."""
        msg.header.stamp = stamp
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        qx, qy, qz, qw = I.quaternion_from_yaw(float(theta))
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(v), float(omega)
        return msg

    def _publish_truth(self, stamp) -> None:
        pl = self.plant
        msg = self._odometry(self._truth_msg, stamp, pl.x, pl.y, pl.theta, pl.v, pl.omega)
        msg.pose.pose.position.z = float(self.terrain.height(pl.x, pl.y))
        self.truth_pub.publish(msg)

    def _publish_joints(self, stamp) -> None:
        pl = self.plant
        _, vl, vr = self._enc
        msg = self._joint_msg
        msg.header.stamp = stamp
        msg.position = [float(self._travel[0]), float(self._travel[1])]   # track travel (m)
        msg.velocity = [float(vl), float(vr)]               # encoders: track surface (m/s)
        msg.effort = [float(pl.i_left), float(pl.i_right)]  # motor current (A)
        self.joint_pub.publish(msg)

    def _publish_wheel_odom(self, stamp) -> None:
        x, y, th = self._wheel
        _, vl, vr = self._enc
        v, omega = body_twist(vl, vr, self.plant_params.b)
        self.wheel_pub.publish(self._odometry(self._wheel_msg, stamp, x, y, th, v, omega))

    # -- parameters, diagnostics, shutdown
    def _apply_parameters(self) -> SimNodeParams:
        changes = self.parameter_gate.take_pending()
        if changes is not None and "node" in changes.groups:
            self.p = changes.groups["node"]
            self.get_logger().info(f"parameters applied: {changes.describe()}")
        return self.p

    def _diagnostic_values(self):
        pl = self.plant
        with self._cv:
            cmd, cmd_t = self._cmd, self._cmd_t_ns
        return {"t_sim": self.t, "steps": self.steps, "x": pl.x, "y": pl.y, "theta": pl.theta,
                "v": pl.v, "omega": pl.omega, "u_left": cmd[0], "u_right": cmd[1],
                "cmd_age": math.inf if cmd_t is None else self.t - cmd_t * 1e-9,
                "lockstep_timeouts": self.lockstep_timeouts, "zero_input_steps": self.zero_input_steps,
                "skipped_steps": self.skipped_steps,
                "ignored_track_cmd": self.rejects.counts.get("track_cmd", 0)}

    def on_shutdown(self) -> None:
        self.stop()             # the final STALE "stopped" follows (nodes/base.py shutdown_node)

    def destroy_node(self):
        self.stop()          # never publish from the stepping thread on a destroyed node
        return super().destroy_node()


def main(args=None) -> int:
    return node_main(SimNode, sys.argv if args is None else args)


if __name__ == "__main__":
    sys.exit(main())
