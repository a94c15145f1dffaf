"""Vector-field guidance: signs, eq. 18/19/23 values, Lyapunov decrease, end latch, batching."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core.guidance import Guidance, GuidanceOutput, GuidanceParams
from crawler_sm_adrc.core.params import ParameterError, validate
from crawler_sm_adrc.core.paths import Path, u_path, v_path

P0 = GuidanceParams()
STRAIGHT = Path([(0.0, 0.0), (20.0, 0.0)])


def kinematic_run(path, y0, params=P0, dt=0.02, t_end=60.0, ideal_heading=False, speed=None):
    """Unicycle doing exactly what the guidance asks (or theta = theta_d with ``ideal_heading``)."""
    g = Guidance(path, params)
    x, y, th, v = float(path.x[0]), float(path.y[0]) + y0, float(path.alpha[0]), 0.0
    outs = []
    for _ in range(int(t_end / dt)):
        o = g.step(x, y, th, v, dt)
        outs.append(o)
        if o.done:
            break
        if ideal_heading:
            th = o.theta_d
            v = params.v0 if speed is None else speed
        else:
            v, th = o.v_d, th + o.omega_d * dt
        x, y = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt
    return outs


def test_turns_towards_the_path_from_either_side():
    for side in (1.0, -1.0):
        o = Guidance(STRAIGHT).step(2.0, 0.5 * side, 0.0, 0.5, 0.02)
        assert math.copysign(1.0, o.lateral) == side
        assert math.copysign(1.0, o.theta_d) == -side and math.copysign(1.0, o.omega_d) == -side
        assert o.v_d > 0.0 and not o.done and o.valid


@settings(max_examples=200, deadline=None)
@given(a=st.floats(-math.pi, math.pi), off=st.floats(-3.0, 3.0).filter(lambda v: abs(v) > 1e-3),
       err=st.floats(-0.5, 0.5))
def test_desired_course_points_back_to_the_path_at_any_orientation(a, off, err):
    c, s = math.cos(a), math.sin(a)
    path = Path([(0.0, 0.0), (10 * c, 10 * s)])
    x, y = 4 * c - off * s, 4 * s + off * c
    o = Guidance(path).step(x, y, a + err, 0.5, 0.02)
    approach = math.remainder(o.theta_d - a, 2 * math.pi)
    assert o.lateral == pytest.approx(off, abs=1e-9)
    assert math.copysign(1.0, approach) == -math.copysign(1.0, off)
    assert abs(approach) < math.atan(P0.lambda1)  # eq. 18: never more than atan(lambda1) off
    assert o.heading == pytest.approx(err, abs=1e-9)


def test_eq18_value_oddness_and_continuity_at_zero():
    g = Guidance(STRAIGHT)
    for y_e in (0.2, -0.2, 1.0, 1e-12, -1e-12, 0.0):
        o = g.step(3.0, y_e, 0.0, 0.5, 0.02)
        expected = -math.copysign(1, y_e) * math.atan(P0.lambda1 * P0.lambda2 * abs(y_e) / (1 + P0.lambda2 * abs(y_e)))
        assert o.theta_d == pytest.approx(expected, abs=1e-12)
    assert abs(g.step(3.0, 1e-9, 0.0, 0.5, 0.02).theta_d) < 1e-8  # no jump through y_e = 0


def test_eq19_and_eq23_with_slip_angle():
    g = Guidance(STRAIGHT, dataclasses.replace(P0, k_s=0.0))
    phi, th = 0.1, 0.05
    o = g.step(3.0, 0.02, th, 0.4, 0.02, phi)
    delta_d = -math.atan(6.0 * 0.02 / (1 + 0.3 * 0.02))
    assert o.theta_d == pytest.approx(delta_d - phi)  # eq. 19
    assert o.v_d == pytest.approx(0.5 * math.cos(th + phi))  # eq. 23, alpha = 0
    assert o.omega_d == pytest.approx(P0.k_theta * (delta_d - phi - th))  # kappa = 0


def test_curvature_feed_forward_on_an_arc():
    radius = 2.0
    phi = np.radians(np.arange(0.0, 180.1, 0.5))
    arc = Path(np.stack([radius * np.sin(phi), radius * (1 - np.cos(phi))], axis=1))
    g = Guidance(arc)
    g.reset(radius * math.pi / 4)
    x, y = radius * math.sin(math.pi / 4), radius * (1 - math.cos(math.pi / 4))
    o = g.step(x, y, math.pi / 4, 0.5, 0.02)  # on the path, aligned
    assert o.omega_d == pytest.approx(0.5 / radius, rel=0.02) and abs(o.lateral) < 1e-3


@pytest.mark.parametrize("path", [STRAIGHT, Path(np.stack([3 * np.sin(np.linspace(0, 3, 400)),
                                                             3 * (1 - np.cos(np.linspace(0, 3, 400)))], 1))])
@pytest.mark.parametrize("y0", [1.0, -1.0])
def test_lateral_error_decreases_monotonically_with_ideal_heading(path, y0):
    """Eq. 20-22: with theta = theta_d, V1 = y_e^2 / 2 decreases (until discretisation level)."""
    outs = kinematic_run(path, y0, ideal_heading=True, t_end=8.0)
    lat = np.abs([o.lateral for o in outs])
    assert lat[0] == pytest.approx(1.0, abs=1e-3)
    big = lat > 1e-3
    stop = np.argmin(big) if not big.all() else len(lat)
    assert stop > 10 and np.all(np.diff(lat[:stop]) < 0.0)
    assert np.all(lat[stop:] < 2e-3)  # and it stays there


def test_closed_loop_u_and_v_from_the_papers_start_offset():
    for path in (u_path(), v_path()):
        outs = kinematic_run(path, 0.2)
        assert outs[-1].done and outs[-1].progress >= path.length - P0.goal_tolerance
        lat = np.array([o.lateral for o in outs])
        t = np.arange(len(outs)) * 0.02
        assert np.all(np.abs(lat[t > 5.0]) < 0.01)  # 1 cm once converged, through the turns
        lon = np.array([o.longitudinal for o in outs])
        cruise = np.array([o.progress for o in outs]) < path.length - P0.v_max / P0.goal_gain
        # k_s closes the along-track gap (until the stop at the end slows the robot on purpose)
        assert np.abs(lon[(t > 8.0) & cruise]).max() < np.abs(lon[cruise]).max()


def test_speed_decelerates_to_the_end_of_the_path():
    """Near the end v_d is capped by goal_gain * (distance left), never below goal_speed before
    the latch: the robot arrives slow enough to stop at the end, not its braking distance past."""
    g = Guidance(STRAIGHT)
    g.reset(18.0)
    caps = []
    for s in np.arange(18.0, 19.97, 0.01):
        o = g.step(float(s), 0.0, 0.0, 0.5, 0.02)
        assert not o.done
        cap = max(P0.goal_gain * (20.0 - s), P0.goal_speed)
        assert o.v_d <= cap + 1e-12
        caps.append(o.v_d)
    assert caps[0] == pytest.approx(min(P0.v_max, 0.5 + P0.k_s * 0.0), abs=0.2)
    assert np.all(np.diff(caps[-150:]) <= 1e-12)            # slowing all the way in
    assert caps[-1] == pytest.approx(P0.goal_speed)
    assert g.step(19.98, 0.0, 0.0, 0.05, 0.02).done


@pytest.mark.parametrize("path_name", ["u", "v"])
def test_closed_loop_comes_to_rest_at_the_end_of_the_path(path_name):
    """The simulated robot (default plant, terrain and gains) stops within the tracking
    accuracy (2 cm) of the path's end, measured along the end tangent once at rest."""
    from crawler_sm_adrc.core import simulate

    sc = simulate.make_scenario(path_name)
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, stop_speed=0.001, settle_time=4.0))
    r = simulate.run(sc)
    p = sc.path
    tangent = np.array([p.x[-1] - p.x[-2], p.y[-1] - p.y[-2]])
    tangent /= np.linalg.norm(tangent)
    past_end = float(np.dot([r["x"][-1] - p.x[-1], r["y"][-1] - p.y[-1]], tangent))
    assert r.done and abs(r["v"][-1]) < 0.005
    assert abs(past_end) < 0.02, f"at rest {past_end * 100:+.1f} cm from the end of the {path_name} path"


