"""Bags of open-loop excitations of the core's plant (identify.synthetic), written without ROS."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "trials"))
from bagfixtures import TS, T, header, labelled, odometry  # noqa: E402

from crawler_sm_adrc.trials.bagwrite import BagWriter, qos  # noqa: E402


def joints(t, vl, vr, il, ir) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](header=header(t, ""), name=["left_track", "right_track"],
                                          position=np.zeros(2), velocity=np.array([vl, vr]),
                                          effort=np.array([il, ir]))
    return TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def write_bag(path, run, *, t0=50.0, truth=True, odom=True, commands=True, joint=True, every=1,
              cmd_lag=None):
    """A bag of an ``open_loop_run`` result; stamps t0 + t, received at the same instant.

    ``cmd_lag``: per sample, how far into its period (s) the command of that period is received
    (default 1 us), as a controller answering odometry on a loaded machine sends it.
    """
    w = BagWriter(path, "mcap")
    c = {}

    def topic(name, msgtype):
        if name not in c:
            c[name] = w.add_topic(name, msgtype, [qos()])
        return c[name]

    for k in range(0, len(run["t"]), every):
        tk = t0 + float(run["t"][k])
        ns = int(round(tk * 1e9))
        if truth:
            w.write(topic("/ground_truth", "nav_msgs/msg/Odometry"), ns,
                    odometry(tk, run["x"][k], run["y"][k], run["theta"][k], run["v"][k], run["omega"][k]))
        if odom:
            w.write(topic("/odom", "nav_msgs/msg/Odometry"), ns,
                    odometry(tk, run["x"][k], run["y"][k], run["theta"][k], run["v_meas"][k],
                             run["omega_meas"][k]))
        if joint:
            w.write(topic("/joint_states", "sensor_msgs/msg/JointState"), ns,
                    joints(tk, run["v_left"][k], run["v_right"][k], run["i_left"][k], run["i_right"][k]))
        if commands:
            # the command of period k is sent just after that period's odometry
            lag = 1000 if cmd_lag is None else int(round(cmd_lag[k] * 1e9))
            w.write(topic("/track_cmd", "std_msgs/msg/Float64MultiArray"), ns + lag,
                    labelled(("left", "right"), (run["u_left"][k], run["u_right"][k])))
    w.close()
    return Path(path)
