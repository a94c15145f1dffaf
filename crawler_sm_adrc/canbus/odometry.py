"""Wheel odometry: dead reckoning of the pose from the two measured track speeds.

Kinematics eq. 1 with the slip angle set to zero (track encoders cannot see slip):
``v = (v_r + v_l)/2``, ``omega = (v_r - v_l)/b``, ``x' = v cos(theta)``, ``y' = v sin(theta)``,
``theta' = omega``, integrated exactly over each interval for speeds held constant in it (an arc).
"""

from __future__ import annotations

import math

from crawler_sm_adrc.core.kinematics import body_twist, unicycle_one


class DeadReckoning:
    """Pose (x, y, theta) and twist (v, omega) from track speeds; ``b`` is the track gauge in m."""

    def __init__(self, track_gauge: float):
        if not (isinstance(track_gauge, (int, float)) and math.isfinite(track_gauge) and track_gauge > 0):
            raise ValueError(f"track_gauge must be a positive number of metres, got {track_gauge!r}")
        self.b = float(track_gauge)
        self.reset()

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        self.x, self.y, self.theta = float(x), float(y), float(theta)
        self.v = self.omega = 0.0

    def set_speeds(self, v_left: float, v_right: float) -> None:
        """The twist for track speeds (m/s), without moving the pose."""
        self.v, self.omega = body_twist(v_left, v_right, self.b)

    def step(self, v_left: float, v_right: float, dt: float) -> None:
        """Advance the pose by ``dt`` seconds at constant track speeds ``v_left``, ``v_right``."""
        self.set_speeds(v_left, v_right)
        x, y, th = unicycle_one(self.x, self.y, self.theta, self.v, self.omega, dt)  # an arc
        self.x, self.y = x, y
        self.theta = math.atan2(math.sin(th), math.cos(th))
