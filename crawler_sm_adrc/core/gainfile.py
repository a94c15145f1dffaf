"""Gain files: ROS-parameter YAML holding both SM-ADRC channels, read and written without rclpy.

The format is the one ``ros2 param dump`` and ``--params-file`` use, so the same file can be
passed to the node at start, loaded live with ``ros2 param load``, or re-read by the node's
``reload_gains`` service::

    /**/controller_node:             # any namespace: /robot1/controller_node too
      ros__parameters:
        linear:  {k1: 263.7, k2: 175.5, ...}   # every ChannelGains field
        angular: {k1: 262.9, ...}

A file is all or nothing: unreadable, not YAML, no ``controller_node`` section, a missing or
unknown field, or any invalid value refuses the whole file (ParameterError naming each problem).
The tuner writes its results with :func:`dump_gains`, so the node loads them unchanged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core.smadrc import GAIN_NAMES, ChannelGains
from crawler_sm_adrc.interfaces import CHANNELS

NODE = "controller_node"
#: controller_node's gains_file when none is given: the best gains the package has, SPSO-tuned in
#: simulation on the V path (docs/tuning.md). Relative: against the package share.
DEFAULT_GAINS_FILE = "config/gains/v_spsma_sim.yaml"


def gains_from_parameters(flat: Mapping[str, Any], *, where: str = "gains",
                          require_all: bool = True) -> tuple[ChannelGains, ChannelGains]:
    """(linear, angular) from flat ROS names (``linear.k1`` ...); nothing else may be present."""
    stray = sorted(k for k in flat if k.split(".", 1)[0] not in CHANNELS or "." not in k)
    problems = [f"only linear.* and angular.* belong in a gains file, found {stray}"] if stray else []
    out = []
    for ch in CHANNELS:
        try:
            out.append(param_specs.validate(ChannelGains, param_specs.sub_mapping(flat, ch),
                                            where=f"{where}: {ch}", require_all=require_all))
        except param_specs.ParameterError as exc:
            problems.append(str(exc))
    if problems:
        raise param_specs.ParameterError("; ".join(problems))
    return out[0], out[1]


def load_gains_file(path: str | Path, node_name: str = NODE) -> tuple[ChannelGains, ChannelGains]:
    """Both channels' gains from a ROS-parameter YAML file (section ``node_name``, or ``/**``)."""
    where = f"gains file '{path}'"
    flat = param_specs.ros_parameters(param_specs.load_yaml(path), node_name, where=where)
    return gains_from_parameters(flat, where=where)


def load_running_gains(path: str | Path, node_name: str = NODE) -> tuple[ChannelGains, ChannelGains]:
    """Both channels' gains from a gains file or from a ``ros2 param dump`` of the node (its
    other parameters are not gains and are passed over; every gain must still be there)."""
    where = f"gains file '{path}'"
    flat = param_specs.ros_parameters(param_specs.load_yaml(path), node_name, where=where)
    return gains_from_parameters({k: v for k, v in flat.items()
                                  if k.split(".", 1)[0] in CHANNELS and "." in k}, where=where)


def dump_gains(linear: ChannelGains, angular: ChannelGains, *, node_name: str = NODE,
               header: str = "") -> str:
    """The YAML text of a gains file for ``node_name`` (every field, full float precision).

    A plain name is keyed ``/**/<name>``, so the file applies to that node in any namespace
    (``--params-file`` under ``-r __ns:=/robot1``, ``ros2 param load /robot1/controller_node``).
    """
    key = node_name if node_name.startswith("/") else f"/**/{node_name}"
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    lines += [f"{key}:", "  ros__parameters:"]
    for ch, g in zip(CHANNELS, (linear, angular)):
        if not isinstance(g, ChannelGains):
            raise ValueError(f"dump_gains: {ch} must be a ChannelGains, got {type(g).__name__}")
        lines.append(f"    {ch}:")
        lines += [f"      {name}: {float(getattr(g, name))!r}" for name in GAIN_NAMES]
    return "\n".join(lines) + "\n"


def write_gains_file(path: str | Path, linear: ChannelGains, angular: ChannelGains, *,
                     node_name: str = NODE, header: str = "") -> Path:
    """Write :func:`dump_gains` to ``path`` (checked by reading it back) and return the path."""
    path = Path(path)
    path.write_text(dump_gains(linear, angular, node_name=node_name, header=header))
    if load_gains_file(path, node_name) != (linear, angular):  # float repr round-trips; guard anyway
        raise ValueError(f"{path}: written gains do not read back identically")
    return path
