"""The package's loop on the stand-in robot: identification fits it well but not exactly (it is
not of the identified family), the shipped gains follow the U path on both presets, and on the
heavy, slow one they ring in the excitation's first omega step."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE, load_gains_file
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.resources import resolve
from crawler_sm_adrc.core.sensors import SensorModel
from crawler_sm_adrc.core.smadrc import ControllerConfig, VelocityController
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params
from crawler_sm_adrc.identify import cut_segments, identify
from crawler_sm_adrc.identify.excitation import Excitation, ExcitationParams
from crawler_sm_adrc.identify.segments import Series
from crawler_sm_adrc.standin import load_standin_params, make_robot

NOMINAL = "config/standin/nominal.yaml"
HEAVY = "config/standin/heavy_slow.yaml"
DT = 0.01
SHIPPED = load_gains_file(resolve(DEFAULT_GAINS_FILE))
GRASS = load_terrain_params("grass")


def _open_loop(preset, excitation, seed=1):
    ex = Excitation(excitation)
    robot = make_robot(load_standin_params(preset), Terrain(GRASS, seed), DT)
    robot.reset(0.0, 0.0, 0.0)
    keys = ("t", "u_left", "u_right", "v", "omega", "v_left", "v_right", "i_left", "i_right")
    n = int(ex.duration / DT)
    out = {k: np.empty(n) for k in keys}
    for k in range(n):
        ul, ur = ex.track_volts(*ex.at(k * DT)[:2])
        for key, value in zip(keys, (k * DT, ul, ur, robot.v, robot.omega, robot.v_left,
                                     robot.v_right, robot.i_left, robot.i_right)):
            out[key][k] = value
        robot.step(ul, ur)
    return Series("standin", DT, *(out[k] for k in keys))


@pytest.mark.slow
def test_identification_runs_through_and_leaves_a_residual():
    """The identified family cannot reproduce the stand-in exactly: the held-out fit stays
    below the 97-99 % it reaches on a robot of its own family (test/identify)."""
    short = ExcitationParams(mode="voltage", uv_amp=4.0, uw_amp=4.0, step_time=1.5, chirp_time=8.0,
                             prbs_time=14.0)
    series = _open_loop(HEAVY, short)
    segments, notes = cut_segments([series], load_standin_params(HEAVY).u_bus)
    r = identify(segments, load_plant_params("default"), notes=notes, terrain_skid=GRASS.skid_mean,
                 delays=(2, 3, 4, 5, 6))
    fits = r.fit_held_out
    assert min(fits.values()) < 95.0, fits
    assert min(fits.values()) > 40.0, fits


@pytest.mark.parametrize("preset", [NOMINAL, HEAVY])
def test_shipped_gains_follow_the_u_path(preset):
    sc = simulate.make_scenario("u", plant=preset)
    r = simulate.run(sc, *SHIPPED, terrain_seed=11, sensor_seed=11)
    assert r.done and not r.diverged
    conv = r.metrics["converged"]
    assert conv["mean_lateral"] < 0.015 and conv["max_lateral"] < 0.08


def _first_omega_step(preset, seed=1):
    """Peak of the measured and the true yaw rate in the excitation's first omega step
    (reference mode, config/excite.yaml's amplitudes), under the shipped gains."""
    ex = Excitation(ExcitationParams(mode="reference", v_amp=0.4, w_amp=0.6, max_turn_rate=0.9))
    start = 4 * ex.p.step_time                  # after the v steps
    robot = make_robot(load_standin_params(preset), Terrain(GRASS, seed), DT)
    robot.reset(0.0, 0.0, 0.0)
    sensors = SensorModel(seed=seed)
    controller = VelocityController(*SHIPPED, ControllerConfig())
    measured = true = 0.0
    for k in range(int((start + ex.p.step_time) / DT)):
        m = sensors.measure(k * DT, robot)
        v_ref, w_ref, _ = ex.at(k * DT)
        robot.step(*controller.step(m.v, m.omega, v_ref, w_ref))
        if k * DT >= start:
            measured, true = max(measured, m.omega), max(true, robot.omega)
    return measured / ex.p.w_amp, true / ex.p.w_amp


def test_shipped_gains_ring_on_the_heavy_slow_stand_in_only():
    """On the heavy, slow robot the 0.6 rad/s step overshoots by more than half, and the
    encoders' yaw rate (what the controller and crawler_excite's limit see) passes the
    0.9 rad/s limit; on the nominal one neither."""
    limit = 0.9              # 1.5 x the 0.6 rad/s step: an overshoot of more than half
    measured, true = _first_omega_step(HEAVY)
    assert measured > limit and true > limit, (measured, true)
    measured, true = _first_omega_step(NOMINAL)
    assert measured < limit and true < limit, (measured, true)
