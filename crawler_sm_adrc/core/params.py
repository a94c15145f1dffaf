"""Typed, validated parameter sets: the one home of every default.

Each part of the core declares its parameters as a frozen dataclass whose fields are made with
:func:`spec` (default, unit, allowed range, doc). :func:`validate` turns a mapping (from YAML, or
from ROS parameters) into an instance, checking every value and reporting *all* problems at once
with the names of the offending fields. Nodes call the same function in their validate step, so a
value the core would reject is rejected by the node too, with the same message.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping, TypeVar

import yaml

from crawler_sm_adrc.interfaces import BASE_FRAME, ODOM_FRAME

T = TypeVar("T")


class ParameterError(ValueError):
    """A parameter set was refused; the message names every offending field."""


def spec(default, *, unit: str = "", doc: str = "", lo=None, hi=None, lo_open: bool = False,
         hi_open: bool = False, choices=None):
    """A dataclass field with its unit, doc and allowed range (``lo``/``hi``, open or closed)."""
    meta = dict(unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices)
    return dataclasses.field(default=default, metadata=meta)


def positive(default, *, unit: str = "", doc: str = "", hi=None):
    """Shorthand for a strictly positive float."""
    return spec(float(default), unit=unit, doc=doc, lo=0.0, lo_open=True, hi=hi)


def _field_type(f: dataclasses.Field):
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    return {"float": float, "int": int, "bool": bool, "str": str}.get(t, object)


def check_field(f: dataclasses.Field, value: Any) -> tuple[Any, str | None]:
    """Coerce ``value`` to the field's type and check its range; return (value, problem)."""
    kind = _field_type(f)
    m = f.metadata
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return value, f"must be a number, got {value!r}"
        value = float(value)
        if not math.isfinite(value):
            return value, f"must be finite, got {value!r}"
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                return value, f"must be an integer, got {value!r}"
    elif kind is bool:
        if not isinstance(value, bool):
            return value, f"must be true or false, got {value!r}"
    elif kind is str:
        if not isinstance(value, str):
            return value, f"must be a string, got {value!r}"
    if m.get("choices") is not None and value not in m["choices"]:
        return value, f"must be one of {list(m['choices'])}, got {value!r}"
    lo, hi = m.get("lo"), m.get("hi")
    if lo is not None and (value <= lo if m.get("lo_open") else value < lo):
        return value, f"must be {'>' if m.get('lo_open') else '>='} {lo}, got {value!r}"
    if hi is not None and (value >= hi if m.get("hi_open") else value > hi):
        return value, f"must be {'<' if m.get('hi_open') else '<='} {hi}, got {value!r}"
    return value, None


def validate(cls: type[T], values: Mapping[str, Any], *, where: str = "",
             base: T | None = None, require_all: bool = False) -> T:
    """Build a ``cls`` from ``values``, checking every field; raise one error naming all problems.

    ``base`` supplies the values not given (default: the dataclass defaults). With
    ``require_all`` a missing field is an error (presets must be complete). Unknown keys are
    errors: a typo must never be silently ignored on a 105 kg robot.
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f"{where or cls.__name__}: expected a mapping of parameters, "
                             f"got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    sections = ros_sections(values)
    if sections and not set(values) & set(fields):
        raise ParameterError(f"{where or cls.__name__}: this is a ROS parameter file (sections "
                             f"{sections}{', a gains file' if _holds_gains(values) else ''}), "
                             f"not a {cls.__name__} mapping: a preset is a flat mapping of its "
                             f"fields, as the shipped presets are")
    problems = [f"unknown parameter '{k}'" for k in values if k not in fields]
    out = {}
    for name, f in fields.items():
        if name in values:
            value, problem = check_field(f, values[name])
            if problem:
                problems.append(f"'{name}' {problem}")
            out[name] = value
        elif require_all:
            problems.append(f"missing parameter '{name}'")
        elif base is not None:
            out[name] = getattr(base, name)
    if not problems:
        try:
            instance = cls(**out)
        except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
            problems.append(str(exc))
    if problems:
        label = where or cls.__name__
        raise ParameterError(f"{label}: " + "; ".join(problems))
    return instance


def ros_sections(document: Mapping[str, Any]) -> list[str]:
    """The node sections (``'/**/controller_node': {ros__parameters: ...}``) of a ROS parameter
    file; [] for anything else."""
    return [str(k) for k, v in document.items()
            if isinstance(v, Mapping) and isinstance(v.get("ros__parameters"), Mapping)]


def _holds_gains(document: Mapping[str, Any]) -> bool:
    """A ROS parameter file whose sections set linear.* or angular.* (controller_node's gains)."""
    return any(name.split(".", 1)[0] in ("linear", "angular")
               for k in ros_sections(document)
               for name in flatten(document[k]["ros__parameters"]))


def as_dict(instance) -> dict[str, Any]:
    """The fields of a parameter dataclass as a plain dict."""
    return dataclasses.asdict(instance)


def describe(cls) -> list[dict[str, Any]]:
    """Name, default, unit, range and doc of each field (for docs and ROS declarations)."""
    rows = []
    for f in dataclasses.fields(cls):
        m = dict(f.metadata)
        rows.append(dict(name=f.name, default=f.default, type=_field_type(f).__name__, **m))
    return rows


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning every failure into a ParameterError that names the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"cannot read '{path}': {exc.strerror or exc}") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"'{path}' is not valid YAML: {exc}") from exc


