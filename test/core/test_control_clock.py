"""The control period's timing rule (core/control_clock.py) against the timer rcl really runs.

Each scenario drives a :class:`ControlClock` the way controller_node does: an rcl timer (its
grid kept, late ticks skipped, re-anchored after a backward jump) reports each tick's grid time,
and odom arrives with its stamp while the node's clock reads what its last /clock said. The
checks: one step per period of the grid whatever the odometry does, steps per second within
1 % of the rate where no period is missed, a missed period counted once and integrated by the
next step, a clock jump counted as one.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import Phase, given, settings, strategies as st

from crawler_sm_adrc.core.control_clock import ControlClock

T = 10_000_000          # ns: 100 Hz
MS = 1_000_000


class RclTimer:
    """rcl_timer's arithmetic: the next call moves by one period per call, and by as many more
    as the call was late (so the grid is kept); a backward clock jump past the last call
    re-anchors it one period after the new time."""

    def __init__(self, created_at: int, period: int = T):
        self.period, self.next_call, self.last_call = period, created_at + period, created_at

    def ready(self, now: int) -> bool:
        return now >= self.next_call

    def call(self, now: int) -> int:
        """rcl_timer_call, then what the node computes: now + time_until_next_call - period."""
        self.last_call = now
        self.next_call += self.period
        if self.next_call < now:
            self.next_call += (1 + (now - self.next_call - 1) // self.period) * self.period
        return self.next_call - self.period

    def jumped_back(self, now: int) -> None:
        if now < self.last_call:
            self.next_call, self.last_call = now + self.period, now


def run(duration: int, odoms, *, clock=lambda w: w, resolution: int = MS // 4, stalls=(),
        sync=True, tick_latency=lambda k: 0, start: int = 0):
    """An executor on wall time ``w`` (ns), every ``resolution``: the node clock reads
    ``clock(w)``; ``odoms`` are (arrival wall time, stamp); the timer's k-th tick is taken
    ``tick_latency(k)`` after it is ready; nothing is taken inside a stall [a, b). Returns the
    ControlClock and the steps as (wall time, step)."""
    cc = ControlClock(T)
    timer = RclTimer(clock(start))
    odoms = sorted(odoms)
    i, ticks, ready_at, steps = 0, 0, None, []
    for w in range(start, start + duration, resolution):
        if any(a <= w < b for a, b in stalls):
            continue
        now = clock(w)
        while i < len(odoms) and odoms[i][0] <= w:
            if sync:
                s = cc.on_odom(odoms[i][1], timer.next_call, now)
                if s is not None:
                    steps.append((w, s))
            i += 1
        if timer.ready(now):
            ready_at = w if ready_at is None else ready_at
            if w - ready_at >= tick_latency(ticks):
                s = cc.on_tick(timer.call(now), now)
                ticks, ready_at = ticks + 1, None
                if s is not None:
                    steps.append((w, s))
    return cc, steps


def one_per_period(steps):
    """Every period of the grid from the first step to the last got exactly one step."""
    slots = [s.slot for _, s in steps]
    assert slots == sorted(set(slots)), "a period stepped twice, or out of order"
    assert all(b - a == T for a, b in zip(slots, slots[1:])), "a period without a step"


def rate_error(steps) -> float:
    """Steps per second of the grid's time, relative to the rate: 0 is exact."""
    span = steps[-1][1].slot - steps[0][1].slot
    return (len(steps) - 1) / (span / T) - 1.0


@settings(max_examples=40, deadline=None)
@given(phase=st.floats(0.3, 0.7), jitter=st.floats(0.0, 0.15), latency=st.integers(0, 2 * MS),
       seed=st.integers(0, 2**16))
def test_odom_phase_03_to_07_with_jitter_one_step_per_period(phase, jitter, latency, seed):
    rnd = random.Random(seed)
    odoms = []
    for k in range(1, 200):
        stamp = k * T + int((phase + rnd.uniform(-jitter, jitter)) * T)
        odoms.append((stamp + latency, stamp))
    cc, steps = run(200 * T, odoms, tick_latency=lambda k: rnd.choice((0, 0, MS, 3 * MS)))
    one_per_period(steps)
    assert cc.missed_periods == 0 and abs(rate_error(steps)) < 0.01
    assert all(s.dt is None for _, s in steps)
    if phase - jitter > 0.5:       # every odom in the second half: odom takes every step
        assert cc.odom_steps >= len(steps) - 2