def test_end_of_path_stops_and_latches_until_reset():
    g = Guidance(STRAIGHT)
    g.reset(19.5)
    o = g.step(19.9, 0.1, 0.0, 0.5, 0.02)
    assert not o.done and o.v_d > 0.0
    o = g.step(19.98, 0.1, 0.0, 0.5, 0.02)  # within goal_tolerance of the end
    assert o.done and o.v_d == 0.0 and o.omega_d == 0.0
    o = g.step(19.5, 0.4, 1.0, 0.5, 0.02)  # rolled back, turned: still done (latched)
    assert o.done and o.v_d == 0.0 and o.omega_d == 0.0 and o.progress == pytest.approx(19.5)
    g.reset(19.0)
    assert not g.step(19.5, 0.1, 0.0, 0.5, 0.02).done
    g.step(25.0, 0.0, 0.0, 0.5, 0.02)  # past the end also counts
    assert g.done
    g.set_path(Path([(19.5, 0.0), (40.0, 0.0)]))
    assert not g.step(19.6, 0.0, 0.0, 0.5, 0.02).done


def test_reference_point_moves_at_v0_and_holds_at_the_end():
    g = Guidance(STRAIGHT)
    o = g.step(1.0, 0.0, 0.0, 0.0, 123.0)  # dt of the first step is ignored
    assert o.longitudinal == 0.0 and o.progress == pytest.approx(1.0)
    for _ in range(100):
        o = g.step(1.0, 0.0, 0.0, 0.0, 0.02)
    assert o.longitudinal == pytest.approx(100 * 0.02 * P0.v0)  # standing still: falls behind
    o = g.step(1.0, 0.0, 0.0, 0.0, 1000.0)
    assert o.longitudinal == pytest.approx(STRAIGHT.length - 1.0)  # held at the path's end
    ahead = Guidance(STRAIGHT)
    ahead.step(1.0, 0.0, 0.0, 0.5, 0.02)
    o = ahead.step(1.5, 0.0, 0.0, 0.5, 0.02)
    assert o.longitudinal == pytest.approx(0.01 - 0.5)  # ahead of the reference: negative


