"""Closed loop of the whole core: guidance + SM-ADRC + plant + terrain + sensors.

Bounds come from measured runs (docs/simulate numbers in the README): they are set with margin
above what the default gains achieve, well below what a broken loop gives (a controller that
does not track leaves the path by metres, one that chatters never reaches the end).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import stack_gains
from crawler_sm_adrc.core.gainfile import load_gains_file

SMA = {p: load_gains_file(config_path("gains", f"{p}_sma.yaml")) for p in ("u", "v")}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for p in ("u", "v"):
        sc = simulate.make_scenario(p)
        out[p] = simulate.run(sc, *SMA[p], terrain_seed=3, sensor_seed=3)
    return out


@pytest.mark.parametrize("path", ["u", "v"])
def test_trial_reaches_the_end_and_stops(runs, path):
    r = runs[path]
    assert r.done and not r.diverged
    assert abs(r.series["v"][-1]) < 0.05
    sc = simulate.make_scenario(path)
    assert r.series["progress"][-1] > sc.path.length - 0.1
    # the run's end is the robot's own latch (guidance on the measured pose), then rest
    k = int(np.searchsorted(r.t, r.goal_time))
    assert r.t[k] == r.goal_time and 0.0 <= r.t[-1] - r.goal_time <= sc.sim.settle_time
    assert r.series["progress"][k] > sc.path.length - sc.guidance.goal_tolerance - 0.05


@pytest.mark.parametrize("path", ["u", "v"])
def test_trial_tracks_within_measured_bounds(runs, path):
    m = runs[path].metrics
    # Starts 20 cm off the path: the whole-run max lateral error is the offset itself.
    assert m["whole"]["max_lateral"] == pytest.approx(0.2, abs=0.02)
    conv = m["converged"]
    assert conv is not None and m["converge_time"] < 8.0
    # Measured (SMA gains, seed 3): mean lateral 0.9 / 1.4 cm (U / V), max lateral 5.0 / 6.3 cm,
    # mean position 2.5 / 4.0 cm (mostly the along-track lag that 5 % track slip on 'grass'
    # leaves against the reference point moving at v0), max yaw 0.69 rad (the approach turn).
    assert conv["mean_lateral"] < 0.03
    assert conv["max_lateral"] < 0.10
    assert conv["mean_position"] < 0.08
    assert conv["max_yaw"] < 1.0


def test_same_seed_same_run_other_seed_other_ground():
    sc = simulate.make_scenario("u", sim={"t_max": 6.0})
    a = simulate.run(sc, *SMA["u"], terrain_seed=5, sensor_seed=5)
    b = simulate.run(sc, *SMA["u"], terrain_seed=5, sensor_seed=5)
    c = simulate.run(sc, *SMA["u"], terrain_seed=6, sensor_seed=5)
    np.testing.assert_array_equal(a.series["x"], b.series["x"])
    assert not np.array_equal(a.series["x"], c.series["x"])


@pytest.mark.parametrize("sensors", ["default", "rtk"])
def test_batch_equals_single_runs(sensors):
    """One set of equations: N robots in arrays = N runs in floats, to rounding (the
    localisation filter's too, with held and late fixes)."""
    sc = simulate.make_scenario("v", sensors=sensors, sim={"t_max": 8.0})
    from crawler_sm_adrc.core.smadrc import ChannelGains
    lin0, ang0 = SMA["v"]
    lins = [lin0, dataclasses.replace(lin0, k1=150.0, b0=25.0), dataclasses.replace(lin0, k2=60.0)]
    angs = [ang0, dataclasses.replace(ang0, k1=90.0), dataclasses.replace(ang0, b0=30.0, beta1=150.0)]
    batch = simulate.run_batch(sc, stack_gains(lins), stack_gains(angs), 3, terrain_seed=2, sensor_seed=2)
    for i in range(3):
        single = simulate.run(sc, lins[i], angs[i], terrain_seed=2, sensor_seed=2)
        n = len(single.t)
        for key in ("x", "y", "theta", "u_left", "u_right", "z3_v", "lateral"):
            np.testing.assert_allclose(batch.series[key][:n, i], single.series[key], rtol=1e-9, atol=1e-9,
                                       err_msg=f"robot {i}, {key}")
        want = np.inf if single.goal_time is None else single.goal_time
        assert batch.goal_time[i] == want, f"robot {i}: the goal latch's time"
    assert isinstance(ChannelGains(), ChannelGains)


def test_batch_records_only_the_requested_series_unchanged():
    sc = simulate.make_scenario("u", sim={"t_max": 2.0})
    full = simulate.run_batch(sc, None, None, 2, terrain_seed=3, sensor_seed=3)
    some = simulate.run_batch(sc, None, None, 2, terrain_seed=3, sensor_seed=3,
                              record=("heading", "u_left", "z3_w"))
    assert list(some.series) == ["heading", "u_left", "z3_w"]
    np.testing.assert_array_equal(some.t, full.t)
    for key in some.series:
        np.testing.assert_array_equal(some.series[key], full.series[key])
    np.testing.assert_array_equal(some.diverged, full.diverged)
    assert set(full.series) >= {"x", "progress", "lateral", "longitudinal", "heading"}
    with pytest.raises(ValueError, match="unknown series.*'speed'"):
        simulate.run_batch(sc, None, None, 2, record=("lateral", "speed"))


@pytest.mark.parametrize("scale", [0.7, 1.3])
@pytest.mark.parametrize("field", ["m", "J", "f", "mu"])
def test_robust_to_plant_perturbation(field, scale):
    """ADRC needs b0, not the plant: +-30 % on mass, inertia, friction still converges."""
    sc = simulate.make_scenario("u")
    plant = dataclasses.replace(sc.plant, **{field: getattr(sc.plant, field) * scale})
    sc = dataclasses.replace(sc, plant=plant)
    r = simulate.run(sc, *SMA["u"], terrain_seed=4, sensor_seed=4)
    assert r.done and not r.diverged, f"{field} x{scale}"
    conv = r.metrics["converged"]
    assert conv is not None and conv["mean_position"] < 0.15, f"{field} x{scale}: {conv}"


def test_robust_to_extra_delay():
    sc = simulate.make_scenario("u")
    sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, delay_steps=sc.plant.delay_steps + 1))
    r = simulate.run(sc, *SMA["u"], terrain_seed=4, sensor_seed=4)
    assert r.done and not r.diverged
    assert r.metrics["converged"]["mean_position"] < 0.15


