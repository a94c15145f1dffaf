"""The SIL's reference: the same trial through core/simulate.py alone (no ROS)."""

from __future__ import annotations

import os

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.params import SimNodeParams
from crawler_sm_adrc.core.smadrc import ControllerConfig
from crawler_sm_adrc.sil.config import load_config, pick


def core_scenario(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
                  gains_file: str | os.PathLike | None = None, seed: int | None = None, *,
                  terrain: str | None = None, sensors: str | None = None,
                  sim_config: simulate.SimConfig | None = None):
    """(scenario, linear, angular, terrain_seed, sensor_seed) of a trial, from the YAML the
    nodes read: the same path file, presets, seeds, gains, guidance and localisation
    parameters and control period as :func:`~crawler_sm_adrc.sil.run.run_sil`."""
    cfg = load_config(path, params_file, gains_file, seed, terrain, sensors)
    s = param_specs.validate(SimNodeParams, pick(SimNodeParams, cfg.sim), where=f"{cfg.params_file}: sim_node")
    controller = param_specs.validate(ControllerConfig, {**pick(ControllerConfig, cfg.controller),
                                                         "dt": 1.0 / cfg.rate_hz},
                            where=f"{cfg.params_file}: controller_node")
    linear, angular = load_gains_file(cfg.gains_file) if cfg.gains_file else (None, None)
    scenario = simulate.make_scenario(cfg.path, plant=s.plant, terrain=s.terrain, sensors=s.sensors,
                                      localisation=cfg.localisation, guidance=cfg.guidance,
                                      controller=controller,
                                      sim=sim_config)
    return scenario, linear, angular, s.terrain_seed, s.sensor_seed


def run_core(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
             gains_file: str | os.PathLike | None = None, seed: int | None = None, *,
             terrain: str | None = None, sensors: str | None = None,
             sim_config: simulate.SimConfig | None = None):
    """One trial through the core's closed loop alone (:func:`core_scenario`): the SIL run's
    reference, and crawler_demo's core backend. Returns :func:`simulate.run`'s result."""
    scenario, linear, angular, terrain_seed, sensor_seed = core_scenario(
        path, params_file, gains_file, seed, terrain=terrain, sensors=sensors, sim_config=sim_config)
    return simulate.run(scenario, linear, angular, terrain_seed=terrain_seed,
                        sensor_seed=sensor_seed)


def core_trial(path_name: str, *, gains_file=None, seed: int | None = None,
               terrain: str | None = None, params_file=None, sim_config=None) -> dict:
    """A core run in the form crawler_demo plots (the keys of the nodes' trial)."""
    scenario, linear, angular, terrain_seed, sensor_seed = core_scenario(
        path_name, params_file, gains_file, seed, terrain=terrain, sim_config=sim_config)
    res = simulate.run(scenario, linear, angular, terrain_seed=terrain_seed, sensor_seed=sensor_seed)
    s = res.series
    return dict(t=res.t, x=s["x"], y=s["y"], lateral=s["lateral"], longitudinal=s["longitudinal"],
                heading=s["heading"], v_left=s["v_left"], v_right=s["v_right"], u_left=s["u_left"],
                u_right=s["u_right"], z3_v=s["z3_v"], z3_w=s["z3_w"], metrics=res.metrics,
                done=res.done, path=scenario.path)