def test_along_track_gain_and_saturation():
    base = dataclasses.replace(P0, k_s=0.0)
    for ks in (0.0, 0.3):
        g = Guidance(STRAIGHT, dataclasses.replace(base, k_s=ks))
        g.step(1.0, 0.0, 0.2, 0.0, 0.02)
        o = g.step(1.0, 0.0, 0.2, 0.0, 2.0)  # 1 m behind
        assert o.v_d == pytest.approx(0.5 * math.cos(0.2) + ks * 1.0)
    g = Guidance(STRAIGHT, dataclasses.replace(P0, k_s=5.0))
    g.step(1.0, 0.0, 0.0, 0.0, 0.02)
    assert g.step(1.0, 0.0, 0.0, 0.0, 4.0).v_d == P0.v_max
    o = Guidance(STRAIGHT).step(3.0, 0.1, 2.5, 0.5, 0.02)  # facing backwards
    assert o.v_d == 0.0 and o.omega_d == -P0.omega_max  # turn on the spot, saturated


def test_non_finite_input_gives_zero_command_and_a_flag():
    g = Guidance(STRAIGHT)
    good = g.step(1.0, 0.1, 0.0, 0.5, 0.02)
    for bad in [(math.nan, 0.1, 0.0, 0.5, 0.02), (1.0, math.inf, 0.0, 0.5, 0.02),
                (1.0, 0.1, math.nan, 0.5, 0.02), (1.0, 0.1, 0.0, -math.inf, 0.02),
                (1.0, 0.1, 0.0, 0.5, math.nan), (1.0, 0.1, 0.0, 0.5, -0.02), (None, 0.1, 0.0, 0.5, 0.02)]:
        o = g.step(*bad)
        assert (o.v_d, o.omega_d, o.valid) == (0.0, 0.0, False)
        assert math.isnan(o.lateral) and o.progress == good.progress
    o = g.step(1.0, 0.1, 0.0, 0.5, 0.02, math.nan)
    assert not o.valid
    assert g.step(1.02, 0.1, 0.0, 0.5, 0.02).valid  # recovers


