"""A stand-in robot for the SIL and the field loop: a tracked robot of another structure than
the plant that identification fits (core/plant.py), written apart from it (docs/standin.md).

``load_robot_params(preset)`` reads either kind of preset; ``make_robot(params, ...)`` builds
the matching one-robot simulation (CrawlerPlant or StandinRobot) with the same interface.
"""

from __future__ import annotations

from pathlib import Path

from .params import MODEL, StandinParams, is_standin_preset, load_standin_params
from .robot import StandinRobot, shear_traction

__all__ = ["MODEL", "StandinParams", "StandinRobot", "is_standin_preset", "load_robot_params",
           "load_standin_params", "make_robot", "shear_traction"]


def load_robot_params(preset: str | Path):
    """A plant preset (name under config/plant/ or YAML) as PlantParams, or a stand-in preset
    (a YAML whose ``model`` is 'standin', e.g. config/standin/heavy_slow.yaml) as StandinParams."""
    if is_standin_preset(preset):
        return load_standin_params(preset)
    from ..core.plant import load_plant_params
    return load_plant_params(preset)


def make_robot(params, terrain=None, dt: float = 0.01, *, shape=None, input_mode: str = "voltage"):
    """The one-robot simulation of ``params``: StandinRobot for StandinParams (one robot only:
    a batch is refused with a ValueError), else core.plant.CrawlerPlant."""
    if isinstance(params, StandinParams):
        if shape is not None:
            raise ValueError("a stand-in robot runs one robot at a time: no batch (run_batch, the "
                             "tuner's swarm) on it; use simulate.run")
        return StandinRobot(params, terrain, dt, input_mode=input_mode)
    from ..core.plant import CrawlerPlant
    return CrawlerPlant(params, terrain, dt, shape=shape, input_mode=input_mode)
