"""Guidance's answer to a starved controller: slow down, then stop, and come back with hysteresis.

The controller reports the share of its control periods it missed over its window
(core/control_clock.py; ``controller/timing``). A controller that misses periods acts on older
measurements and integrates over longer steps: at the path's speed the robot swings. Guidance
then lowers its speed:

- ``nominal``: missed share at most ``slow_share``: the cruise speed v0 as set;
- ``slow``: above ``slow_share``: v0 scaled by the achieved share of periods (``rate_share``,
  1 - missed share), so the robot covers about the same distance per control step as at the
  full rate; the reference point moves at the scaled v0 too;
- ``stop``: above ``stop_share``: zero cmd_vel (the reference point waits).

A level is left once the share falls ``recover_margin`` below its threshold (hysteresis: a share
near a threshold does not toggle the speed every report). Missing timing never slows or stops
the robot: guidance may drive another velocity controller (Nav2's, a teleop's), which publishes
none. Timing older than ``timing_timeout`` is treated as missing (level ``timing stale``, full
speed, and the levels start afresh at the next report). Pure: times are the caller's seconds.
"""

from __future__ import annotations

import dataclasses
import math

from .params import positive, spec

NOMINAL, SLOW, STOP = "nominal", "slow", "stop"
NO_TIMING, TIMING_STALE = "no timing", "timing stale"


@dataclasses.dataclass(frozen=True)
class DegradationParams:
    """When guidance slows down or stops for a controller that misses its periods."""

    slow_share: float = spec(0.1, lo=0.0, lo_open=True, hi=1.0, doc="missed share of the "
                             "controller's periods (over its timing_window) above which v0 is "
                             "scaled by the achieved share of periods (1 = never)")
    stop_share: float = spec(0.4, lo=0.0, lo_open=True, hi=1.0, doc="missed share above which "
                             "guidance commands zero (>= slow_share; 1 = never)")
    recover_margin: float = spec(0.05, lo=0.0, hi=0.5, doc="hysteresis: a level is left once the "
                                 "missed share is this far below its threshold")
    timing_timeout: float = positive(1.0, unit="s", doc="controller/timing older than this counts "
                                     "as missing: full speed (another velocity controller may "
                                     "drive the robot)")

    def __post_init__(self):
        if self.stop_share < self.slow_share:
            raise ValueError(f"stop_share ({self.stop_share}) must be >= slow_share "
                             f"({self.slow_share})")
        if self.recover_margin >= self.slow_share:
            raise ValueError(f"recover_margin ({self.recover_margin}) must be below slow_share "
                             f"({self.slow_share})")


def next_level(level: str, missed_share: float, p: DegradationParams) -> str:
    """The level after a report of ``missed_share``, from ``level`` (NOMINAL, SLOW or STOP)."""
    if missed_share > p.stop_share:
        return STOP
    if level == STOP and missed_share > p.stop_share - p.recover_margin:
        return STOP
    if missed_share > p.slow_share:
        return SLOW
    if level in (SLOW, STOP) and missed_share > p.slow_share - p.recover_margin:
        return SLOW
    return NOMINAL


class Degradation:
    """The level and speed scale from the controller's timing reports (``report``)."""

    def __init__(self, params: DegradationParams | None = None):
        self.params = params if params is not None else DegradationParams()
        self._level = NOMINAL
        self._t: float | None = None
        self.rate_share, self.missed_share = 1.0, 0.0
        self.reports = 0

    def report(self, t: float, rate_share: float, missed_share: float) -> None:
        """A timing report received at time ``t`` (s): shares in [0, 1]."""
        for name, x in (("rate_share", rate_share), ("missed_share", missed_share)):
            if not (math.isfinite(x) and 0.0 <= x <= 1.0):
                raise ValueError(f"controller timing: {name} must be in [0, 1], got {x!r}")
        if self.level(t) == TIMING_STALE:
            self._level = NOMINAL         # afresh after a gap in the reports
        self._t = float(t)
        self.rate_share, self.missed_share = float(rate_share), float(missed_share)
        self._level = next_level(self._level, self.missed_share, self.params)
        self.reports += 1

    def level(self, t: float) -> str:
        """NOMINAL, SLOW, STOP, or NO_TIMING / TIMING_STALE (both: full speed) at time ``t``."""
        if self._t is None:
            return NO_TIMING
        if not 0.0 <= t - self._t <= self.params.timing_timeout:
            return TIMING_STALE           # (a clock that went back counts as stale too)
        return self._level

    def speed_scale(self, t: float) -> float:
        """The factor on v0 at time ``t``: 1, the achieved share of periods (SLOW), or 0 (STOP)."""
        level = self.level(t)
        if level == SLOW:
            return self.rate_share
        return 0.0 if level == STOP else 1.0
