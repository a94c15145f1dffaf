"""Sensor model: rates (held between samples), noise statistics, determinism, encoders see the
tracks (skid included), bad input, presets."""

from __future__ import annotations

import dataclasses
import math
import os
import sys

import numpy as np
import pytest

os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)  # see test_plant.py

from crawler_sm_adrc.core.params import ParameterError  # noqa: E402
from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams  # noqa: E402
from crawler_sm_adrc.core.sensors import SensorModel, SensorParams, load_sensor_params  # noqa: E402
from crawler_sm_adrc.core.terrain import Terrain, TerrainParams  # noqa: E402

DT = 0.01
QUIET = SensorParams(pose_noise=0.0, heading_noise=0.0, track_speed_noise=0.0)


def readings(sensor, plant, seconds, u=(6.0, 7.0)):
    out = []
    for k in range(int(round(seconds / DT))):
        out.append(sensor.measure(k * DT, plant))
        plant.step(*u)
    return out


def test_pose_at_the_pose_rate_velocities_at_the_encoder_rate():
    sensor = SensorModel(SensorParams(pose_rate=20.0, encoder_rate=50.0), seed=1)
    out = readings(sensor, CrawlerPlant(PlantParams(), dt=DT), 1.0)
    assert len({r.x for r in out}) == 20 and len({r.pose_time for r in out}) == 20
    assert len({r.v for r in out}) == 50 and len({r.twist_time for r in out}) == 50
    for r in out:  # held samples are never newer than the reading, nor older than one period
        assert 0.0 <= r.t - r.pose_time < 1 / 20 + 1e-9
        assert 0.0 <= r.t - r.twist_time < 1 / 50 + 1e-9


def test_without_noise_the_reading_is_the_state_when_sampled():
    plant = CrawlerPlant(PlantParams(), dt=DT)
    sensor = SensorModel(QUIET)
    states = {}
    for k in range(100):
        states[k * DT] = (plant.x, plant.y, plant.theta, plant.v_left, plant.v_right)
        r = sensor.measure(k * DT, plant)
        x, y, th, _, _ = states[r.pose_time]
        assert (r.x, r.y, r.theta) == (x, y, th)
        _, _, _, vl, vr = states[r.twist_time]
        assert r.v == pytest.approx((vl + vr) / 2, abs=1e-15)
        assert r.omega == pytest.approx((vr - vl) / plant.params.b, abs=1e-12)
        plant.step(4.0, 10.0)   # u_w = 3 V: past breakaway, turning
    assert r.omega > 0.1


def test_noise_statistics_match_the_parameters():
    n = 20000
    params = SensorParams(pose_noise=0.03, heading_noise=0.02, track_speed_noise=0.05)
    plant = CrawlerPlant(PlantParams(), dt=DT, shape=n)
    plant.reset(1.0, -2.0, 0.5, v=0.4, omega=0.1)
    r = SensorModel(params, seed=3, shape=n).measure(0.0, plant)
    for got, true, std in ((r.x, 1.0, 0.03), (r.y, -2.0, 0.03), (r.theta, 0.5, 0.02),
                           (r.v, 0.4, 0.05 / math.sqrt(2)), (r.omega, 0.1, 0.05 * math.sqrt(2) / 0.5)):
        err = np.asarray(got) - true
        assert abs(err.mean()) < 4 * std / math.sqrt(n)
        assert err.std() == pytest.approx(std, rel=0.03)
    # Independent channels: x and y noise uncorrelated.
    assert abs(np.corrcoef(r.x, r.y)[0, 1]) < 0.05


def test_same_seed_same_noise_other_seed_other_noise():
    def trace(seed):
        return [tuple(r[:6]) for r in readings(SensorModel(SensorParams(), seed=seed),
                                              CrawlerPlant(PlantParams(), dt=DT), 0.5)]
    assert trace(4) == trace(4)
    assert trace(4) != trace(5)
    # The seed argument overrides params.seed; reset() replays the stream.
    sensor = SensorModel(SensorParams(seed=9))
    plant = CrawlerPlant(PlantParams(), dt=DT)
    first = sensor.measure(0.0, plant)
    sensor.reset()
    assert sensor.measure(0.0, plant) == first
    assert SensorModel(SensorParams(seed=9)).measure(0.0, plant) == first


