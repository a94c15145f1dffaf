"""Localisation filter: prediction between fixes, Kalman weighting, latency compensation, held
poses, old and missing fixes, swarms, parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crawler_sm_adrc.core.kinematics import unicycle_step
from crawler_sm_adrc.core.localisation import Localiser, LocalisationParams
from crawler_sm_adrc.core.params import ParameterError, validate


def params(**kw):
    return validate(LocalisationParams, kw)


class Circle:
    """Ground truth: a robot on a circle at v, omega (exactly what eq. 1 integrates)."""

    def __init__(self, v=0.5, omega=0.2):
        self.v, self.omega = v, omega

    def pose(self, t):
        return unicycle_step(0.0, 0.0, 0.0, self.v, self.omega, t)


def feed(loc, robot, seconds, *, odom_rate=50.0, fix_rate=10.0, latency=0.0, noise=0.0, seed=0):
    """Odom at odom_rate: the last fix that has arrived (held) and the true twist; returns the
    estimate's position error at each message, before the next."""
    rng = np.random.default_rng(seed)
    errors, held, taken = [], None, []
    for k in range(int(round(seconds * odom_rate))):
        t = k / odom_rate
        if k % int(round(odom_rate / fix_rate)) == 0:
            x, y, th = robot.pose(t)
            taken.append((t, (x + noise * rng.standard_normal(), y + noise * rng.standard_normal(), th)))
        while taken and taken[0][0] + latency <= t + 1e-9:
            held = taken.pop(0)[1]
        if held is None:
            held = robot.pose(t - latency)    # the localiser ran before the start
        loc.odometry(t, *held, robot.v, robot.omega)
        x, y, _ = loc.pose(t)
        tx, ty, _ = robot.pose(t)
        errors.append(math.hypot(x - tx, y - ty))
    return np.array(errors)


def test_between_fixes_the_pose_is_predicted_from_the_twist():
    loc = Localiser()
    loc.odometry(0.0, 1.0, 2.0, 0.3, 0.5, 0.2)
    assert loc.pose(0.1) == pytest.approx(unicycle_step(1.0, 2.0, 0.3, 0.5, 0.2, 0.1), abs=1e-15)
    # the same pose again is odom holding the fix, not a new one: the prediction goes on
    assert not loc.odometry(0.1, 1.0, 2.0, 0.3, 0.5, 0.2)
    assert loc.fixes == 1
    assert loc.pose(0.25) == pytest.approx(unicycle_step(1.0, 2.0, 0.3, 0.5, 0.2, 0.25), abs=1e-12)


def test_a_fix_is_weighted_against_the_prediction_by_the_kalman_gain():
    p = params(fix_noise=0.02, drift_along=0.05, drift_cross=0.01)
    R = 0.02 ** 2
    for heading in (0.0, 1.0):     # along and across the robot's heading, whichever it is
        c, s = math.cos(heading), math.sin(heading)
        loc = Localiser(p)
        loc.odometry(0.0, 0.0, 0.0, heading, 0.0, 0.0)
        assert loc.position_std == pytest.approx(0.02)           # P = R after the first fix
        # 1 cm ahead of the prediction (0, 0) and 1 cm to its left
        assert loc.odometry(0.1, 0.01 * (c - s), 0.01 * (s + c), heading, 0.0, 0.0)
        P_a, P_c = R + 0.05 ** 2 * 0.1, R + 0.01 ** 2 * 0.1       # predicted
        K_a, K_c = P_a / (P_a + R), P_c / (P_c + R)
        x, y, _ = loc.pose(0.1)
        assert (c * x + s * y, c * y - s * x) == pytest.approx((K_a * 0.01, K_c * 0.01), rel=1e-12)
        assert loc.position_std == pytest.approx(math.sqrt((1 - K_c) * P_c), rel=1e-12)