def section_matches(key: str, node_name: str) -> bool:
    """True if a parameter file's section ``key`` applies to the node ``node_name``, by rcl's
    rules: names are absolute ('controller_node' is '/controller_node'), ``*`` matches one name
    token, ``**`` any number (none included). ``'/**/controller_node'`` matches a
    controller_node in every namespace; ``'controller_node'`` only the one in '/'.
    """
    def tokens(name: str) -> list[str]:
        return [t for t in str(name).strip().split("/") if t]

    pattern, name = tokens(key), tokens(node_name)

    def match(i: int, j: int) -> bool:
        if i == len(pattern):
            return j == len(name)
        if pattern[i] == "**":
            return any(match(i + 1, k) for k in range(j, len(name) + 1))
        return j < len(name) and pattern[i] in ("*", name[j]) and match(i + 1, j + 1)

    return match(0, 0)


def ros_parameters(document: Any, node_name: str, *, where: str = "") -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` in a ROS parameter YAML, as rcl gives them:
    ``'/**'`` first, then every other section that matches the node (:func:`section_matches`;
    ``node_name`` is fully qualified, '/robot1/controller_node', or plain, meaning '/'), in the
    file's order, each over the ones before.

    Nested mappings are flattened with dots, the way ROS names them (``linear.k1``).
    """
    if not isinstance(document, Mapping):
        raise ParameterError(f"{where}: a ROS parameter file must be a mapping of node names")
    keys = [k for k in document if str(k).strip() == "/**"]
    keys += [k for k in document if str(k).strip() != "/**" and section_matches(k, node_name)]
    merged: dict[str, Any] = {}
    for key in keys:
        section = document[key]
        if not isinstance(section, Mapping) or not isinstance(section.get("ros__parameters"), Mapping):
            raise ParameterError(f"{where}: section '{key}' has no 'ros__parameters' mapping")
        merged.update(flatten(section["ros__parameters"]))
    if not keys:
        raise ParameterError(f"{where}: no section for node '{node_name}' (nor '/**'); sections: "
                             f"{sorted(map(str, document))}")
    return merged


def own_sections(document: Any, node_name: str) -> list[str]:
    """The keys of the sections of ``document`` that match ``node_name``, but ``'/**'``."""
    if not isinstance(document, Mapping):
        return []
    return [str(k) for k in document if str(k).strip() != "/**" and section_matches(k, node_name)]


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'linear': {'k1': 1}} -> {'linear.k1': 1}."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def sub_mapping(flat: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """{'linear.k1': 1, 'x': 2}, 'linear' -> {'k1': 1}."""
    p = prefix + "."
    return {k[len(p):]: v for k, v in flat.items() if k.startswith(p)}


# --------------------------------------------------------------------------------------------
# The simulated robot's world (sim_node, the SIL and its core reference read the same set)

@dataclasses.dataclass(frozen=True)
class SimNodeParams:
    """sim_node's parameters (the robot's, the ground's and the sensors' are presets)."""

    plant: str = spec("default", doc="plant preset: a name under config/plant/ or a YAML file; "
                      "or a stand-in robot's (config/standin/*.yaml, docs/standin.md)")
    terrain: str = spec("grass", doc="terrain preset: a name under config/terrain/ or a YAML file")
    terrain_seed: int = spec(0, lo=0, doc="seed of the ground (same seed, same bumps)")
    sensors: str = spec("default", doc="sensor preset: a name under config/sensors/ or a YAML file")
    sensor_seed: int = spec(0, lo=0, doc="seed of the sensor noise")
    initial_x: float = spec(0.0, unit="m", doc="start pose x in odom_frame")
    initial_y: float = spec(0.2, unit="m", doc="start pose y (the paper starts 20 cm left of a path "
                            "that begins at the origin heading +x)")
    initial_theta: float = spec(0.0, unit="rad", doc="start heading")
    initial_speed: float = spec(0.0, unit="m/s", lo=0.0, doc="start speed (the paper: at rest)")
    dt: float = positive(0.01, unit="s", hi=1.0, doc="plant step: one control period (the plant's "
                         "delay_steps count these); match the controller's 1/rate_hz")
    output_mode: str = spec("voltage", choices=("voltage", "speed"),
                            doc="what track_cmd carries: V ('voltage') or track m/s ('speed'); "
                                "must match controller_node's output_mode")
    publish_clock: bool = spec(True, doc="publish /clock (sim time); false: step on the node's clock "
                               "at real time, no lock-step")
    real_time_factor: float = spec(0.0, lo=0.0, doc="sim seconds per wall second; 0 = as fast as the "
                                   "lock-step allows")
    lockstep: bool = spec(True, doc="after each /clock, wait for the controller's track_cmd before "
                          "stepping (needs publish_clock)")
    lockstep_timeout: float = positive(0.5, unit="s", doc="wall-clock wait for that track_cmd; then "
                                       "step without it (counted, WARN)")
    cmd_timeout: float = positive(0.1, unit="s", doc="sim time without track_cmd -> zero input")
    start_time: float = spec(0.1, unit="s", lo=0.0, hi=1e6, doc="sim time of the first step: above "
                             "the slowest node timer's period and below the nodes' odom_timeout, so "
                             "every timer fires on the first tick, with fresh odometry (docs/sil.md)")
    odom_frame: str = spec(ODOM_FRAME, doc="frame of odom, wheel_odom and ground_truth poses")
    base_frame: str = spec(BASE_FRAME, doc="child frame of the odometry messages")
    wait_for_recorder: bool = spec(False, doc="hold sim time at the start until crawler_record "
                                   "subscribes to the run's topics, so its bag starts at rest")
    end_at_goal: bool = spec(True, doc="end the simulation once guidance_node reports 'goal "
                             "reached' and the robot is at rest (the node then exits)")

    def __post_init__(self):
        for name in ("plant", "terrain", "sensors", "odom_frame", "base_frame"):
            if not getattr(self, name):
                raise ValueError(f"'{name}' must not be empty")