def test_noise_is_the_seeded_stream_drawn_reading_by_reading():
    """Blocks of normals (drawn ahead, served in order) give the numbers one draw per reading
    gives: a pose fix takes 3, an encoder sample 2, from the seed's stream, for >1 block."""
    p = SensorParams(pose_rate=20.0, encoder_rate=100.0)
    plant = CrawlerPlant(PlantParams(), dt=DT)
    out = readings(SensorModel(p, seed=3), plant, 12.0)
    rng = np.random.default_rng(3)
    plant = CrawlerPlant(PlantParams(), dt=DT)
    for k, r in enumerate(out):
        if k % 5 == 0:
            nx, ny, nt = rng.standard_normal(3)
            pose = (plant.x + p.pose_noise * nx, plant.y + p.pose_noise * ny,
                    plant.theta + p.heading_noise * nt)
        nl, nr = p.track_speed_noise * rng.standard_normal(2)
        v_l, v_r = plant.v_left + nl, plant.v_right + nr
        assert (r.x, r.y, r.theta) == pose
        assert (r.v, r.omega) == (0.5 * (v_l + v_r), (v_r - v_l) / plant.params.b)
        plant.step(6.0, 7.0)


def test_batched_readings_have_the_plant_shape():
    plant = CrawlerPlant(PlantParams(), dt=DT, shape=5)
    out = readings(SensorModel(SensorParams(), seed=2, shape=5), plant, 0.2, u=(np.full(5, 6.0), np.arange(5.0)))
    for field in ("x", "y", "theta", "v", "omega"):
        assert np.shape(getattr(out[-1], field)) == (5,)
    assert len(np.unique(out[-1].x)) == 5


def test_encoders_see_the_track_so_skid_reads_fast():
    terrain = Terrain(TerrainParams(bump_height=0.0, slope=0.0, skid_mean=0.1, skid_var=0.0,
                                    resist_var=0.0, slip_angle_lateral=0.0), seed=1)
    plant = CrawlerPlant(PlantParams(), terrain, dt=DT)
    sensor = SensorModel(QUIET)
    r = readings(sensor, plant, 2.0, u=(6.0, 6.0))[-1]
    assert r.v == pytest.approx(1.1 * plant.v, rel=1e-3)


def test_bad_use_is_refused():
    sensor = SensorModel(SensorParams())
    plant = CrawlerPlant(PlantParams(), dt=DT)
    sensor.measure(1.0, plant)
    with pytest.raises(ValueError, match="backwards"):
        sensor.measure(0.5, plant)
    with pytest.raises(ValueError, match="finite"):
        sensor.measure(float("nan"), plant)
    with pytest.raises(ValueError, match="shape"):
        SensorModel(SensorParams(), shape=3).measure(0.0, plant)
    with pytest.raises(ValueError, match="seed"):
        SensorModel(SensorParams(), seed=-1)


def test_presets_load_complete(tmp_path):
    assert load_sensor_params("default") == SensorParams()
    fields = {f.name: getattr(SensorParams(), f.name) for f in dataclasses.fields(SensorParams)}
    del fields["encoder_rate"]
    fields["pose_rate"] = 0.0
    (tmp_path / "s.yaml").write_text("\n".join(f"{k}: {v}" for k, v in fields.items()))
    with pytest.raises(ParameterError) as err:
        load_sensor_params(str(tmp_path / "s.yaml"))
    assert "missing parameter 'encoder_rate'" in str(err.value) and "'pose_rate'" in str(err.value)


def test_odometry_readings_at_the_odom_rate_are_held_in_between():
    sensor = SensorModel(dataclasses.replace(QUIET, pose_rate=10.0, encoder_rate=100.0, odom_rate=50.0))
    out = readings(sensor, CrawlerPlant(PlantParams(), dt=DT), 1.0)
    assert len({id(r) for r in out}) == 50                 # a new reading every other step
    assert all(out[k] is out[k - 1] for k in range(1, 100, 2))
    assert len({r.x for r in out}) == 10


@pytest.mark.parametrize("hold", [True, False])
def test_a_fix_arrives_pose_latency_after_it_was_taken(hold):
    sensor = SensorModel(dataclasses.replace(QUIET, pose_rate=10.0, odom_rate=50.0, pose_latency=0.06,
                                             pose_hold=hold))
    plant = CrawlerPlant(PlantParams(), dt=DT)
    plant.reset(0.0, 0.0, 0.0, v=0.5)
    truth = {}
    for k in range(100):
        truth[round(k * DT, 9)] = plant.x
        r = sensor.measure(k * DT, plant)
        if k and r.t == k * DT:
            # the newest fix taken at least 60 ms ago (the first one at once)
            taken = max(0.0, math.floor((r.t - 0.06 + 1e-9) * 10.0) / 10.0)
            assert r.pose_time == pytest.approx(taken)
            if hold:
                assert r.x == truth[round(taken, 9)]
            else:   # carried forward by the measured twist from when it was taken
                assert r.x == pytest.approx(plant.x, abs=0.01) and r.x > truth[round(taken, 9)]
        plant.step(3.0, 3.0)


def test_rtk_preset_loads_complete():
    p = load_sensor_params("rtk")
    assert (p.pose_rate, p.odom_rate, p.pose_hold) == (10.0, 50.0, True) and p.pose_latency > 0.0
