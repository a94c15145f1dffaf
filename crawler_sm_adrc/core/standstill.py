"""The controller's standstill rule: when a zero cmd_vel at rest holds the tracks at zero.

A zero cmd_vel (both components exactly 0, as guidance at the goal, Nav2 and teleop send)
first brakes the robot in closed loop. Once the robot is at rest (|v| below ``speed`` and
|omega| below ``yaw_rate``), mode 'zero' holds a zero command, the observers and integrals
reset once on entry, until the first non-zero cmd_vel; odometry noise at rest cannot toggle
it. Mode 'hold' never enters it: the loop stays closed on zero speed. Pure: the node applies
the transitions (reset, log).
"""

from __future__ import annotations

from typing import NamedTuple

MODES = ("zero", "hold")


class Standstill(NamedTuple):
    """What :func:`standstill` decided for one step."""

    held: bool            # this step's command is the held zero
    change: str | None    # None, 'entered' (reset the controller), or why it was left


def standstill(held: bool, v: float, omega: float, v_d: float, omega_d: float, mode: str,
               speed: float, yaw_rate: float) -> Standstill:
    """The standstill state of this step, from the last step's (``held``) and this step's
    measured (v, omega) and desired (v_d, omega_d) velocities."""
    if mode not in MODES:
        raise ValueError(f"standstill mode must be one of {MODES}, got {mode!r}")
    zero_cmd = v_d == 0.0 and omega_d == 0.0
    if held:
        if zero_cmd and mode == "zero":
            return Standstill(True, None)
        return Standstill(False, "standstill is 'hold'" if zero_cmd else "cmd_vel non-zero")
    if zero_cmd and mode == "zero" and abs(v) < speed and abs(omega) < yaw_rate:
        return Standstill(True, "entered")
    return Standstill(False, None)
