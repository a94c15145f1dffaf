"""The reference prefilter (ADRC's tracking differentiator, first order; not in the paper).

A cmd_vel that steps (guidance at 50 Hz under a 100 Hz loop, teleop, Nav2) would otherwise
enter the control law through a finite-difference derivative as a one-period kick.
"""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import Channel, ControllerConfig
from crawler_sm_adrc.core.gainfile import load_gains_file


def _first_order_loop(tau: float, steps: int = 200):
    """v channel on dv/dt = -32 v + 3.4 u; reference steps 0 -> 0.5 at step 50."""
    ch = Channel(None, ControllerConfig(ref_tau=tau))
    v, us = 0.0, []
    for k in range(steps):
        u = ch.step(v, 0.5 if k >= 50 else 0.0)
        us.append(u)
        for _ in range(10):
            v += 0.001 * (-32.0 * v + 3.4 * u)
    return np.asarray(us), v


def test_a_reference_step_gives_no_kick_with_the_prefilter():
    raw, _ = _first_order_loop(0.0)
    filt, _ = _first_order_loop(0.03)
    # The finite difference of a 0.5 m/s step over 10 ms is 50 m/s^2: /b0 = 2.5 V in one period.
    assert np.abs(np.diff(raw))[49:52].max() > 2.0
    assert np.abs(np.diff(filt))[49:52].max() < 0.5 * np.abs(np.diff(raw))[49:52].max()


@pytest.mark.parametrize("tau", [0.0, 0.03, 0.1])
def test_the_setpoint_is_still_reached(tau):
    _, v = _first_order_loop(tau, steps=400)
    assert v == pytest.approx(0.5, abs=0.01)  # the sliding integral leaves a slow 1-2 % tail


def test_zero_tau_is_the_paper_law():
    a = Channel(None, ControllerConfig(ref_tau=0.0))
    assert a._ref_a == 1.0


def test_prefilter_cuts_track_command_chatter_in_the_closed_loop():
    """Measured: mean |du| per period 3.1 V without, 0.5 V with ref_tau = 0.03 (U, SMA, seed 1),
    with guidance on odom's pose as it comes and lambda1 as set: the noisy cmd_vel the prefilter
    is for. (On the localisation filter's pose: 0.31 V without, 0.10 V with.)"""
    g = load_gains_file(config_path("gains", "u_sma.yaml"))
    tv = {}
    for tau in (0.0, 0.03):
        r = simulate.run(simulate.make_scenario("u", controller={"ref_tau": tau},
                                                localisation={"mode": "direct"},
                                                guidance={"approach_noise": 0.0, "k_s": 0.6}), *g,
                         terrain_seed=1, sensor_seed=1)
        assert r.done
        tv[tau] = np.mean(np.abs(np.diff(r.series["u_left"][300:])))
    assert tv[0.03] < 0.3 * tv[0.0]
