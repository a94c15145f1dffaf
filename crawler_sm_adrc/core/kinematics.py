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
