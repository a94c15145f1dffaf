"""Bags of open-loop excitations of the core's plant (identify.synthetic), written without ROS."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bagfixtures import TS, T, _time, header, labelled, odometry
from crawler_sm_adrc.trials.bagwrite import BagWriter, qos


def joints(t, vl, vr, il, ir) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](header=header(t, ""), name=["left_track", "right_track"],
                                          position=np.zeros(2), velocity=np.array([vl, vr]),
                                          effort=np.array([il, ir]))
    return TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def stamped_command(t, left, right) -> bytes:
    g = "geometry_msgs/msg/"
    msg = T[g + "Vector3Stamped"](header=header(t, ""), vector=T[g + "Vector3"](x=float(left), y=float(right), z=0.0))
    return TS.serialize_cdr(msg, g + "Vector3Stamped")


def parameter_event(t, node, **values) -> bytes:
    """A /parameter_events message declaring ``values`` (float, str or bool) of ``node``."""
    r = "rcl_interfaces/msg/"
    params = []
    for name, value in values.items():
        kind = {bool: 1, float: 3, str: 4}[type(value)]
        pv = T[r + "ParameterValue"](type=kind, bool_value=value if kind == 1 else False, integer_value=0,
                                     double_value=value if kind == 3 else 0.0,
                                     string_value=value if kind == 4 else "",
                                     byte_array_value=np.zeros(0, np.uint8), bool_array_value=np.zeros(0, bool),
                                     integer_array_value=np.zeros(0, np.int64),
                                     double_array_value=np.zeros(0), string_array_value=[])
        params.append(T[r + "Parameter"](name=name, value=pv))
    msg = T[r + "ParameterEvent"](stamp=_time(t), node=node, new_parameters=params, changed_parameters=[],
                                  deleted_parameters=[])
    return TS.serialize_cdr(msg, r + "ParameterEvent")


def write_bag(path, run, *, t0=50.0, truth=True, odom=True, commands=True, joint=True, every=1,
              cmd_lag=None, stamped=False, plain=True, received=None, sent=None, parameters=None,
              stamp_clock=None):
    """A bag of an ``open_loop_run`` result; stamps t0 + t, received at the same instant.

    ``cmd_lag``: per sample, how far into its period (s) the command of that period is computed
    and received (default 1 us), as a controller answering odometry on a loaded machine sends it.
    ``stamped`` adds track_cmd_stamped (stamped when computed), ``plain`` False leaves track_cmd
    out. ``received``: the recorder's clock, robot time (s) -> receive time (s) (default: the
    same clock). ``sent``: bool per sample, False where the controller missed the period (no
    command). ``parameters``: {node: {name: value}} declared on /parameter_events at the start.
    ``stamp_clock``: the clock track_cmd_stamped is stamped on (default: the robot's).
    """
    w = BagWriter(path, "mcap")
    c = {}
    rx = received or (lambda t: t)

    def topic(name, msgtype):
        if name not in c:
            c[name] = w.add_topic(name, msgtype, [qos()])
        return c[name]

    for node, values in (parameters or {}).items():
        w.write(topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent"), int(round(rx(t0) * 1e9)) - 1000,
                parameter_event(t0, node, **values))
    for k in range(0, len(run["t"]), every):
        tk = t0 + float(run["t"][k])
        ns = int(round(rx(tk) * 1e9))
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
        if commands and (sent is None or sent[k]):
            # the command of period k is computed just after that period's odometry
            lag = 1e-6 if cmd_lag is None else float(cmd_lag[k])
            t_rx = int(round(rx(tk + lag) * 1e9))
            if plain:
                w.write(topic("/track_cmd", "std_msgs/msg/Float64MultiArray"), t_rx,
                        labelled(("left", "right"), (run["u_left"][k], run["u_right"][k])))
            if stamped:
                w.write(topic("/track_cmd_stamped", "geometry_msgs/msg/Vector3Stamped"), t_rx,
                        stamped_command((stamp_clock or (lambda t: t))(tk + lag), run["u_left"][k],
                                        run["u_right"][k]))
    w.close()
    return Path(path)
