"""One parameter YAML for the SIL's nodes and for its core reference, with a run's choices."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path as FilePath
from typing import Any, Mapping

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core import resources
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE
from crawler_sm_adrc.core.guidance import GuidanceParams
from crawler_sm_adrc.core.localisation import LocalisationParams
from crawler_sm_adrc.core.paths import Path, PathParams, load_waypoints
from crawler_sm_adrc.core.resources import config_path, resolve
from crawler_sm_adrc.core.sensors import load_sensor_params

#: The nodes a run can start (can_bridge_node in CAN mode only).
NODE_NAMES = ("sim_node", "guidance_node", "controller_node", "can_bridge_node")


@dataclasses.dataclass(frozen=True)
class SilConfig:
    """What a run needs from the parameter file, after the caller's overrides."""

    params_file: FilePath
    path_file: FilePath
    path: Path
    guidance: GuidanceParams
    localisation: LocalisationParams   # guidance_node's: the file's over the sensors' truth
    gains_file: FilePath | None
    sim: dict[str, Any]            # sim_node parameters (flat ROS names)
    controller: dict[str, Any]     # controller_node parameters
    rate_hz: float                 # controller rate: sim_node's dt is its period
    #: each node's own sections of the file (flat ROS names, without '/**'; '/**/<node>' and any
    #: other key that matches the node), given to the run's nodes as parameter overrides
    sections: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


def _section(doc, node: str, where: str) -> dict[str, Any]:
    """``node``'s parameters as rcl would give them (its section over ``/**``), flat."""
    try:
        return param_specs.ros_parameters(doc, node, where=where)
    except param_specs.ParameterError:
        if isinstance(doc, Mapping) and "/**" not in doc and node not in doc:
            return {}
        raise


def pick(cls, flat: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The entries of ``flat`` (under ``prefix.``) that are fields of the dataclass ``cls``."""
    names = {f.name for f in dataclasses.fields(cls)}
    p = prefix + "." if prefix else ""
    return {k[len(p):]: v for k, v in flat.items() if k.startswith(p) and k[len(p):] in names}


def _own_section(doc, node: str) -> dict[str, Any]:
    """``node``'s own sections (flat, in the file's order), without ``/**`` (which rcl matches
    anyway): every key that matches the node in any namespace ('/**/controller_node')."""
    out: dict[str, Any] = {}
    for key in param_specs.own_sections(doc, "/" + node):
        section = doc[key]
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            out.update(param_specs.flatten(section["ros__parameters"]))
    return out


def load_config(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
                gains_file: str | os.PathLike | None = None, seed: int | None = None,
                terrain: str | None = None, sensors: str | None = None) -> SilConfig:
    """Read the parameter file and apply the run's choices (path, gains, seed, terrain, sensors).

    guidance_node's localisation: the file's ``localisation.*`` over what the simulated sensors
    are (:func:`simulate.matching_localisation`: their noise and latency), as the core simulator
    takes it."""
    pf = FilePath(params_file).expanduser().resolve() if params_file else config_path("params.yaml")
    where = str(pf)
    doc = param_specs.load_yaml(pf)
    g_flat = _section(doc, "guidance_node", where)
    c_flat = _section(doc, "controller_node", where)
    s_flat = _section(doc, "sim_node", where)
    guidance = param_specs.validate(GuidanceParams, pick(GuidanceParams, g_flat),
                                    where=f"{where}: guidance_node")
    path_params = param_specs.validate(PathParams, pick(PathParams, g_flat, "path"),
                                       where=f"{where}: guidance_node")
    path_file = resources.resolve_path_file(path)
    track = Path(load_waypoints(path_file), spacing=path_params.spacing, smooth=path_params.smooth)
    rate = float(c_flat.get("rate_hz", 100.0))
    if not (math.isfinite(rate) and rate > 0):
        raise param_specs.ParameterError(f"{where}: controller_node rate_hz must be > 0, got {rate!r}")
    controller = {k: v for k, v in c_flat.items() if not k.startswith(("/", "use_sim_time"))}
    if gains_file is not None:
        controller["gains_file"] = str(resources.find_file(gains_file, "gains file"))
    # the node's own default when the file names none (controller_node's gains_file)
    g = controller.get("gains_file", DEFAULT_GAINS_FILE) or None
    sim = dict(s_flat)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        sim["terrain_seed"] = sim["sensor_seed"] = seed
    if terrain is not None:
        sim["terrain"] = str(terrain)
    if sensors is not None:
        sim["sensors"] = str(sensors)
    truth = simulate.matching_localisation(load_sensor_params(sim.get("sensors", "default")))
    localisation = param_specs.validate(LocalisationParams, pick(LocalisationParams, g_flat, "localisation"),
                                        base=truth, where=f"{where}: guidance_node")
    return SilConfig(params_file=pf, path_file=path_file, path=track, guidance=guidance,
                     localisation=localisation,
                     gains_file=resolve(g) if g else None, sim=sim, controller=controller,
                     rate_hz=rate, sections={n: _own_section(doc, n) for n in NODE_NAMES})


def start_pose(track: Path, sim_config: simulate.SimConfig | None = None) -> tuple[float, float, float]:
    """The paper's start as core/simulate.py places it: ``initial_offset`` left of the start."""
    cfg = sim_config if sim_config is not None else simulate.SimConfig()
    return simulate.start_pose(simulate.Scenario(path=track, sim=cfg))
