"""An open-loop excitation of the core's plant, for tests, benchmarks and the documented loop.

:func:`open_loop_run` drives :class:`Excitation` (voltage mode) into one CrawlerPlant on a seeded
terrain and returns per control period what a bag of the real robot would hold: the commands,
the true body speeds, the sensor model's odom twist, the encoders and the currents.
"""

from __future__ import annotations

import numpy as np

from ..core.plant import CrawlerPlant, PlantParams
from ..core.sensors import SensorModel, SensorParams
from ..core.terrain import Terrain, TerrainParams
from .excitation import Excitation, ExcitationParams


def open_loop_run(plant: PlantParams, excitation: ExcitationParams, *, terrain: TerrainParams | None = None,
                  sensors: SensorParams | None = None, seed: int = 0, dt: float = 0.01,
                  duration: float | None = None) -> dict[str, np.ndarray]:
    """Series (n,) of t, u_left, u_right, v, omega, v_meas, omega_meas, v_left, v_right,
    i_left, i_right, x, y, theta."""
    ex = Excitation(excitation)
    T = ex.duration if duration is None else duration
    n = int(round(T / dt))
    pl = CrawlerPlant(plant, Terrain(terrain, seed=seed) if terrain is not None else None, dt)
    pl.reset(0.0, 0.0, 0.0)
    sm = SensorModel(sensors if sensors is not None else SensorParams(), seed=seed)
    keys = ("t", "u_left", "u_right", "v", "omega", "v_meas", "omega_meas", "v_left", "v_right",
            "i_left", "i_right", "x", "y", "theta")
    out = {k: np.empty(n) for k in keys}
    for k in range(n):
        t = k * dt
        m = sm.measure(t, pl)
        u_v, u_w, _ = ex.at(t % ex.duration)
        ul, ur = ex.track_volts(u_v, u_w)
        for key, val in (("t", t), ("u_left", ul), ("u_right", ur), ("v", pl.v), ("omega", pl.omega),
                         ("v_meas", m.v), ("omega_meas", m.omega), ("v_left", pl.v_left),
                         ("v_right", pl.v_right), ("i_left", pl.i_left), ("i_right", pl.i_right),
                         ("x", pl.x), ("y", pl.y), ("theta", pl.theta)):
            out[key][k] = val
        pl.step(ul, ur)
    return out
