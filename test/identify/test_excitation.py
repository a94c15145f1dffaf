"""identify/excitation.py: the sequence moves the robot back and forth, and the voltage mode's
track volts are eq. 10 of the channel volts, clipped."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core.kinematics import channel_commands
from crawler_sm_adrc.identify.excitation import Excitation, ExcitationParams


def test_every_phase_has_both_signs_and_a_small_mean_so_the_robot_comes_back():
    ex = Excitation(ExcitationParams())
    t = np.arange(0.0, ex.duration, 0.01)
    rows = [ex.at(float(s)) for s in t]
    for channel in (0, 1):
        values = np.array([r[channel] for r in rows])
        for phase in {r[2] for r in rows}:
            inside = values[[r[2] == phase for r in rows]]
            if not inside.any():
                continue                     # a phase of the other channel
            assert inside.max() > 0.0 > inside.min(), phase
            assert abs(inside.mean()) <= 0.15 * np.abs(inside).max(), phase
    assert ex.at(ex.duration + 1.0) == (0.0, 0.0, "done")


def test_track_volts_are_eq_10_within_the_limit_and_clipped_beyond_it():
    ex = Excitation(ExcitationParams(mode="voltage", max_voltage=12.0))
    u_l, u_r = ex.track_volts(5.0, 3.0)
    assert (u_l, u_r) == (2.0, 8.0) and channel_commands(u_l, u_r) == (5.0, 3.0)
    assert ex.track_volts(10.0, 4.0) == (6.0, 12.0)               # the right track clipped
    assert ex.track_volts(-10.0, 4.0) == (-12.0, -6.0)


def test_amplitudes_that_the_limit_would_clip_are_refused():
    with pytest.raises(ValueError, match="exceed max_voltage"):
        ExcitationParams(mode="voltage", uv_amp=10.0, uw_amp=5.0, max_voltage=12.0)