def test_bad_scenario_input_is_named():
    with pytest.raises(ParameterError, match="t_max"):
        simulate.make_scenario("u", sim={"t_max": -1.0})
    with pytest.raises(ParameterError, match="nosuchfield"):
        simulate.make_scenario("u", sim={"nosuchfield": 1.0})
    with pytest.raises(ParameterError, match="n must be"):
        simulate.run_batch(simulate.make_scenario("u"), None, None, 0)


@pytest.mark.parametrize("engine", ["single", "numpy", "compiled"])
def test_a_period_of_command_latency_is_a_period_more_of_plant_delay(engine):
    """command_latency (the nodes' real-time hop) delays every command by whole periods, the
    same as the plant's own delay line: latency 1 on delay d is delay d + 1, bit for bit."""
    if engine == "compiled":
        pytest.importorskip("numba")
    late = simulate.make_scenario("u", sim={"t_max": 5.0, "command_latency": 1})
    base = simulate.make_scenario("u", sim={"t_max": 5.0})
    longer = dataclasses.replace(base, plant=dataclasses.replace(base.plant, delay_steps=base.plant.delay_steps + 1))
    if engine == "single":
        a = simulate.run(late, *SMA["u"], terrain_seed=2, sensor_seed=2)
        b = simulate.run(longer, *SMA["u"], terrain_seed=2, sensor_seed=2)
        c = simulate.run(base, *SMA["u"], terrain_seed=2, sensor_seed=2)
    else:
        lin, ang = (stack_gains([g, g]) for g in SMA["u"])
        a, b, c = (simulate.run_batch(sc, lin, ang, 2, terrain_seed=2, sensor_seed=2, engine=engine)
                   for sc in (late, longer, base))
    for key in ("x", "y", "theta", "u_left", "u_right"):
        np.testing.assert_array_equal(a.series[key], b.series[key], err_msg=key)
    assert not np.array_equal(a.series["x"], c.series["x"])


def test_command_latency_is_a_whole_number_of_periods():
    with pytest.raises(ParameterError, match="command_latency"):
        simulate.make_scenario("u", sim={"command_latency": -1})
