"""Seeded terrain: determinism, flat means no disturbance, signs of the disturbances, lookups
for one robot equal lookups for many, presets."""

from __future__ import annotations

import dataclasses
import math
import os
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)  # see test_plant.py

from crawler_sm_adrc.core.params import ParameterError, validate  # noqa: E402
from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams  # noqa: E402
from crawler_sm_adrc.core.terrain import Body, Terrain, TerrainParams, load_terrain_params  # noqa: E402

BODY = Body(m=105.0, d=0.25, g=9.81, F_f=51.5, v_eps=0.01)
GRASS = TerrainParams()
# A plane: the global slope alone, nothing else.
PLANE = TerrainParams(bump_height=0.0, slope=0.05, skid_mean=0.0, skid_var=0.0, resist_var=0.0,
                      slip_angle_lateral=0.0)


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(0)
    return rng.uniform(-15, 15, 2000), rng.uniform(-15, 15, 2000), rng.uniform(-math.pi, math.pi, 2000)


def test_same_seed_same_ground_other_seed_other_ground(points):
    x, y, th = points
    a, b, c = Terrain(GRASS, 1), Terrain(GRASS, 1), Terrain(GRASS, 2)
    np.testing.assert_array_equal(a.height(x, y), b.height(x, y))
    ea, eb, ec = (t.effects(x, y, th, 0.5 + 0 * x, 0.1 + 0 * x, BODY) for t in (a, b, c))
    for fa, fb in zip(ea, eb):
        np.testing.assert_array_equal(fa, fb)
    assert np.mean(np.abs(a.height(x, y) - c.height(x, y))) > 0.01
    assert np.mean(np.abs(ea.F_c - ec.F_c)) > 1.0


def test_ground_depends_on_position_only(points):
    x, y, th = points
    t = Terrain(GRASS, 3)
    first = t.effects(x[:10], y[:10], th[:10], 0.5 + 0 * x[:10], 0 * x[:10], BODY)
    t.effects(x, y, th, 0 * x, 0 * x, BODY)           # other lookups in between
    again = t.effects(x[:10], y[:10], th[:10], 0.5 + 0 * x[:10], 0 * x[:10], BODY)
    for fa, fb in zip(first, again):
        np.testing.assert_array_equal(fa, fb)


def test_flat_terrain_gives_no_disturbance(points):
    x, y, th = points
    flat = Terrain(load_terrain_params("flat"), 5)
    assert flat.is_flat
    e = flat.effects(x, y, th, 0.5 + 0 * x, 0.3 + 0 * x, BODY)
    for field in (e.F_c, e.M_c, e.phi):
        assert np.all(field == 0.0)
    assert np.all(e.resist_scale == 1.0) and np.all(e.skid_factor == 1.0)
    assert np.all(flat.height(x, y) == 0.0)
    # The plant on the flat preset is the plant on no terrain at all.
    a = CrawlerPlant(PlantParams(), flat, 0.01)
    b = CrawlerPlant(PlantParams(), None, 0.01)
    for k in range(200):
        a.step(6.0, 8.0)
        b.step(6.0, 8.0)
    assert (a.x, a.y, a.theta, a.v, a.omega) == (b.x, b.y, b.theta, b.v, b.omega)


def test_grass_statistics_are_plausible(points):
    x, y, th = points
    t = Terrain(GRASS, 7)
    pitch, roll = t.attitude(x, y, th)
    assert 0.3 < np.degrees(np.std(pitch)) < 4.0
    assert np.degrees(np.max(np.abs(pitch))) < 12.0 and np.degrees(np.max(np.abs(roll))) < 12.0
    soft = t.softness(x, y)
    assert np.all(np.abs(soft) < 1.0) and 0.3 < np.std(soft) < 0.9
    e = t.effects(x, y, th, 0.5 + 0 * x, 0 * x, BODY)
    assert np.all(e.skid_factor >= 1.0) and np.all(e.skid_factor <= 1 + GRASS.skid_mean + GRASS.skid_var + 1e-9)
    assert np.all(e.resist_scale > 0.0)
    assert np.std(e.skid_factor[0] - e.skid_factor[1]) > 1e-3     # the tracks see different ground
    assert 5.0 < np.std(e.F_c) < 300.0 and np.std(e.M_c) > 0.5
    assert np.max(np.abs(e.phi)) < 0.1


def test_gradient_is_the_slope_of_the_height(points):
    x, y, _ = points
    t = Terrain(GRASS, 8)
    h = 1e-3
    gx, gy = t.gradient(x, y)
    nx = (t.height(x + h, y) - t.height(x - h, y)) / (2 * h)
    ny = (t.height(x, y + h) - t.height(x, y - h)) / (2 * h)
    # Both come from the same analytic field, interpolated: they agree to the grid's resolution.
    assert np.sqrt(np.mean((gx - nx) ** 2 + (gy - ny) ** 2)) < 0.1 * np.sqrt(np.mean(gx ** 2 + gy ** 2))


