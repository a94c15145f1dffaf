"""VelocityController.step(dt=...): a step over the time that passed when periods were missed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import ChannelGains, ControllerConfig, VelocityController

DT = 0.01
GAINS = load_gains_file(config_path("gains/u_spsma.yaml"), "controller_node")


def inputs(n=200):
    k = np.arange(n)
    return np.column_stack((0.4 * (1 - np.exp(-k / 20)), 0.1 * np.sin(k / 15),
                            np.full(n, 0.5), 0.3 * np.cos(k / 40)))


def test_the_configured_step_is_bit_for_bit_the_default():
    a, b, c = (VelocityController(*GAINS, ControllerConfig(dt=DT)) for _ in range(3))
    rows = inputs()
    assert [a.step(*r) for r in rows] == [b.step(*r, dt=DT) for r in rows] == \
        [c.step(*r, dt=None) for r in rows]


@settings(max_examples=20, deadline=None)
@given(k=st.integers(2, 5), seed=st.integers(0, 1000), eso_order=st.sampled_from([2, 3]))
def test_a_step_of_k_periods_integrates_as_a_controller_configured_for_k_periods(k, seed,
                                                                                 eso_order):
    """Observer sub-steps, prefilter, reference rate and sliding integral all take the step's
    dt: the same numbers as a controller whose period is that dt."""
    rows = np.random.default_rng(seed).uniform(-0.5, 0.5, (60, 4))
    fast = VelocityController(*GAINS, ControllerConfig(dt=DT, eso_order=eso_order))
    slow = VelocityController(*GAINS, ControllerConfig(dt=k * DT, eso_order=eso_order))
    got = [u for r in rows for u in fast.step(*r, dt=k * DT)]
    assert got == pytest.approx([u for r in rows for u in slow.step(*r)], rel=1e-12, abs=1e-12)
    assert fast.linear.z3 == pytest.approx(slow.linear.z3, rel=1e-12, abs=1e-12)


def test_a_long_step_takes_enough_observer_substeps_and_stays_stable():
    g = ChannelGains(beta1=400.0, beta2=4000.0)
    c = VelocityController(g, g, ControllerConfig(dt=DT))
    assert c.linear.step_timing(None)[0] == 4
    n_sub, h, *_ = c.linear.step_timing(5 * DT)
    assert n_sub == 20 and h * 400.0 <= 1.0 + 1e-12
    for k in range(300):
        u = c.step(0.3, 0.0, 0.5, 0.2, dt=5 * DT if k % 3 == 0 else None)
        assert all(math.isfinite(x) and abs(x) <= c.limit for x in u)


def test_the_sliding_integral_integrates_the_step_length():
    a, b = (VelocityController(*GAINS, ControllerConfig(dt=DT)) for _ in range(2))
    a.step(0.0, 0.0, 0.5, 0.0)
    b.step(0.0, 0.0, 0.5, 0.0)
    i0 = a.linear.sliding_integral
    a.step(0.1, 0.0, 0.5, 0.0)
    b.step(0.1, 0.0, 0.5, 0.0, dt=3 * DT)
    assert (b.linear.sliding_integral - i0) == pytest.approx(3 * (a.linear.sliding_integral - i0))


def test_batched_controllers_take_a_dt_too():
    one = VelocityController(*GAINS, ControllerConfig(dt=DT))
    many = VelocityController(*GAINS, ControllerConfig(dt=DT), shape=(3,))
    for r in inputs(50):
        dt = 3 * DT if r[0] > 0.2 and r[0] < 0.25 else None
        u1 = one.step(*r, dt=dt)
        u3 = many.step(*(np.full(3, x) for x in r), dt=dt)
        assert np.allclose(u3[0], u1[0], atol=1e-9) and np.allclose(u3[1], u1[1], atol=1e-9)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), 2.0])
def test_a_bad_dt_is_refused(dt):
    c = VelocityController(*GAINS, ControllerConfig(dt=DT))
    with pytest.raises(ValueError, match="dt"):
        c.step(0.0, 0.0, 0.1, 0.0, dt=dt)
