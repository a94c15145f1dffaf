"""Per-track drive (drive_left, drive_right) and the robot's own skid in the plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params

WEAK = dataclasses.replace(PlantParams(), drive_left=0.8, skid=0.05, Be=0.01)


@pytest.mark.parametrize("mode", ["voltage", "speed"])
def test_batch_equals_single_runs_with_unequal_tracks(mode):
    terrain = Terrain(load_terrain_params("grass"), seed=2)
    single = CrawlerPlant(WEAK, terrain, 0.01, input_mode=mode)
    batch = CrawlerPlant(WEAK, terrain, 0.01, shape=3, input_mode=mode)
    single.reset(0.0, 0.0, 0.0)
    batch.reset(0.0, 0.0, 0.0)
    u = (8.0, 9.0) if mode == "voltage" else (0.4, 0.5)
    for _ in range(200):
        single.step(*u)
        batch.step(np.full(3, u[0]), np.full(3, u[1]))
    for key in ("x", "y", "theta", "v", "omega", "v_left", "v_right", "i_left", "i_right"):
        assert np.allclose(getattr(batch, key), getattr(single, key), rtol=1e-9, atol=1e-12), key


def test_a_weak_left_track_pushes_less_and_steady_command_holds():
    p = CrawlerPlant(dataclasses.replace(WEAK, Be=0.0), None, 0.01)
    p.reset(0.0, 0.0, 0.0)
    for _ in range(5):
        p.step(5.0, 5.0)
    assert p.omega == 0.0                       # below the steering breakaway: straight on
    assert p.F_left == pytest.approx(0.8 * p.F_right, rel=1e-12)      # same volts, same speeds
    assert p.i_left == pytest.approx(p.i_right, rel=1e-12)            # same current, less force
    assert p.v_left == pytest.approx(1.05 * p.v, rel=1e-12)           # the robot's skid on v_t
    held = CrawlerPlant(WEAK, None, 0.01)
    held.reset(0.0, 0.0, 0.0, v=0.5, omega=0.2)
    u = held.steady_command(0.5, 0.2)
    for _ in range(100):
        held.step(*u)
    assert held.v == pytest.approx(0.5, abs=1e-9) and held.omega == pytest.approx(0.2, abs=1e-9)


def test_nominal_tracks_are_the_default_model():
    a, b = CrawlerPlant(PlantParams(), None, 0.01), CrawlerPlant(
        dataclasses.replace(PlantParams(), drive_left=1.0, drive_right=1.0, skid=0.0), None, 0.01)
    for p in (a, b):
        p.reset(0.0, 0.0, 0.0)
        for _ in range(50):
            p.step(12.0, 8.0)
    assert (a.x, a.y, a.v, a.omega) == (b.x, b.y, b.v, b.omega)
