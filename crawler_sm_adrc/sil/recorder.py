"""The SIL's collector: a lean node that keeps in memory what the nodes publish, and ends the
run (:class:`SilCollector`; crawler_record's bag recorder is nodes/recorder_node.py)."""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.sil.config import SilConfig

_POSE = ("x", "y", "theta", "v", "omega")
#: What the recorder keeps, per result key: the column names (after 't').
COLUMNS = {
    "odom": _POSE,
    "ground_truth": _POSE,
    "cmd_vel": ("v_d", "omega_d"),
    "track_cmd": I.TRACK_LABELS,
    "tracking_error": I.TRACKING_ERROR_LABELS,
    "disturbance": I.DISTURBANCE_LABELS,
    "joint_states": ("v_left", "v_right", "i_left", "i_right"),
    "wheel_odom": _POSE,
}
#: Recorded in CAN mode only: what the simulated board applied, and sim_node's own dead reckoning.
CAN_COLUMNS = {
    "motor_input": I.TRACK_LABELS,
    "sim_wheel_odom": _POSE,
}
#: The topic of each result key.
TOPICS = {"odom": I.ODOM, "ground_truth": I.GROUND_TRUTH, "cmd_vel": I.CMD_VEL,
          "track_cmd": I.TRACK_CMD, "tracking_error": I.TRACKING_ERROR,
          "disturbance": I.DISTURBANCE, "joint_states": I.JOINT_STATES, "wheel_odom": I.WHEEL_ODOM}
#: sim_node's own dead reckoning in CAN mode (the bridge publishes wheel_odom then).
SIM_WHEEL_ODOM = "sim/wheel_odom"
CAN_TOPICS = {"motor_input": I.BOARD_MOTOR_INPUT, "sim_wheel_odom": SIM_WHEEL_ODOM}


class SilCollector:
    """A node that subscribes to what the nodes publish and decides when the run ends: as
    core/simulate.py ends one (its :class:`SimConfig`). The goal is the robot's own: guidance_node's
    "goal reached" on /diagnostics (its latch on the measured pose, which may stop a localisation
    error short of the true end); at rest or ``settle_time`` after it, the run is over. Left the
    path is the true pose's lateral error (ground_truth)."""

    def __init__(self, context, cfg: SilConfig, sim_config, guidance: GuidanceParams,
                 can: bool = False):
        # Lean: no parameter services, no rosout, no QoS-event handlers (each entity joins
        # every wait of the executor, and this node is pure overhead on the loop).
        self.node = Node("sil_recorder", context=context, start_parameter_services=False,
                         enable_rosout=False,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.columns = {**COLUMNS, **(CAN_COLUMNS if can else {})}
        self.topic_of = {**TOPICS, **(CAN_TOPICS if can else {})}
        self.rows: dict[str, list] = {k: [] for k in self.columns}
        self.cfg, self.sim_config = cfg, sim_config
        self.truth = Guidance(cfg.path, guidance)
        self._t_prev = self._t_first = None
        self.done_at = None
        self.finished = self.diverged = False
        on_message = {"odom": (Odometry, lambda m: self._odom("odom", m)),
                      "ground_truth": (Odometry, self._truth),
                      "cmd_vel": (TwistStamped, self._cmd_vel),
                      "joint_states": (JointState, self._joints),
                      "wheel_odom": (Odometry, lambda m: self._odom("wheel_odom", m)),
                      "sim_wheel_odom": (Odometry, lambda m: self._odom("sim_wheel_odom", m))}
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        for key, topic in self.topic_of.items():
            msg_type, callback = on_message.get(
                key, (Float64MultiArray, lambda m, k=key: self._array(k, m)))
            self.node.create_subscription(msg_type, topic, callback, qos, event_callbacks=quiet)
        self._goal_status = I.guidance_status_name(self.node.get_namespace())
        self.node.create_subscription(DiagnosticArray, I.DIAGNOSTICS, self._diagnostics, qos,
                                      event_callbacks=quiet)

    def _odom(self, key, msg) -> tuple:
        row = (I.stamp_seconds(msg.header.stamp),) + tuple(I.odom_state(msg))
        self.rows[key].append(row)
        return row

    def _truth(self, msg) -> None:
        t, x, y, theta, v, _ = self._odom("ground_truth", msg)
        if self.finished:
            return
        if self._t_first is None:
            self._t_first = t
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        e = self.truth.step(x, y, theta, v, max(dt, 0.0))
        c = self.sim_config
        # The end of a run, as core/simulate.py decides it.
        if not math.isfinite(e.lateral) or abs(e.lateral) > c.diverge_distance:
            self.diverged = self.finished = True
        if self.done_at is not None and (abs(v) < c.stop_speed or t - self.done_at >= c.settle_time):
            self.finished = True
        if t - self._t_first >= c.t_max:
            self.finished = True

    def _diagnostics(self, msg) -> None:
        if self.done_at is not None:
            return
        for status in msg.status:
            if status.name == self._goal_status and status.message == I.GOAL_REACHED:
                self.done_at = I.stamp_seconds(msg.header.stamp)   # guidance_node's sim time

    def _cmd_vel(self, msg) -> None:
        self.rows["cmd_vel"].append((I.stamp_seconds(msg.header.stamp), msg.twist.linear.x,
                                     msg.twist.angular.z))

    def _array(self, key, msg) -> None:
        # Unstamped: the recorder's sim clock at receipt.
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.rows[key].append((now, *msg.data))

    def _joints(self, msg) -> None:
        self.rows["joint_states"].append((I.stamp_seconds(msg.header.stamp), *msg.velocity,
                                          *msg.effort))

    def matched(self, unpublished=()) -> bool:
        """Every recorded topic has a publisher (but the result keys in ``unpublished``: topics
        no node of the run publishes)."""
        return all(self.node.count_publishers(t) > 0 for k, t in self.topic_of.items() if k not in unpublished)

    def arrays(self, origin: float = 0.0) -> dict[str, dict[str, np.ndarray]]:
        """Columns per result key, times in s since ``origin`` (the sim's first step)."""
        out = {}
        for key, cols in self.columns.items():
            width = 1 + len(cols)
            rows = [r for r in self.rows[key] if len(r) == width]
            a = np.asarray(rows, dtype=float).reshape(-1, width)
            order = np.argsort(a[:, 0], kind="stable")
            a = a[order]
            out[key] = {"t": a[:, 0] - origin, **{c: a[:, i + 1] for i, c in enumerate(cols)}}
        return out

    def close(self) -> None:
        self.node.destroy_node()
