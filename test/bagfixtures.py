"""Bags written directly with the package's BagWriter (no ROS): runs of the core simulator,
and hand-made message streams, serialized with rosbags' typestore."""

from __future__ import annotations

import math

import numpy as np
from rosbags.typesys import Stores, get_typestore

from crawler_sm_adrc.trials.bagwrite import BagWriter, qos

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _time(t: float):
    sec = math.floor(t)
    return T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 10**9)


def header(t: float, frame: str = "map"):
    return T["std_msgs/msg/Header"](stamp=_time(t), frame_id=frame)


def odometry(t, x, y, theta, v=0.0, omega=0.0) -> bytes:
    g = "geometry_msgs/msg/"
    msg = T["nav_msgs/msg/Odometry"](
        header=header(t), child_frame_id="base_link",
        pose=T[g + "PoseWithCovariance"](
            pose=T[g + "Pose"](position=T[g + "Point"](x=float(x), y=float(y), z=0.0),
                               orientation=T[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2),
                                                              w=math.cos(theta / 2))),
            covariance=np.zeros(36)),
        twist=T[g + "TwistWithCovariance"](
            twist=T[g + "Twist"](linear=T[g + "Vector3"](x=float(v), y=0.0, z=0.0),
                                 angular=T[g + "Vector3"](x=0.0, y=0.0, z=float(omega))),
            covariance=np.zeros(36)))
    return TS.serialize_cdr(msg, "nav_msgs/msg/Odometry")


def labelled(labels, values) -> bytes:
    dims = [T["std_msgs/msg/MultiArrayDimension"](label=k, size=1, stride=1) for k in labels]
    msg = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0),
        data=np.asarray(values, dtype=float))
    return TS.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray")


def joint_states(t, v_left, v_right) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](header=header(t, ""), name=["left_track", "right_track"],
                                          position=np.zeros(2), velocity=np.array([v_left, v_right]),
                                          effort=np.zeros(2))
    return TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def path_msg(t, points) -> bytes:
    g = "geometry_msgs/msg/"
    poses = [T[g + "PoseStamped"](header=header(t), pose=T[g + "Pose"](
        position=T[g + "Point"](x=float(px), y=float(py), z=0.0),
        orientation=T[g + "Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))) for px, py in points]
    return TS.serialize_cdr(T["nav_msgs/msg/Path"](header=header(t), poses=poses), "nav_msgs/msg/Path")


def diagnostics(t, name, level, message, values=None) -> bytes:
    d = "diagnostic_msgs/msg/"
    kvs = [T[d + "KeyValue"](key=str(k), value=str(v)) for k, v in (values or {}).items()]
    st = T[d + "DiagnosticStatus"](level=level, name=name, message=message, hardware_id="",
                                   values=kvs)
    return TS.serialize_cdr(T[d + "DiagnosticArray"](header=header(t, ""), status=[st]),
                            d + "DiagnosticArray")


def write_sim_bag(path, result, waypoints=None, *, storage="mcap", truth=True, odom=True,
                  extras=True, t0=100.0, every=1, close=True, missed=(), missed_before=0,
                  **writer_kw):
    """A bag of a ``simulate.run`` result: ground_truth (true pose) and odom (measured) at
    every ``every``-th control period, stamps ``t0 + t``, received at the same instant; the
    path (``waypoints``) latched at the start; tracks, commands, disturbance, diagnostics
    (guidance_node's, and controller_node's with its cumulative missed_steps / steps, as the
    node counts them: ``missed`` the control periods it missed, ``missed_before`` those
    missed before the bag)."""
    missed = np.sort(np.asarray(missed, dtype=int))
    w = BagWriter(path, storage, **writer_kw)
    s, t = result.series, result.t
    c = {}
    rel = [qos()]

    def topic(name, msgtype, q=rel):
        if name not in c:
            c[name] = w.add_topic(name, msgtype, q)
        return c[name]

    ns = lambda tt: int(round(tt * 1e9))  # noqa: E731
    # guidance_node's "goal reached": the run's own goal latch (the measured pose's), if it fired
    goal = getattr(result, "goal_time", None)
    goal_k = None if goal is None else int(np.searchsorted(t, goal))
    if waypoints is not None:
        w.write(topic("/path", "nav_msgs/msg/Path", [qos(durability="transient_local", depth=1)]),
                ns(t0 - 0.5), path_msg(t0 - 0.5, waypoints))
    for k in range(0, len(t), every):
        tk = t0 + float(t[k])
        if truth:
            w.write(topic("/ground_truth", "nav_msgs/msg/Odometry"), ns(tk),
                    odometry(tk, s["x"][k], s["y"][k], s["theta"][k], s["v"][k], s["omega"][k]))
        if odom:
            w.write(topic("/odom", "nav_msgs/msg/Odometry"), ns(tk),
                    odometry(tk, s["x_meas"][k], s["y_meas"][k], s["theta_meas"][k], s["v_meas"][k]))
        if extras:
            w.write(topic("/joint_states", "sensor_msgs/msg/JointState"), ns(tk),
                    joint_states(tk, s["v_left"][k], s["v_right"][k]))
            w.write(topic("/track_cmd", "std_msgs/msg/Float64MultiArray"), ns(tk),
                    labelled(("left", "right"), (s["u_left"][k], s["u_right"][k])))
            w.write(topic("/controller/disturbance", "std_msgs/msg/Float64MultiArray"), ns(tk),
                    labelled(("linear", "angular"), (s["z3_v"][k], s["z3_w"][k])))
            at_goal = goal_k is not None and k >= goal_k
            if k % 100 == 0 or k == goal_k:      # every second, and at once on the goal
                level = 0 if abs(s["lateral"][k]) < 0.1 else 1
                w.write(topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"), ns(tk),
                        diagnostics(tk, "guidance_node", level, "goal reached" if at_goal else "tracking"))
            if k % 100 == 0:
                n_missed = int(np.searchsorted(missed, k, side="right"))
                late = bool(np.any((missed <= k) & (missed > k - 100)))
                w.write(topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"), ns(tk),
                        diagnostics(tk, "controller_node", 1 if late else 0,
                                    "running, deadline missed" if late else "running",
                                    {"steps": 1000 + k + 1 - n_missed,
                                     "missed_steps": missed_before + n_missed}))
    if close:
        w.close()
    return w
