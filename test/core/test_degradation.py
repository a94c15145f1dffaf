"""Guidance's rule for a controller that misses periods (core/degradation.py), without ROS."""

from __future__ import annotations

import pytest
from hypothesis import given, strategies as st

from crawler_sm_adrc.core import params
from crawler_sm_adrc.core.degradation import (NO_TIMING, NOMINAL, SLOW, STOP, TIMING_STALE,
                                              Degradation, DegradationParams, next_level)

P = DegradationParams()       # slow above 10 %, stop above 40 %, 5 % hysteresis, 1 s timeout


def test_slows_by_the_achieved_share_then_stops_then_recovers_with_hysteresis():
    d, t, seen = Degradation(P), 0.0, []
    for missed in (0.0, 0.08, 0.2, 0.5, 0.38, 0.34, 0.09, 0.04, 0.0):
        t += 0.1
        d.report(t, 1.0 - missed, missed)
        seen.append((d.level(t), d.speed_scale(t)))
    assert seen == [(NOMINAL, 1.0), (NOMINAL, 1.0), (SLOW, pytest.approx(0.8)), (STOP, 0.0),
                    (STOP, 0.0), (SLOW, pytest.approx(0.66)), (SLOW, pytest.approx(0.91)),
                    (NOMINAL, 1.0), (NOMINAL, 1.0)]


def test_no_timing_or_stale_timing_never_slows_or_stops():
    d = Degradation(P)
    assert (d.level(5.0), d.speed_scale(5.0)) == (NO_TIMING, 1.0)   # another controller: Nav2
    d.report(1.0, 0.3, 0.7)
    assert d.speed_scale(1.5) == 0.0
    assert (d.level(2.01), d.speed_scale(2.01)) == (TIMING_STALE, 1.0)
    assert d.level(0.5) == TIMING_STALE                              # a clock that went back
    d.report(3.0, 0.8, 0.2)                                          # afresh: not from STOP
    assert d.level(3.0) == SLOW


@given(level=st.sampled_from([NOMINAL, SLOW, STOP]), missed=st.floats(0.0, 1.0))
def test_the_level_follows_the_thresholds(level, missed):
    new = next_level(level, missed, P)
    if missed > P.stop_share:
        assert new == STOP
    elif missed <= P.slow_share - P.recover_margin:
        assert new == NOMINAL
    elif missed <= P.slow_share:
        assert new == (NOMINAL if level == NOMINAL else SLOW)
    elif missed <= P.stop_share - P.recover_margin:
        assert new == SLOW
    else:
        assert new == (STOP if level == STOP else SLOW)


@given(shares=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=50))
def test_the_speed_never_rises_above_the_achieved_share_while_periods_are_missed(shares):
    d = Degradation(P)
    for i, m in enumerate(shares):
        d.report(0.1 * i, 1.0 - m, m)
        scale = d.speed_scale(0.1 * i)
        assert 0.0 <= scale <= 1.0
        if m > P.slow_share:
            assert scale <= 1.0 - m + 1e-12


@pytest.mark.parametrize("values, problem", [
    (dict(slow_share=0.5, stop_share=0.3), "stop_share"),
    (dict(slow_share=0.05, recover_margin=0.05), "recover_margin"),
    (dict(slow_share=0.0), "slow_share"), (dict(timing_timeout=0.0), "timing_timeout")])
def test_bad_parameters_are_refused_naming_the_field(values, problem):
    with pytest.raises(params.ParameterError, match=problem):
        params.validate(DegradationParams, values)


def test_a_bad_report_is_refused():
    with pytest.raises(ValueError, match="missed_share"):
        Degradation(P).report(0.0, 1.0, float("nan"))
