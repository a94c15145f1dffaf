"""The package's ROS interface in one place, without rclpy: names, labels, frames, conversions.

Nodes, the SIL, the recorder and the report import the names from here, so a topic or a label is
written once. Everything here works on plain values and on any message object with the ROS
field names (rclpy's messages and the ``rosbags`` ones alike), so the offline tools use it too.
"""

from __future__ import annotations

import math
from typing import Sequence


# --------------------------------------------------------------------------------------------
# Topics (relative names: a namespace or remap moves them all)

PATH = "path"
ODOM = "odom"
GROUND_TRUTH = "ground_truth"
CMD_VEL = "cmd_vel"
TRACK_CMD = "track_cmd"
#: ``track_cmd`` with the time it was computed: geometry_msgs/Vector3Stamped, x = left, y = right
#: (z unused), header.stamp = the control step's time on the publishing node's clock.
TRACK_CMD_STAMPED = "track_cmd_stamped"
JOINT_STATES = "joint_states"
WHEEL_ODOM = "wheel_odom"
TRACKING_ERROR = "guidance/tracking_error"
DISTURBANCE = "controller/disturbance"
#: controller_node's timing: the share of its periods stepped / missed over its timing_window
TIMING = "controller/timing"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
PARAMETER_EVENTS = "/parameter_events"
#: The simulated M8 board's side of the bridge (SIL with ``sim_board``): what it applied, and
#: the encoder readings it turns into feedback frames.
BOARD_MOTOR_INPUT = "m8_board/motor_input"
BOARD_ENCODERS = "m8_board/encoders"

# --------------------------------------------------------------------------------------------
# Labels of the labelled Float64MultiArray topics, and names shared with the core

#: ``track_cmd`` and ``m8_board/motor_input``; also the CAN board's sides.
TRACK_LABELS = ("left", "right")
#: The two control channels (v, omega): gain files, ``controller/disturbance``, tuning.
CHANNELS = ("linear", "angular")
DISTURBANCE_LABELS = CHANNELS
TRACKING_ERROR_LABELS = ("lateral", "longitudinal", "heading", "progress")
TIMING_LABELS = ("rate_share", "missed_share")
#: ``joint_states`` names, in TRACK_LABELS order.
JOINTS = ("left_track", "right_track")

# --------------------------------------------------------------------------------------------
# The robot's own end of a run: guidance_node's status on /diagnostics

#: guidance_node's diagnostics message once its goal latch (on the measured pose) has fired. The
#: one rule that ends a trial: sim_node's end_at_goal, the SIL's collector, the bag report and
#: crawler_identify --validate all take the run's end from it (core/simulate.py from the same latch).
GOAL_REACHED = "goal reached"


def guidance_status_name(namespace: str = "") -> str:
    """The DiagnosticStatus name of guidance_node in ``namespace`` (its fully qualified name
    without the leading '/', as nodes/diagnostics.py names a node's status)."""
    return (namespace.rstrip("/") + "/guidance_node").lstrip("/")


# --------------------------------------------------------------------------------------------
# Frames (defaults of the nodes' odom_frame / base_frame parameters)

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"


# --------------------------------------------------------------------------------------------
# Labelled arrays

def pack_labelled(labels: Sequence[str], values: Sequence[float]) -> tuple[list[str], list[float]]:
    """(labels, values as floats) for a labelled array; a length mismatch is a ValueError."""
    if len(labels) != len(values):
        raise ValueError(f"{len(values)} values for {len(labels)} labels {list(labels)}")
    return list(labels), [float(v) for v in values]


def unpack_labelled(given: Sequence[str], data: Sequence[float], labels: Sequence[str]) -> list[float]:
    """The values of ``labels`` from an array: by label if every element is labelled, else by
    position (then the lengths must match). ValueError naming what is wrong otherwise."""
    data, given = [float(v) for v in data], list(given)
    if len(given) == len(data) and all(given):
        missing = [lab for lab in labels if lab not in given]
        if missing:
            raise ValueError(f"array labelled {given} lacks {missing}")
        return [data[given.index(lab)] for lab in labels]
    if len(data) != len(labels):
        raise ValueError(f"expected {len(labels)} values {list(labels)}, got {len(data)}")
    return data


def unpack_array(msg, labels: Sequence[str]) -> list[float]:
    """:func:`unpack_labelled` of a Float64MultiArray (one layout dimension per element)."""
    return unpack_labelled([d.label for d in msg.layout.dim], msg.data, labels)


# --------------------------------------------------------------------------------------------
# Poses

def yaw_from_quaternion(q) -> float:
    """Yaw [rad] of a quaternion with fields x, y, z, w (z rotation of a roll-pitch-yaw frame)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def odom_state(msg) -> tuple[float, float, float, float, float]:
    """(x, y, theta, v, omega) of a nav_msgs/Odometry: pose in its frame, body-frame twist."""
    p, t = msg.pose.pose, msg.twist.twist
    return (p.position.x, p.position.y, yaw_from_quaternion(p.orientation),
            t.linear.x, t.angular.z)


def stamp_seconds(stamp) -> float:
    """A builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9
