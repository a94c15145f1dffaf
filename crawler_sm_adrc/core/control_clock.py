"""The control period's timing rule: which event takes a period's step, and what time it integrates.

A controller on a timer at period T has a grid of ticks, t_k = t_0 + k T (the timer's own grid:
rcl keeps it, skipping the ticks a late callback missed). Each grid point k is one control
period, and it gets at most one step:

- at its tick, or
- earlier, when the odometry that is the period's measurement arrives (``sync_to_odom``): an
  odom stamped within half a period of t_k (the second half of the period before the tick, or
  just at the tick, as a lock-step simulation stamps it), while k is the period after the last
  one stepped. The step is then taken on the odom at once, and the tick passes.

The stamp decides, not the node's clock: a lock-step simulation's odom of step k arrives before
its /clock of k, and may even come before the /clock of k - 1 (odom then leads the node's
clock by up to two periods; a stamp further ahead is a skewed clock and never steps). Odom
stamped in the first half of a period waits for the tick (its period's step was taken at the
last tick); odom stamped over a period before the node's clock (it queued up behind a stall)
never takes a step (counted in ``queued_odom``); odom never skips a period (after a stall the
tick steps). So odom can move a period's step earlier, never add one: steps per second are the
timer's rate wherever no period is missed.

A period whose tick and odom both came too late (the next step falls in a later period) is
missed: counted, and the next step integrates the time that passed on the grid, ``g T`` for a
gap of ``g`` periods, bounded by ``max_step_periods`` (``dt`` in :class:`ControlStep`; None for
one period, the controller's configured step, so a run without a missed period computes
exactly what it did with a fixed step). A gap over ``jump_periods``, or a grid point before the
last one, is a clock jump (sim time restarted, a bag looping, a time source switched): counted
in ``clock_jumps``, the step is one period, nothing missed, the window starts afresh.

The share of periods missed over the last ``window`` periods (``missed_share``) is what the
controller reports on ``controller/timing`` (core/degradation.py says what guidance does with
it). Pure: times are integer nanoseconds given by the caller; no clock is read here.
"""

from __future__ import annotations

import collections
from typing import NamedTuple


class ControlStep(NamedTuple):
    """One control step: the period it belongs to and the time it integrates."""

    slot: int            # ns: the grid time of the period's tick
    dt: float | None     # s the step integrates; None: one period (the configured step)
    missed: int          # periods since the last step that got no step
    source: str          # 'tick' or 'odom'


class ControlClock:
    """The grid, the last period stepped and the counts of one controller's steps."""

    def __init__(self, period_ns: int, *, max_step_periods: int = 5, window: int = 100,
                 jump_periods: int = 100):
        period_ns, window = int(period_ns), int(window)
        if period_ns <= 0:
            raise ValueError(f"ControlClock: period_ns must be > 0, got {period_ns}")
        if not 1 <= int(max_step_periods) <= int(jump_periods):
            raise ValueError(f"ControlClock: need 1 <= max_step_periods ({max_step_periods}) <= "
                             f"jump_periods ({jump_periods})")
        if window < 1:
            raise ValueError(f"ControlClock: window must be >= 1 period, got {window}")
        self.period_ns = period_ns
        self.max_step_periods, self.jump_periods = int(max_step_periods), int(jump_periods)
        self._anchor: int | None = None     # a grid point: every slot is anchor + k T
        self.last_slot: int | None = None   # the period last stepped
        self.steps = self.tick_steps = self.odom_steps = 0
        self.missed_periods = self.late_steps = self.clock_jumps = self.queued_odom = 0
        self._window = collections.deque(maxlen=window)   # 1 per missed period, 0 per step
        self._window_missed = 0

    # -- the share of periods missed lately
    @property
    def missed_share(self) -> float:
        """Periods missed over the last ``window`` periods (those seen so far at the start)."""
        return self._window_missed / len(self._window) if self._window else 0.0

    @property
    def rate_share(self) -> float:
        """Periods stepped over the last ``window`` periods: the achieved rate / the timer's."""
        return 1.0 - self.missed_share

    def _record(self, missed: int) -> None:
        w = self._window
        for flag in (1,) * min(missed, w.maxlen) + (0,):
            if len(w) == w.maxlen:
                self._window_missed -= w[0]
            w.append(flag)
            self._window_missed += flag

    # -- the grid
    def _snap(self, t: int) -> int:
        """``t`` (a grid time as the timer reports it, to rounding) on the grid; a point off
        the grid (a time source switched, rcl re-anchored after a backward jump) re-anchors."""
        T = self.period_ns
        if self._anchor is not None:
            k = (t - self._anchor + T // 2) // T
            g = self._anchor + k * T
            if abs(t - g) <= T // 4:
                return g
        self._anchor = t
        return t

    def _take(self, slot: int, source: str) -> ControlStep:
        last, self.last_slot = self.last_slot, slot
        gap = None if last is None else (slot - last) // self.period_ns
        if gap is None or gap < 1 or gap > self.jump_periods:
            if gap is not None:
                self.clock_jumps += 1
                self._window.clear()
                self._window_missed = 0
            gap = 1
        missed = gap - 1
        dt = None if gap == 1 else min(gap, self.max_step_periods) * self.period_ns * 1e-9
        self.steps += 1
        if missed:
            self.late_steps += 1
            self.missed_periods += missed
        self._record(missed)
        if source == "odom":
            self.odom_steps += 1
        else:
            self.tick_steps += 1
        return ControlStep(slot, dt, missed, source)

    # -- events
    def on_tick(self, grid_ns: int, now_ns: int) -> ControlStep | None:
        """The timer fired at ``now_ns``, ``grid_ns`` the grid point it reports (which places
        the grid): the step of the period ``now_ns`` is in, or None when it was stepped already.
        The node's clock decides the period, not the count of callbacks (an executor may run a
        timer's callback twice for one tick). Odom leads the clock by two periods at most, so
        a clock more than two periods before the last step went back (a jump)."""
        now, T = int(now_ns), self.period_ns
        self._snap(int(grid_ns))
        slot = self._anchor + (now - self._anchor) // T * T
        last = self.last_slot
        if last is not None and slot <= last and now >= last - 2 * T:
            return None
        return self._take(slot, "tick")

    def on_odom(self, stamp_ns: int, next_tick_ns: int, now_ns: int) -> ControlStep | None:
        """An odom stamped ``stamp_ns`` arrived at ``now_ns`` (the timer's next tick due at
        ``next_tick_ns``, which places the grid): the step of the period after the last one
        stepped when the odom is that period's measurement, else None (a tick steps)."""
        stamp, now, T = int(stamp_ns), int(now_ns), self.period_ns
        if stamp < now - T:
            self.queued_odom += 1             # over a period old: it queued up behind a stall
            return None
        self._snap(int(next_tick_ns))
        k = (stamp - self._anchor + T // 2) // T          # the tick nearest to the stamp
        slot = self._snap(self._anchor + k * T)
        if self.last_slot is None or slot != self.last_slot + T or stamp > now + 2 * T:
            return None                       # not the next period's, or a skewed clock
        return self._take(slot, "odom")
