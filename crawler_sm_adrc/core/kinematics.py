"""Dead reckoning and the track/body maps: the one home of the kinematics for measured velocities.

- :func:`unicycle_step`: the pose moved by a measured twist (paper eq. 1 with slip angle
  phi = 0): the sensor model's fused pose, the localisation filter's prediction and the wheel
  odometry of the CAN bridge use it (the plant integrates eq. 1 with its own slip inside its
  step).
- :func:`track_speeds_of_twist` / :func:`body_twist`: the track speeds of a body twist (eq. 3,
  no slip) and the body twist of two track speeds (eq. 3 inverted).
- :func:`track_commands` / :func:`channel_commands`: the two channels' commands mixed into the
  two tracks' and back (eq. 10).

Floats for one robot, arrays for a swarm.
"""

from __future__ import annotations

import math

import numpy as np


def unicycle_step(x, y, theta, v, omega, h):
    """The pose after ``h`` seconds at constant ``v`` (m/s) and ``omega`` (rad/s).

    Eq. 1 (``x' = v cos theta``, ``y' = v sin theta``, ``theta' = omega``) integrated exactly:
    the robot moves on an arc, its chord ``v h sinc(omega h / 2)`` long at the heading halfway
    through. Exact, so two steps of h/2 give one step of h. ``theta`` stays unwrapped.
    """
    half = 0.5 * omega * h
    course = theta + half
    if isinstance(course, np.ndarray) or isinstance(v, np.ndarray):
        chord = v * h * np.sinc(half / np.pi)          # numpy's sinc(x) = sin(pi x) / (pi x)
        return x + chord * np.cos(course), y + chord * np.sin(course), theta + 2.0 * half
    return unicycle_one(x, y, theta, v, omega, h)


def unicycle_one(x, y, theta, v, omega, h):
    """:func:`unicycle_step` for one robot (floats)."""
    half = 0.5 * omega * h
    course = theta + half
    chord = v * h * (math.sin(half) / half if abs(half) > 1e-4 else 1.0 - half * half / 6.0)
    return x + chord * math.cos(course), y + chord * math.sin(course), theta + 2.0 * half


def track_speeds_of_twist(v, omega, b):
    """(v_left, v_right) of a body twist ``v`` (m/s), ``omega`` (rad/s) on gauge ``b`` (m), without
    slip (what the encoders read): eq. 3, ``v_l = v - omega b/2``, ``v_r = v + omega b/2``."""
    d = 0.5 * b
    return v - omega * d, v + omega * d


def body_twist(v_left, v_right, b):
    """(v, omega) of track surface speeds ``v_left``, ``v_right`` (m/s) on gauge ``b`` (m).

    Eq. 3 inverted: ``v = (v_r + v_l) / 2``, ``omega = (v_r - v_l) / b``.
    """
    return 0.5 * (v_right + v_left), (v_right - v_left) / b


def track_commands(u_v, u_w):
    """(u_l, u_r) of the linear and angular channels' commands: eq. 10, ``u_l = u_v - u_w``,
    ``u_r = u_v + u_w``."""
    return u_v - u_w, u_v + u_w


def channel_commands(u_l, u_r):
    """(u_v, u_w) of two track commands: eq. 10 inverted, ``u_v = (u_r + u_l) / 2``,
    ``u_w = (u_r - u_l) / 2``."""
    return 0.5 * (u_r + u_l), 0.5 * (u_r - u_l)
