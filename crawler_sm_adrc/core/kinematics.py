"""Dead reckoning: the pose moved by a measured twist (paper eq. 1 with slip angle phi = 0).

The one copy of the kinematics for measured velocities: the sensor model's fused pose and the
localisation filter's prediction both use it (the plant integrates eq. 1 with its own slip
inside its step). Floats for one robot, arrays for a swarm.
"""

from __future__ import annotations

import math

import numpy as np


def unicycle_step(x, y, theta, v, omega, h):
    """The pose after ``h`` seconds at constant ``v`` (m/s) and ``omega`` (rad/s).

    Eq. 1 (``x' = v cos theta``, ``y' = v sin theta``, ``theta' = omega``) by the midpoint rule:
    the heading of the chord is the heading halfway through the step. ``theta`` stays unwrapped.
    """
    course = theta + 0.5 * omega * h
    if isinstance(course, np.ndarray):
        return x + v * h * np.cos(course), y + v * h * np.sin(course), theta + omega * h
    return x + v * h * math.cos(course), y + v * h * math.sin(course), theta + omega * h