def test_one_robot_lookups_equal_many(points):
    x, y, th = points
    t = Terrain(GRASS, 9)
    e = t.effects(x[:50], y[:50], th[:50], 0.4 + 0 * x[:50], -0.2 + 0 * x[:50], BODY)
    for i in range(50):
        s = t.effects(float(x[i]), float(y[i]), float(th[i]), 0.4, -0.2, BODY)
        for name in ("F_c", "M_c", "resist_scale", "phi"):
            assert getattr(s, name) == pytest.approx(getattr(e, name)[i], abs=1e-12), name
            assert isinstance(getattr(s, name), float)
        assert s.skid_factor == pytest.approx(tuple(e.skid_factor[:, i]), abs=1e-12)
        assert t.height(float(x[i]), float(y[i])) == pytest.approx(t.height(x, y)[i], abs=1e-12)


def _plane_heading(terrain, uphill_offset):
    gx, gy = terrain.gradient(0.0, 0.0)
    return math.atan2(gy, gx) + uphill_offset


def test_climbing_resists_and_descending_helps():
    t = Terrain(PLANE, 11)
    up, down = _plane_heading(t, 0.0), _plane_heading(t, math.pi)
    e_up = t.effects(0.0, 0.0, up, 0.5, 0.0, BODY)
    e_down = t.effects(0.0, 0.0, down, 0.5, 0.0, BODY)
    assert e_up.F_c == pytest.approx(BODY.m * BODY.g * math.tan(0.05), rel=1e-6)
    assert e_down.F_c == pytest.approx(-e_up.F_c, rel=1e-6)
    pitch, roll = t.attitude(0.0, 0.0, up)
    assert pitch == pytest.approx(0.05, rel=1e-6) and roll == pytest.approx(0.0, abs=1e-9)


def test_side_slope_turns_the_robot_downhill_and_it_creeps_downhill():
    t = Terrain(PLANE, 12)
    # Uphill is to the robot's left: the left side is higher, the right track is downhill.
    heading = _plane_heading(t, -math.pi / 2)
    pitch, roll = t.attitude(0.0, 0.0, heading)
    assert roll == pytest.approx(0.05, rel=1e-6) and pitch == pytest.approx(0.0, abs=1e-9)
    fwd = t.effects(0.0, 0.0, heading, 0.5, 0.0, BODY)
    back = t.effects(0.0, 0.0, heading, -0.5, 0.0, BODY)
    # Forward, the lagging right track turns the robot right: M_c resists (> 0) in J w' = ... - M_c.
    assert fwd.M_c > 0 and back.M_c == pytest.approx(-fwd.M_c)
    # Lateral velocity V sin(phi) points to the right (downhill) both ways.
    assert 0.5 * math.sin(fwd.phi) < 0 and -0.5 * math.sin(back.phi) < 0
    assert t.effects(0.0, 0.0, heading, 0.0, 0.0, BODY).phi == 0.0   # at rest: no creep


def test_turning_skids_outward():
    t = Terrain(dataclasses.replace(PLANE, slope=0.0, slip_angle_lateral=0.2), 13)
    assert not t.is_flat
    left_turn = t.effects(0.0, 0.0, 0.0, 0.5, 0.5, BODY)
    assert left_turn.phi < 0              # skids to the right, out of a left turn
    assert left_turn.phi == pytest.approx(-0.2 * 0.25 / 9.81 * math.tanh(50), rel=1e-9)


def test_outside_the_grid_only_the_global_slope_remains():
    t = Terrain(GRASS, 14)
    far = 1e4
    gx, gy = t.gradient(far, -far)
    assert math.hypot(gx, gy) == pytest.approx(math.tan(GRASS.slope), rel=1e-6)
    assert t.softness(far, far) == 0.0
    e = t.effects(far, far, 0.0, 0.5, 0.0, BODY)
    assert e.resist_scale == 1.0 and e.skid_factor == (1 + GRASS.skid_mean, 1 + GRASS.skid_mean)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-10, 10), st.floats(-3, 3), st.floats(-3, 3))
def test_effects_are_finite_anywhere(x, y, theta, v, omega):
    t = Terrain(GRASS, 1)
    e = t.effects(x, y, theta, v, omega, BODY)
    assert all(math.isfinite(f) for f in (e.F_c, e.M_c, e.resist_scale, e.phi, *e.skid_factor))


def test_cross_field_checks_name_the_fields():
    with pytest.raises(ParameterError, match="bump_radius_min"):
        validate(TerrainParams, {"bump_radius_min": 2.0, "bump_radius_max": 1.0})
    with pytest.raises(ParameterError, match="skid_var"):
        validate(TerrainParams, {"skid_var": 0.1, "skid_mean": 0.05})
    with pytest.raises(ParameterError, match="cell"):
        validate(TerrainParams, {"cell": 0.001})
    with pytest.raises(ValueError, match="seed"):
        Terrain(GRASS, seed=1.5)


def test_presets_load_complete(tmp_path):
    assert load_terrain_params("grass") == TerrainParams()
    for name in ("flat", "rough"):
        assert isinstance(load_terrain_params(name), TerrainParams)
    text = "\n".join(f"{f.name}: {getattr(GRASS, f.name)}" for f in dataclasses.fields(TerrainParams)
                     if f.name != "slope")
    (tmp_path / "t.yaml").write_text(text + "\nslop: 0.1\n")
    with pytest.raises(ParameterError) as err:
        load_terrain_params(tmp_path / "t.yaml")
    assert "missing parameter 'slope'" in str(err.value) and "unknown parameter 'slop'" in str(err.value)