@pytest.mark.parametrize("phase, steps_on", [(0.3, "tick"), (0.7, "odom")])
def test_odom_in_the_first_half_waits_for_the_tick_the_second_half_steps_at_once(phase,
                                                                                  steps_on):
    odoms = [(k * T + int(phase * T), k * T + int(phase * T)) for k in range(1, 100)]
    cc, steps = run(100 * T, odoms)
    one_per_period(steps)
    sources = [s.source for _, s in steps[2:]]
    assert set(sources) == {steps_on}
    if steps_on == "odom":         # answered at its arrival: 0.3 T before the tick
        assert all(w == k * T + int(phase * T) for w, s in steps[2:] for k in [s.slot // T - 1])


@pytest.mark.parametrize("delay", [0.6, 1.5, 3.2])
def test_late_odom_never_adds_a_step(delay):
    """Odom that comes after its tick (delay in periods after its stamp in the 2nd half)."""
    odoms = [(k * T + int((0.6 + delay) * T), k * T + int(0.6 * T)) for k in range(1, 150)]
    cc, steps = run(150 * T, odoms)
    one_per_period(steps)
    assert cc.missed_periods == 0 and cc.odom_steps == 0 and abs(rate_error(steps)) < 0.01
    assert (cc.queued_odom > 100) == (delay > 1.0)


@pytest.mark.parametrize("skew", [1.6, 2.5, 40.0])
def test_early_odom_from_a_skewed_clock_never_steps(skew):
    """Odom stamped well ahead of the node's clock (another clock): the ticks step."""
    odoms = [(k * T + 3 * MS, k * T + 3 * MS + int(skew * T)) for k in range(1, 150)]
    cc, steps = run(150 * T, odoms)
    one_per_period(steps)
    assert cc.odom_steps == 0 and cc.missed_periods == 0 and abs(rate_error(steps)) < 0.01


@settings(max_examples=25, deadline=None)
@given(odom_offset=st.sampled_from([0, 5 * MS]), clock_lag=st.sampled_from([0, MS // 4, MS]),
       odom_lag=st.sampled_from([0, MS // 4, 2 * MS]))
def test_coarse_sim_clock_5ms_steps_at_twice_real_time(odom_offset, clock_lag, odom_lag):
    """/clock in 5 ms steps at 2x real time (a step every 2.5 ms of wall time), each taken by
    the node ``clock_lag`` after it is sent; the sim's 100 Hz odom is stamped with its sim time
    and arrives ``odom_lag`` after it."""
    def clock(w):
        sim = 2 * max(w - clock_lag, 0)
        return sim - sim % (5 * MS)
    stamps = [k * T + odom_offset for k in range(1, 300)]
    odoms = [(s // 2 + odom_lag, s) for s in stamps]
    cc, steps = run(150 * T, odoms, clock=clock)
    one_per_period(steps)
    assert cc.missed_periods == 0 and abs(rate_error(steps)) < 0.01
    assert len(steps) >= 295


@settings(max_examples=60, deadline=None,
          phases=[Phase.explicit, Phase.reuse, Phase.generate])   # no slow shrinking
@given(order=st.lists(st.integers(0, 2), min_size=400, max_size=400), rtk=st.booleans())
def test_lock_step_sil_one_step_per_sim_step_never_a_missed_period(order, rtk):
    """sim_node's lock-step: at step k it publishes odom (stamped t_k; every other step with
    the rtk preset's 50 Hz odom) and then /clock = t_k, and waits for a track_cmd before the
    next. The executor takes the ready events in any order (per topic in order): the clock,
    the odom, the timer. Every sim step must get its command (no lock-step stall), one step per
    period, none missed."""
    cc, timer = ControlClock(T), RclTimer(0)
    clock_q, odom_q, now, picks, commands = [], [], 0, iter(order), 0
    start = 100_000_000                      # sim time is held at start_time until connected
    for k in range(150):
        t_k = start + k * T
        if not rtk or k % 2 == 0:
            odom_q.append(t_k)
        clock_q.append(t_k)
        sent = commands
        while commands == sent:              # the sim waits for the command of this step
            ready = [q for q in (clock_q, odom_q) if q] + ([None] if timer.ready(now) else [])
            assert ready, f"lock-step stall at step {k}"
            pick = ready[next(picks, 0) % len(ready)]
            if pick is None:
                step = cc.on_tick(timer.call(now), now)
            elif pick is clock_q:
                now = clock_q.pop(0)
                step = None
            else:
                step = cc.on_odom(odom_q.pop(0), timer.next_call, now)
            commands += step is not None
    assert cc.steps == 150 and cc.missed_periods == 0 and cc.late_steps == 0
    assert cc.missed_share == 0.0


def test_a_stall_is_one_step_that_integrates_the_time_that_passed_bounded():
    """Nothing runs for 3.5 periods, later for 12: one step each, the periods missed counted,
    the next step's dt the grid time since the last step (at most max_step_periods)."""
    odoms = [(k * T + 6 * MS, k * T + 6 * MS) for k in range(1, 100)]
    cc, steps = run(100 * T, odoms, stalls=[(20 * T + 7 * MS, 24 * T + 2 * MS),
                                            (60 * T + 7 * MS, 72 * T + 8 * MS)])
    late = [s for _, s in steps if s.missed]
    # periods 22, 23 and 62-71 had no step; 24 and 72 stepped at their (late) ticks
    assert [(s.slot, s.missed, s.dt) for s in late] == [(24 * T, 2, pytest.approx(0.03)),
                                                        (72 * T, 10, pytest.approx(0.05))]
    assert cc.late_steps == 2 and cc.missed_periods == 12
    assert sum(s.dt is None for _, s in steps) == len(steps) - 2
    assert cc.queued_odom >= 10              # the odom that queued up behind the stalls
    slots = [s.slot for _, s in steps]
    assert slots == sorted(set(slots))
    assert ControlClock(T, max_step_periods=3).max_step_periods == 3


def test_a_step_two_periods_late_counts_one_missed_and_a_late_tick_within_its_period_none():
    cc = ControlClock(T)
    timer = RclTimer(0)
    assert cc.on_tick(timer.call(T), T).missed == 0
    late = 2 * T + 9 * MS                                  # late, but in its period
    assert cc.on_tick(timer.call(late), late).missed == 0
    s = cc.on_tick(timer.call(4 * T + 3 * MS), 4 * T + 3 * MS)    # period 3 had no step
    assert (s.slot, s.missed, s.dt) == (4 * T, 1, pytest.approx(0.02))
    assert (cc.late_steps, cc.missed_periods) == (1, 1)


@pytest.mark.parametrize("jump", [-3_000 * T, -3 * T - T // 3, 500 * T])
def test_a_clock_jump_is_counted_once_and_the_steps_go_on(jump):
    """Sim time going back (a bag looping, a sim restarted) or far forward: one clock jump,
    no missed period, a one-period step, then one step per period again."""
    cc, timer, now = ControlClock(T), RclTimer(0), 0
    steps = []
    for _ in range(3000):
        now += MS
        if now == 1500 * MS:
            now += jump
            timer.jumped_back(now)
        if timer.ready(now):
            s = cc.on_tick(timer.call(now), now)
            steps.append(s)
    assert cc.clock_jumps == 1 and cc.missed_periods == 0
    # the ticks that repeat the time last stepped (at most two periods) take no step
    assert sum(s is None for s in steps) <= 2
    assert all(s.dt is None for s in steps if s is not None)
    after = [s.slot for s in steps[-100:]]
    assert all(b - a == T for a, b in zip(after, after[1:]))
    assert len(steps) == pytest.approx(300, abs=2)     # 3 s of the clock at 100 Hz


def test_missed_share_over_the_window():
    cc = ControlClock(T, window=10)
    slot = 0
    for gap in (1,) * 10 + (2,) * 5:           # 5 steps after one missed period each
        slot += gap * T
        cc.on_tick(slot, slot)
    assert cc.missed_share == pytest.approx(0.5) and cc.rate_share == pytest.approx(0.5)
    for _ in range(10):
        slot += T
        cc.on_tick(slot, slot)
    assert cc.missed_share == 0.0
    cc.on_tick(slot + 40 * T, slot + 40 * T)   # a long stall fills the window with misses
    assert cc.missed_share == pytest.approx(0.9)


@pytest.mark.parametrize("kwargs", [dict(period_ns=0), dict(period_ns=T, window=0),
                                    dict(period_ns=T, max_step_periods=0),
                                    dict(period_ns=T, max_step_periods=20, jump_periods=10)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError, match="ControlClock"):
        ControlClock(**kwargs)


def test_a_tick_callback_run_twice_for_one_tick_steps_once():
    """An executor that runs the timer's callback twice at one clock reading (the second call
    reporting the grid point after, as rcl moved its next call on): one step, the clock's."""
    cc, now = ControlClock(T), 100 * T
    for k in range(50):
        now += T
        first = cc.on_tick(now, now)
        again = cc.on_tick(now + T, now)
        assert first is not None and first.slot == now and again is None
    assert cc.steps == 50 and cc.missed_periods == 0