def test_noisy_fixes_are_smoothed_and_the_filter_follows_a_turning_robot():
    robot = Circle()
    err = feed(Localiser(params(fix_noise=0.02)), robot, 20.0, noise=0.02)
    raw = feed(Localiser(params(mode="direct")), robot, 20.0, noise=0.02)
    settled = slice(100, None)
    assert np.sqrt(np.mean(err[settled] ** 2)) < 0.5 * np.sqrt(np.mean(raw[settled] ** 2))


@pytest.mark.parametrize("latency", [0.04, 0.12])   # whole odom periods: arrives on time
def test_a_late_fix_is_weighted_at_the_time_it_was_taken(latency):
    robot = Circle()
    compensated = feed(Localiser(params(fix_latency=latency)), robot, 5.0, latency=latency)
    ignored = feed(Localiser(params(fix_latency=0.0)), robot, 5.0, latency=latency)
    # exact fixes and twist: compensated, the estimate is the truth; taken as fresh, every fix
    # drags it back by part of the distance travelled meanwhile
    assert compensated.max() < 1e-9
    assert ignored[100:].mean() > 0.1 * robot.v * latency


def test_a_fix_older_than_the_history_is_refused_and_counted():
    loc = Localiser(params(history=0.3, fix_latency=0.1))
    loc.odometry(0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    for k in range(1, 51):
        loc.odometry(0.02 * k, 0.0, 0.0, 0.0, 0.5, 0.0)   # the first fix, held
        loc.pose(0.02 * k)
    before = loc.pose(1.0)
    loc.odometry(0.4, 5.0, 5.0, 0.0, 0.5, 0.0)            # a message delayed: taken at 0.3 < 1.0 - 0.3
    assert loc.old_fixes == 1 and loc.pose(1.0) == before


def test_no_pose_before_the_first_fix_nor_after_fix_timeout():
    loc = Localiser(params(fix_timeout=0.5))
    assert all(math.isnan(a) for a in loc.pose(0.0))
    loc.odometry(0.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    assert loc.pose(0.4) == (1.0, 1.0, 0.0)
    loc.odometry(0.45, 1.0, 1.0, 0.0, 0.0, 0.0)           # odom flows, the fix is held
    assert all(math.isnan(a) for a in loc.pose(0.6))
    assert loc.fix_age(0.6) == pytest.approx(0.6)


def test_heading_innovation_is_wrapped():
    loc = Localiser(params(fix_heading_noise=0.02))
    loc.odometry(0.0, 0.0, 0.0, math.pi - 0.01, 0.0, 0.0)
    loc.odometry(0.1, 0.0, 0.0, -math.pi + 0.01, 0.0, 0.0)  # 0.02 rad further, across +-pi
    theta = loc.pose(0.1)[2]
    assert math.pi - 0.01 < theta < math.pi + 0.01


def test_direct_mode_passes_odom_through():
    loc = Localiser(params(mode="direct"))
    loc.odometry(0.0, 1.0, 2.0, 0.3, 0.5, 0.2)
    assert loc.pose(0.1) == (1.0, 2.0, 0.3)
    assert loc.position_std == LocalisationParams().fix_noise


@pytest.mark.parametrize("copies", [False, True])
def test_a_swarm_equals_single_robots(copies):
    """Each robot of a swarm as if alone: with R as set, or (R from the fixes, which a swarm
    pools) for copies of one robot with the same fixes."""
    robots = [Circle(0.5, 0.2)] * 3 if copies else [Circle(0.5, 0.2), Circle(0.4, -0.1), Circle(0.6, 0.0)]
    rng = np.random.default_rng(3)
    p = params(fix_latency=0.04, noise_window=10.0 if copies else 0.0)
    one = [Localiser(p) for _ in robots]
    swarm = Localiser(p)
    held = None
    for k in range(100):
        t = 0.02 * k
        if k % 5 == 0:
            held = [tuple(a + 0.02 * rng.standard_normal() for a in r.pose(t)) for r in robots]
            held = held[:1] * 3 if copies else held
        for loc, r, h in zip(one, robots, held):
            loc.odometry(t, *h, r.v, r.omega)
        swarm.odometry(t, *(np.array(a) for a in zip(*held)), np.array([r.v for r in robots]),
                       np.array([r.omega for r in robots]))
        got = swarm.pose(t + 0.01)
        for i, loc in enumerate(one):
            assert np.array([g[i] for g in got]) == pytest.approx(loc.pose(t + 0.01), abs=1e-12)


def test_bad_parameters_are_named():
    with pytest.raises(ParameterError, match="'mode'"):
        params(mode="kalman")
    with pytest.raises(ParameterError, match="'fix_noise'"):
        params(fix_noise=0.0)
    with pytest.raises(ParameterError, match="'fix_latency'"):
        params(fix_latency=-0.1)


def test_bad_input_and_inconsistent_parameters_are_named():
    with pytest.raises(ValueError, match="non-finite"):
        Localiser().odometry(0.0, math.nan, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match="'history'.*'fix_latency'"):
        params(history=0.1, fix_latency=0.2)


def skidding_fixes(loc, seconds, noise, heading_noise, *, skid=0.05, fix_rate=20.0, odom_rate=100.0,
                   seed=0, t0=0.0, robot=Circle(0.5, 0.3)):
    """A robot on a circle whose odometry reads ``skid`` too fast (the prediction drifts); the
    fixes with the given noise, held between fixes, as odom carries them."""
    rng = np.random.default_rng(seed)
    held = None
    for k in range(int(round(seconds * odom_rate))):
        t = t0 + k / odom_rate
        if k % int(round(odom_rate / fix_rate)) == 0:
            x, y, th = robot.pose(t)
            held = (x + noise * rng.standard_normal(), y + noise * rng.standard_normal(),
                    th + heading_noise * rng.standard_normal())
        loc.odometry(t, *held, (1.0 + skid) * robot.v, robot.omega)
    return t


@pytest.mark.parametrize("noise,heading_noise", [(0.01, 0.01), (0.03, 0.015)])
def test_R_converges_to_the_noise_the_fixes_show(noise, heading_noise):
    """Set to 2 cm / 0.02 rad, R tends to the fixes' own noise (the configured one fades as a
    prior), although the odometry's skid makes the prediction drift (that drift is not counted
    as fix noise)."""
    loc = Localiser()
    assert [math.sqrt(r) for r in loc.fix_variances] == [0.02, 0.02]      # the configured prior
    skidding_fixes(loc, 120.0, noise, heading_noise)       # the prior weighs 4 % by now
    R, R_th = loc.fix_variances
    assert math.sqrt(R) == pytest.approx(noise, rel=0.15)
    assert math.sqrt(R_th) == pytest.approx(heading_noise, rel=0.15)
    assert loc.position_std < math.sqrt(R)


def test_the_configured_noise_weighs_as_a_prior():
    """After 20 s at 20 Hz (400 differences against the prior's 100) R is between the
    configured 2 cm and the fixes' 1 cm, near four fifths of the way."""
    loc = Localiser()
    skidding_fixes(loc, 20.0, 0.01, 0.01)
    R = loc.fix_variances[0]
    assert 0.8e-4 + 0.2 * 4e-4 == pytest.approx(R, rel=0.15)


def test_R_follows_a_change_of_the_fixes_noise_within_its_window():
    loc = Localiser(params(noise_window=10.0))
    t = skidding_fixes(loc, 60.0, 0.01, 0.01)
    assert math.sqrt(loc.fix_variances[0]) < 0.013            # from the prior's 2 cm towards 1 cm
    skidding_fixes(loc, 10.0, 0.03, 0.01, t0=t + 0.01, seed=1)     # the window now holds only these
    assert math.sqrt(loc.fix_variances[0]) == pytest.approx(0.03, rel=0.2)


def test_with_no_window_R_is_the_configured_noise():
    loc = Localiser(params(noise_window=0.0, fix_noise=0.015))
    skidding_fixes(loc, 10.0, 0.01, 0.01)
    assert loc.fix_variances == (0.015 ** 2, 0.02 ** 2)
