"""A starved controller in the lock-step SIL (crawler_sm_adrc.sil.starve): guidance slows the
robot at a quarter of the periods missed and stops it at half, and the lateral error stays
under 20 cm after convergence."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core import degradation as D
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.sil.starve import starve, starved_run

GAINS = str(config_path("gains", "u_spsma.yaml"))
START = 5.0       # s of sim time tracking before the controller starts skipping


def _run(every: int, seconds: float):
    return starved_run("u", every, START, gains_file=GAINS, seed=1,
                       sim_config=simulate.SimConfig(t_max=START + seconds))


def test_half_the_periods_missed_stops_the_robot_within_20_cm():
    r, watch = _run(2, 5.0)
    assert watch.missed_share_run == pytest.approx(0.5 * 5.0 / 10.0, abs=0.05)
    assert watch.levels[-1] == D.STOP and watch.lowest_scale == 0.0
    assert D.SLOW in watch.levels          # through slow, as the window filled
    assert r.metrics["converged"]["max_lateral"] < 0.20
    truth = r["ground_truth"]
    at_rest = truth["t"] > truth["t"][-1] - 1.0
    assert np.abs(truth["v"][at_rest]).max() < 0.02
    cmd = r["cmd_vel"]
    assert np.all(cmd["v_d"][cmd["t"] > truth["t"][-1] - 1.0] == 0.0)


def test_a_quarter_of_the_periods_missed_slows_the_robot_by_the_achieved_share():
    r, watch = _run(4, 4.0)
    assert watch.levels[-1] == D.SLOW
    assert 0.65 < watch.lowest_scale <= 0.76      # v0 x the achieved share, about 0.75
    assert r.metrics["converged"]["max_lateral"] < 0.20
    g = watch.nodes["guidance"]
    assert g.guidance.params.v0 == pytest.approx(0.5 * g.speed_scale)
    assert 0.65 < g.speed_scale <= 0.76
    assert r["cmd_vel"]["v_d"][-1] < 0.5 * 0.8      # the speed follows the scaled v0


def test_starve_refuses_a_pattern_with_no_step_in_between():
    with pytest.raises(ValueError, match="every must be 0"):
        starve(None, 1, 0.0)