def test_parameters_change_live_and_are_checked():
    g = Guidance(STRAIGHT)
    g.reset(5.0)
    g.step(5.0, 0.1, 0.0, 0.5, 0.02)
    g.params = dataclasses.replace(P0, search_ahead=0.1, search_back=0.0)  # window: 10 cm ahead
    assert g.step(6.0, 0.1, 0.0, 0.5, 0.02).progress == pytest.approx(5.1, abs=0.011)
    with pytest.raises(ParameterError, match="k_theta"):
        g.params = dataclasses.replace(P0, k_theta=0.0)
    assert g.params.search_ahead == 0.1  # a refused set keeps the old parameters


def test_parameters_are_validated():
    with pytest.raises(ParameterError, match="lambda1"):
        Guidance(STRAIGHT, GuidanceParams(lambda1=-1.0))
    with pytest.raises(ParameterError, match="search_ahead"):
        validate(GuidanceParams, {"search_ahead": 0.0})
    with pytest.raises(TypeError, match="Path"):
        Guidance([(0, 0), (1, 0)])
    with pytest.raises(ValueError, match="s_hint"):
        Guidance(STRAIGHT).reset(math.inf)


def test_batched_equals_scalar():
    rng = np.random.default_rng(3)
    path = u_path()
    n, dt = 12, 0.05
    x = rng.uniform(-0.3, 4.0, n)
    y = rng.uniform(-0.8, 0.8, n)
    th = rng.uniform(-1.0, 1.0, n)
    v = rng.uniform(0.0, 0.6, n)
    phi = rng.uniform(-0.05, 0.05, n)
    batch = Guidance(path)
    singles = [Guidance(path) for _ in range(n)]
    done_seen = 0
    for k in range(700):
        xs, ys = x.copy(), y.copy()
        if k == 40:
            xs[3] = np.nan  # one robot loses its pose for a step
        ob = batch.step(xs, ys, th, v, dt, phi)
        for i, g in enumerate(singles):
            os_ = g.step(float(xs[i]), float(ys[i]), float(th[i]), float(v[i]), dt, float(phi[i]))
            for f in GuidanceOutput._fields:
                a, b = getattr(os_, f), getattr(ob, f)[i]
                assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-9), (k, i, f)
        th = th + ob.omega_d * dt
        v = ob.v_d
        x, y = x + v * np.cos(th) * dt, y + v * np.sin(th) * dt
        done_seen += bool(ob.done.any() and not ob.done.all())
    assert done_seen > 0 and ob.done.all()  # robots finish one by one, each latched


def test_batched_swarm_size_is_fixed_until_reset():
    g = Guidance(STRAIGHT)
    g.step(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.02)
    with pytest.raises(ValueError, match="reset"):
        g.step(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), 0.02)
    g.reset(np.zeros(4))
    assert g.step(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), 0.02).v_d.shape == (4,)


def test_noise_aware_lambda1_caps_the_approach_angle_noise():
    from crawler_sm_adrc.core.guidance import effective_lambda1

    p = validate(GuidanceParams, {"approach_noise": 0.03})
    assert effective_lambda1(p, 0.0) == p.lambda1                       # noise unknown
    assert effective_lambda1(p, 0.001) == p.lambda1                     # small noise: as set
    assert effective_lambda1(p, 0.02) == pytest.approx(0.03 / (p.lambda2 * 0.02))
    off = validate(GuidanceParams, {"approach_noise": 0.0})
    assert effective_lambda1(off, 0.02) == off.lambda1
    # the step uses it: near the path the approach angle is about lambda1 lambda2 y_e
    g = Guidance(STRAIGHT, p)
    g.position_noise = 0.02
    o = g.step(2.0, 0.004, 0.0, 0.5, 0.02)
    lam = 0.03 / (p.lambda2 * 0.02)
    assert o.theta_d == pytest.approx(-math.atan(lam * p.lambda2 * 0.004 / (1 + p.lambda2 * 0.004)))
    g.position_noise = 0.0
    o = g.step(2.0, 0.004, 0.0, 0.5, 0.02)
    assert o.theta_d == pytest.approx(-math.atan(p.lambda1 * p.lambda2 * 0.004 / (1 + p.lambda2 * 0.004)))
    with pytest.raises(ValueError, match="position_noise"):
        g.position_noise = -0.01
