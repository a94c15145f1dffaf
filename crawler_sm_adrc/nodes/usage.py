"""What a node executable's ``--help`` prints: its parameters (from the dataclass specs) and the
value each starts with when none is given, with where that value comes from."""

from __future__ import annotations

import textwrap
from typing import Any, Iterable, Mapping

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.parameters import StartupParams, range_text


def parameter_rows(groups: Iterable[tuple[str, type, Iterable[str]]]) -> list[dict[str, Any]]:
    """One :func:`params.describe` row per ROS parameter of ``groups`` ((prefix, dataclass,
    excluded fields), as the node declares them), with its ROS name as ``name``."""
    rows = []
    for prefix, cls, exclude in groups:
        for row in param_specs.describe(cls):
            if row["name"] not in set(exclude):
                rows.append({**row, "name": f"{prefix}.{row['name']}" if prefix else row["name"]})
    return rows


def parameter_help(groups: Iterable[tuple[str, type, Iterable[str]]],
                   started: Mapping[str, tuple[Any, str]] | None = None) -> str:
    """The parameter table of a node's ``--help``: name, start value, unit, range, doc.

    ``started``: {name: (value, source)} for parameters whose start value is not the
    dataclass default (the controller's gains come from its default gains file); the table
    shows that value and its source, and the dataclass default beside it."""
    rows, started = parameter_rows(groups), dict(started or {})
    width = max((len(r["name"]) for r in rows), default=0)
    lines = []
    for r in rows:
        unit = f" [{r['unit']}]" if r.get("unit") else ""
        rng = range_text(r)
        value = f"{_value_text(r['default'])}{unit}"
        if r["name"] in started:
            run, source = started[r["name"]]
            value = f"{_value_text(run)}{unit} (from {source}; without it {value})"
        lines.append(f"  {r['name']:<{width}}  {value}" + (f"; {rng}" if rng else ""))
        if r.get("doc"):
            lines += textwrap.wrap(r["doc"], 100, initial_indent=" " * 6,
                                   subsequent_indent=" " * 6)
    return "\n".join(lines)


def _value_text(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


def usage_text(node_cls) -> str:
    """What a node executable's ``--help`` prints after argparse's usage line: its parameters
    and the values it starts with (``node_cls.startup_values()`` where not the dataclass
    default), the ROS argument forms, and where its YAML is."""
    from crawler_sm_adrc.core import resources
    name = node_cls.NAME
    try:
        yaml_file = str(resources.config_path(getattr(node_cls, "PARAMS_FILE", "params.yaml")))
    except (OSError, LookupError) as exc:   # no share directory: say so, do not fail the help
        yaml_file = f"(not found: {exc})"
    started = node_cls.startup_values() if hasattr(node_cls, "startup_values") else {}
    groups = (("", StartupParams, ()), *node_cls.PARAMETER_GROUPS)
    node_rule = f"-p {name}:NAME:=VALUE"
    w = len(node_rule) + 2
    return "\n".join([
        "ROS arguments (rcl's, after --ros-args, up to a lone --):",
        f"  {'--params-file FILE':<{w}}a parameter file (below)",
        f"  {'-p NAME:=VALUE':<{w}}one parameter; after a --params-file it wins over the file",
        f"  {'-r __ns:=/robot1':<{w}}run in a namespace",
        f"  {node_rule:<{w}}for a {name} in '/' only (rcl matches the full name):",
        f"  {'':<{w}}in a namespace give -p NAME:=VALUE",
        "",
        f"parameters of {name} (the value it starts with when none is given [unit]; range;",
        "doc; `ros2 param describe` shows the same; use_sim_time is rclpy's own):",
        parameter_help(groups, started),
        "",
        f"parameter file: {yaml_file}",
        f"  sections '/**' (every node) and '/**/{name}' (this node, any namespace)",
    ])
