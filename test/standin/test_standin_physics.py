"""The stand-in robot's physics against its own equations (docs/standin.md S0-S9)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.plant import PlantParams
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params
from crawler_sm_adrc.standin import (StandinParams, StandinRobot, is_standin_preset,
                                     load_robot_params, load_standin_params, make_robot,
                                     shear_traction)

NOMINAL = "config/standin/nominal.yaml"
HEAVY = "config/standin/heavy_slow.yaml"
FLAT = dataclasses.replace(load_standin_params(NOMINAL), delay_jitter=0.0)


def _hold(robot, u, seconds):
    for _ in range(int(round(seconds / robot.dt))):
        robot.step(*u)


def test_presets_load_and_are_told_apart_from_core_presets():
    for name in (NOMINAL, HEAVY, str(config_path("standin", "heavy_slow.yaml"))):
        assert is_standin_preset(name)
        assert isinstance(load_robot_params(name), StandinParams)
    assert isinstance(load_robot_params("default"), PlantParams)
    assert not is_standin_preset("config/plant/default.yaml")
    assert load_standin_params("heavy_slow") == load_standin_params(HEAVY)


def test_a_preset_missing_a_field_is_refused_naming_it(tmp_path):
    text = config_path("standin", "nominal.yaml").read_text().replace("shear_K:", "shear_k:")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ParameterError, match="shear"):
        load_standin_params(bad)


@pytest.mark.parametrize("v, omega", [(0.5, 0.0), (0.3, 0.4), (0.0, -0.6), (-0.4, 0.2)])
def test_steady_command_holds_its_steady_state(v, omega):
    """S1-S8 at rest, solved by inverting each law, is where the integration settles."""
    r = StandinRobot(FLAT, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    u = r.steady_command(v, omega)
    _hold(r, u, 8.0)
    assert r.v == pytest.approx(v, abs=2e-4)
    assert r.omega == pytest.approx(omega, abs=2e-4)
    # a robot reset in that motion stays in it
    r.reset(1.0, 2.0, 0.3, v=v, omega=omega)
    assert (r.u_left, r.u_right) == pytest.approx(u)
    _hold(r, u, 1.0)
    assert (r.v, r.omega) == pytest.approx((v, omega), abs=2e-4)


def test_steady_drive_matches_the_motor_and_force_balance():
    """On flat ground at a held voltage: u = R_a i + k_e gear v_t / r (S1 at rest) and the
    traction carries the rolling resistance (S5 at rest), the encoders reading more than the
    ground speed (a driving track slips forward)."""
    p = FLAT
    r = StandinRobot(p, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    _hold(r, (6.0, 6.0), 6.0)
    for side, i, vt in (("left", r.i_left, r.v_left), ("right", r.i_right, r.v_right)):
        assert 6.0 == pytest.approx(p.R_a * i + p.k_e * p.gear / p.r * vt, rel=1e-4), side
        assert vt > r.v + r.omega * p.b * (-0.5 if side == "left" else 0.5)
    N = 0.5 * p.m * p.g
    rolling = p.f_roll * N * (p.track_drag_left + p.track_drag_right) + p.c_roll * r.v
    assert r.F_left + r.F_right == pytest.approx(rolling, rel=2e-3)


def test_current_limit_holds():
    p = FLAT
    r = StandinRobot(p, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    peak = 0.0
    for k in range(300):
        u = 48.0 if (k // 50) % 2 == 0 else -48.0    # full bus, reversed every 0.5 s
        r.step(u, -u)
        peak = max(peak, abs(r.i_left), abs(r.i_right))
    assert peak == pytest.approx(p.i_max)            # reached, never exceeded


def test_shear_law_saturates():
    a = 0.7 / 0.025
    g0, slope0 = shear_traction(0.0, a)
    assert g0 == 0.0 and slope0 == pytest.approx(a / 2)
    sigmas = np.linspace(-1, 1, 401)
    G = np.array([shear_traction(s, a)[0] for s in sigmas])
    assert np.all(np.diff(G) > 0) and np.all(np.abs(G) < 1.0)
    assert shear_traction(1.0, a)[0] > 0.96
    # the slope is the derivative of G (the Jacobian the integration uses)
    for s in (-0.3, -1e-5, 2e-5, 0.01, 0.2):
        eps = 1e-7
        num = (shear_traction(s + eps, a)[0] - shear_traction(s - eps, a)[0]) / (2 * eps)
        assert shear_traction(s, a)[1] == pytest.approx(num, rel=1e-4)


def test_slip_saturates_traction_on_a_spinning_track():
    """Full voltage against a wall of resistance: the track spins, slip grows, the traction force
    stays below mu N and the ground speed far below the track's."""
    p = dataclasses.replace(FLAT, mu_traction=0.3, f_roll=0.2)
    r = StandinRobot(p, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    N = 0.5 * p.m * p.g
    top = 0.0
    for _ in range(200):
        r.step(30.0, 30.0)
        top = max(top, r.F_left, r.F_right)
    assert top <= p.mu_traction * N
    assert top > 0.9 * p.mu_traction * N
    assert r.v_left > 2.0 * r.v


def test_delay_jitters_by_one_period_and_is_seeded():
    p = load_standin_params(HEAVY)
    r = StandinRobot(p, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    for k in range(400):
        r.step(3.0 if k >= 100 else 0.0, 3.0 if k >= 100 else 0.0)
        if k == 100 + p.delay_periods - 1:
            assert r.u_left == 0.0           # nothing reaches the driver before the delay
    assert set(r.delays) == {p.delay_periods, p.delay_periods + 1}
    share = r.delays[p.delay_periods + 1] / sum(r.delays.values())
    assert share == pytest.approx(p.delay_jitter, abs=0.1)
    a = StandinRobot(p, None, 0.01)
    b = StandinRobot(p, None, 0.01)
    for k in range(200):
        u = math.sin(0.1 * k)
        a.step(u, -u)
        b.step(u, -u)
    assert a.delays == b.delays and a.theta == b.theta


def test_unequal_tracks_turn_the_robot():
    """The same volts on both tracks: equal tracks drive straight; a weaker left motor (it needs
    more current, so more of its volts go to R_a i) or a draggier left track turns the robot to
    the left, a draggier right track to the right."""
    equal = dataclasses.replace(FLAT, torque_left=1.0, torque_right=1.0, track_drag_left=1.0,
                                track_drag_right=1.0)
    cases = {"equal": equal, "weak left": dataclasses.replace(equal, torque_left=0.8),
             "drag left": dataclasses.replace(equal, track_drag_left=1.5),
             "drag right": dataclasses.replace(equal, track_drag_right=1.5)}
    heading = {}
    for name, p in cases.items():
        r = StandinRobot(p, None, 0.01)
        r.reset(0.0, 0.0, 0.0)
        _hold(r, (8.0, 8.0), 4.0)
        heading[name] = r.theta
    assert abs(heading["equal"]) < 1e-9
    assert heading["weak left"] > 1e-3
    assert heading["drag left"] > 1e-3
    assert heading["drag right"] == pytest.approx(-heading["drag left"], rel=1e-6)


def test_ground_varies_the_resistance():
    """On the seeded ground the same volts give other speeds at other places (S9), repeatably."""
    ground = Terrain(load_terrain_params("grass"), seed=4)
    speeds = []
    for y0 in (0.0, 3.0, -3.0):
        r = StandinRobot(FLAT, ground, 0.01)
        r.reset(0.0, y0, 0.0)
        _hold(r, (5.0, 5.0), 3.0)
        speeds.append(r.v)
    assert max(speeds) - min(speeds) > 0.002
    again = StandinRobot(FLAT, ground, 0.01)
    again.reset(0.0, 3.0, 0.0)
    _hold(again, (5.0, 5.0), 3.0)
    assert again.v == speeds[1]


def test_refuses_batches_and_speed_input():
    p = load_standin_params(NOMINAL)
    with pytest.raises(ValueError, match="one robot"):
        make_robot(p, None, 0.01, shape=4)
    with pytest.raises(ValueError, match="voltage"):
        StandinRobot(p, None, 0.01, input_mode="speed")
    sc = simulate.make_scenario("u", plant=NOMINAL)
    with pytest.raises(ValueError, match="one robot"):
        simulate.run_batch(sc, None, None, 2)


def test_non_finite_commands_are_counted_and_zeroed():
    r = StandinRobot(FLAT, None, 0.01)
    r.reset(0.0, 0.0, 0.0)
    r.step(float("nan"), 1.0)
    r.step(1.0, float("inf"))
    assert r.nonfinite_commands == 2
    _hold(r, (0.0, 0.0), 0.2)
    assert math.isfinite(r.v) and math.isfinite(r.omega)
