"""The fix noise estimated from the filter's innovations and residuals (core/fix_noise.py)."""

import numpy as np
import pytest

from crawler_sm_adrc.core.fix_noise import FLOOR, PRIOR_FIXES, FixNoiseEstimate

RATE = 10.0                       # fixes per second
ZERO = (0.0, 0.0, 0.0)


def feed(est: FixNoiseEstimate, noise: np.ndarray, heading=0.7, bias=(0.0, 0.0, 0.0), t0=0.0):
    """Fixes whose noise is ``noise`` (k, 3): the innovation of fix k is n_k - n_(k-1) plus the
    odometry's error ``bias`` (robot frame: along, across, theta) over one period; residuals 0."""
    c, s = np.cos(heading), np.sin(heading)
    world = (c * bias[0] - s * bias[1], s * bias[0] + c * bias[1], bias[2])
    est.add(t0, ZERO, ZERO, heading)
    for k in range(1, len(noise)):
        y = noise[k] - noise[k - 1] + world
        est.add(t0 + k / RATE, tuple(y), ZERO, heading)


def direct(noise, bias, count, seen, R_pos, R_theta):
    """The lag-1 autocovariance of the last ``count`` differences, mean removed, computed
    whole (no running sums), blended with the configured values as documented."""
    d = (noise[1:] - noise[:-1] + bias)[-count:]   # unrotated: x and y are averaged, a rotation keeps their sum
    c = d - d.mean(axis=0)
    lag1 = -np.mean(c[1:] * c[:-1], axis=0)
    w = seen / (seen + PRIOR_FIXES)
    return ((1 - w) * R_pos + w * 0.5 * (lag1[0] + lag1[1]), (1 - w) * R_theta + w * lag1[2])


def test_the_fix_noise_is_found_whatever_the_odometrys_bias():
    sigma_pos, sigma_th = 0.02, 0.01
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 1.0, (20_000, 3)) * (sigma_pos, sigma_pos, sigma_th)
    for bias in ((0.0, 0.0, 0.0), (0.05, -0.01, 0.002)):      # skid: 5 cm per period along
        est = FixNoiseEstimate(window=1e6)
        feed(est, noise, bias=bias)
        R0 = 0.1 ** 2                                          # a prior far off, fading
        w = est.seen / (est.seen + PRIOR_FIXES)
        R_pos, R_th = est.variances(R0, R0)
        assert R_pos == pytest.approx((1 - w) * R0 + w * sigma_pos ** 2, rel=0.05)
        assert R_th == pytest.approx((1 - w) * R0 + w * sigma_th ** 2, rel=0.05)


def test_the_running_sums_equal_the_windows_own_autocovariance_after_old_fixes_left_it():
    est = FixNoiseEstimate(window=3.0)
    noise = np.random.default_rng(8).normal(0.0, 0.03, (200, 3))
    bias = np.array([0.02, -0.005, 0.001])
    feed(est, noise, bias=bias)
    assert est.seen == 199 and est.count == int(3.0 * RATE) + 1     # 20 s fed, 3 s kept
    assert est.variances(4e-4, 1e-4) == pytest.approx(direct(noise, bias, est.count, est.seen, 4e-4, 1e-4),
                                                      rel=1e-9)


def test_the_configured_noise_weighs_as_prior_fixes_differences():
    est = FixNoiseEstimate(window=100.0)
    feed(est, np.random.default_rng(1).normal(0.0, 0.02, (51, 3)))
    a, b = est.variances(1e-3, 2e-3), est.variances(2e-3, 4e-3)
    w = 50 / (50 + PRIOR_FIXES)
    assert b[0] - a[0] == pytest.approx((1 - w) * 1e-3) and b[1] - a[1] == pytest.approx((1 - w) * 2e-3)


def test_too_few_differences_give_the_configured_noise():
    est = FixNoiseEstimate(window=10.0)
    feed(est, np.random.default_rng(2).normal(0.0, 0.05, (3, 3)))    # 2 differences, 1 pair
    assert est.count == 2 and est.variances(4e-4, 1e-4) == (4e-4, 1e-4)


def test_a_broken_chain_forms_no_difference_until_the_next_pair():
    est = FixNoiseEstimate(window=10.0)
    feed(est, np.zeros((5, 3)))
    assert est.seen == est.count == 4
    est.break_chain()
    est.add(1.0, (0.3, 0.3, 0.3), ZERO, 0.0)        # its predecessor unknown: not used
    assert est.seen == 4
    est.add(1.1, (0.01, 0.0, 0.0), ZERO, 0.0)
    assert est.seen == 5
    est.reset()
    assert est.seen == est.count == 0 and est.variances(1e-3, 1e-3) == (1e-3, 1e-3)


def test_noiseless_fixes_leave_r_at_its_floor_not_zero():
    est = FixNoiseEstimate(window=1e6)
    feed(est, np.zeros((5000, 3)))
    assert est.variances(0.0, 0.0) == (FLOOR, FLOOR)


def test_a_swarm_pools_its_robots_and_one_robot_twice_is_that_robot():
    noise = np.random.default_rng(4).normal(0.0, 0.02, (300, 3))
    one = FixNoiseEstimate(window=1e6)
    feed(one, noise)
    two = FixNoiseEstimate(window=1e6)
    two.add(0.0, ZERO, ZERO, np.full(2, 0.7))
    for k in range(1, len(noise)):
        y = noise[k] - noise[k - 1]
        two.add(k / RATE, tuple(np.full(2, v) for v in y), tuple(np.zeros(2) for _ in y), np.full(2, 0.7))
    assert two.variances(1e-3, 1e-3) == one.variances(1e-3, 1e-3)
