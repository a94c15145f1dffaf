"""What a fit of the plant may use of a run (identify/segments.py): the stretches skipped and why,
the segments cut from the rest, and which of them are held out."""

import dataclasses

import numpy as np
import pytest

from crawler_sm_adrc.identify.segments import (MARGIN, SATURATED, STILL_SPEED, STILL_TIME, Series,
                                               cut_segments, skip_mask)

DT = 0.01
LIMIT = 48.0


def series(n: int, name: str = "run", **columns) -> Series:
    """A run of ``n`` periods driving at 0.5 m/s on 20 V; ``columns`` replace any of its arrays."""
    base = dict(u_left=np.full(n, 20.0), u_right=np.full(n, 20.0), v=np.full(n, 0.5),
                omega=np.full(n, 0.1), vt_left=np.full(n, np.nan), vt_right=np.full(n, np.nan),
                i_left=np.full(n, np.nan), i_right=np.full(n, np.nan))
    extra = {k: columns.pop(k) for k in ("estop", "gap", "input_mode") if k in columns}
    base.update(columns)
    return Series(name, DT, np.arange(n) * DT, **base, **extra)


def test_a_clean_run_is_cut_into_segments_of_about_seg_len_with_views_of_its_arrays():
    s = series(2000)                                   # 20 s
    segments, notes = cut_segments([s], LIMIT, seg_len=5.0, hold_out_every=0)
    assert notes == [] and [len(g) for g in segments] == [500] * 4
    assert [g.t0 for g in segments] == pytest.approx([0.0, 5.0, 10.0, 15.0])
    assert all(g.source == "run" and g.dt == DT and not g.held_out for g in segments)
    assert np.shares_memory(segments[1].v, s.v)        # views: no copy of a long run


def test_every_nth_segment_counted_over_all_runs_is_held_out():
    runs = [series(1000, "a"), series(1000, "b")]      # 2 + 2 segments of 5 s
    segments, _ = cut_segments(runs, LIMIT, hold_out_every=3)
    assert [(g.source, g.held_out) for g in segments] == [("a", False), ("a", False), ("b", True),
                                                          ("b", False)]
    for every in (0, 1):                               # none held out
        assert not any(g.held_out for g in cut_segments(runs, LIMIT, hold_out_every=every)[0])


def test_a_long_standstill_is_skipped_and_said_a_short_stop_is_kept():
    v = np.full(3000, 0.5)
    short = int(STILL_TIME / DT) - 5
    v[500:500 + short] = 0.0                           # a stop in a manoeuvre
    v[1500:2500] = 0.0                                 # parked 10 s
    omega = np.where(v == 0.0, 0.0, 0.1)
    skip, notes = skip_mask(series(3000, v=v, omega=omega), LIMIT)
    assert not skip[500:500 + short].any() and skip[1500:2500].all() and skip.sum() == 1000
    assert notes == [f"run: skipped 10.0 s of 30.0 s: standstill (|v|, |w| < {STILL_SPEED} for "
                     f">= {STILL_TIME} s), 1 stretch(es)"]


def test_turning_on_the_spot_is_not_standstill():
    n = 1000
    skip, notes = skip_mask(series(n, v=np.zeros(n), omega=np.full(n, 0.3)), LIMIT)
    assert not skip.any() and notes == []


@pytest.mark.parametrize("column, reason", [("estop", "estop (the drive held at zero)"),
                                            ("gap", "no fresh command (gap in track_cmd)")])
def test_estop_and_gaps_are_skipped_with_a_margin_each_side(column, reason):
    n, margin = 1000, int(round(MARGIN / DT))
    flag = np.zeros(n, dtype=bool)
    flag[400:450] = True
    skip, notes = skip_mask(series(n, **{column: flag}), LIMIT)
    assert np.flatnonzero(skip).tolist() == list(range(400 - margin, 450 + margin))
    assert len(notes) == 1 and reason in notes[0] and "skipped 0.9 s of 10.0 s" in notes[0]


def test_a_saturated_command_on_either_track_is_skipped_and_named_in_the_drivers_unit():
    n, margin = 1000, int(round(MARGIN / DT))
    u_right = np.full(n, 20.0)
    u_right[600:610] = -SATURATED * LIMIT              # at the limit, either sign
    u_right[610] = SATURATED * LIMIT - 1e-9            # just below: not saturated
    skip, notes = skip_mask(series(n, u_right=u_right), LIMIT)
    assert np.flatnonzero(skip).tolist() == list(range(600 - margin, 610 + margin))
    assert f"saturated command (|u| >= {SATURATED:g} x 48 V)" in notes[0]
    _, notes = skip_mask(series(n, u_right=u_right / 40.0, input_mode="speed"), LIMIT / 40.0)
    assert "x 1.2 m/s)" in notes[0]


def test_samples_not_recorded_are_skipped_without_a_margin():
    v = np.full(1000, 0.5)
    v[100:103] = np.nan
    skip, notes = skip_mask(series(1000, v=v), LIMIT)
    assert np.flatnonzero(skip).tolist() == [100, 101, 102] and "missing samples" in notes[0]


def test_stretches_shorter_than_min_len_are_not_used_and_said():
    v = np.full(1000, 0.5)
    v[100:200] = np.nan                                # leaves 1 s, then 8 s
    segments, notes = cut_segments([series(1000, v=v)], LIMIT, min_len=1.5, hold_out_every=0)
    assert [(g.t0, len(g)) for g in segments] == [(2.0, 400), (6.0, 400)]
    assert notes[-1] == "run: 1.0 s in stretches shorter than 1.5 s not used"


def test_a_run_with_nothing_usable_gives_no_segment_and_says_why():
    n = 1000
    parked = series(n, v=np.zeros(n), omega=np.zeros(n))
    segments, notes = cut_segments([parked, dataclasses.replace(parked, name="again")], LIMIT)
    assert segments == [] and [x.split(":")[0] for x in notes] == ["run", "again"]
    assert all("standstill" in x for x in notes)
