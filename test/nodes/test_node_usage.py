"""Every node executable answers --help with its usage and refuses unknown flags, starting nothing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from crawler_sm_adrc.nodes.base import usage_text
from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.nodes.excite_node import ExciteNode
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
from crawler_sm_adrc.nodes.parameters import StartupParams
from crawler_sm_adrc.nodes.usage import parameter_rows
from crawler_sm_adrc.nodes.sim_node import SimNode
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]
NODES = {"guidance_node": GuidanceNode, "controller_node": ControllerNode, "sim_node": SimNode,
         "can_bridge_node": CanBridgeNode, "excite_node": ExciteNode}


def _run(module: str, *args: str):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", f"crawler_sm_adrc.nodes.{module}", *args],
                          env=env, cwd="/", capture_output=True, text=True, timeout=guard(60))


@pytest.mark.parametrize("name", sorted(NODES))
def test_help_prints_the_usage_with_every_parameter_and_starts_nothing(name):
    out = _run(name, "--help", "--ros-args", "-p", "interface:=socketcan")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: {name} ") and out.stderr == ""   # no rcl log: not started
    for row in parameter_rows((("", StartupParams, ()), *NODES[name].PARAMETER_GROUPS)):
        assert f"\n  {row['name']} " in out.stdout, row["name"]
    assert f"parameter file: {ROOT / 'config' / getattr(NODES[name], 'PARAMS_FILE', 'params.yaml')}" in out.stdout
    assert f"'/**/{name}'" in out.stdout


def test_the_help_shows_default_unit_and_range_from_the_dataclass():
    import re
    text = usage_text(ControllerNode)
    assert re.search(r"^  rate_hz +100 \[Hz\]; > 0.0; <= 1000.0\n", text, re.M)
    assert re.search(r"^  gains_file +'config/gains/v_spsma_sim.yaml'\n", text, re.M)


def test_the_help_shows_the_gains_the_node_starts_with_and_their_file():
    """Not the dataclass default (linear.k1 120): the default gains file's, as the node runs."""
    from crawler_sm_adrc.core.gainfile import load_gains_file
    linear, angular = load_gains_file(ROOT / "config" / "gains" / "v_spsma_sim.yaml")
    text = _run("controller_node", "--help").stdout
    for ch, gains in (("linear", linear), ("angular", angular)):
        for name in ("k1", "b0", "beta3"):
            assert f"\n  {ch}.{name} " in text
            line = text.split(f"\n  {ch}.{name} ", 1)[1].split("\n", 1)[0].strip()
            assert line.startswith(f"{getattr(gains, name):g}") and \
                "(from gains_file 'config/gains/v_spsma_sim.yaml'; without it " in line, line
    node = ControllerNode.startup_values()
    assert node["linear.k1"][0] == linear.k1 != 120.0
    # the table's values are those of a start without parameters, and it says so
    assert "the value it starts with when none is given" in " ".join(text.split())


def test_the_help_names_the_forms_that_work_in_a_namespace():
    text = " ".join(usage_text(ControllerNode).split())
    assert "-p controller_node:NAME:=VALUE for a controller_node in '/' only (rcl matches the " \
           "full name): in a namespace give -p NAME:=VALUE" in text
    assert "-p NAME:=VALUE one parameter; after a --params-file it wins over the file" in text


@pytest.mark.parametrize("name", sorted(NODES))
def test_an_unknown_flag_is_refused_and_starts_nothing(name):
    out = _run(name, "--gains", "u_mine.yaml", "--ros-args", "-p", "rate_hz:=50.0")
    assert out.returncode == 2
    assert "unrecognized arguments: --gains u_mine.yaml" in out.stderr
    assert "[INFO]" not in out.stderr + out.stdout


def test_abbreviations_are_not_taken_for_help():
    assert _run("controller_node", "--he").returncode == 2


def test_the_help_lists_what_a_running_node_declares(harness):
    import can
    made = {SimNode: lambda: SimNode(context=harness.context, autostart=False),
            CanBridgeNode: lambda: CanBridgeNode(context=harness.context, open_bus=lambda: can.Bus(
                interface="virtual", channel="usage_test", receive_own_messages=False))}
    for cls in NODES.values():
        node = harness.add(made[cls]() if cls in made else cls(context=harness.context))
        listed = {r["name"] for r in parameter_rows((("", StartupParams, ()), *cls.PARAMETER_GROUPS))}
        declared = {n for n in node.get_parameters_by_prefix("")
                    if n not in ("use_sim_time", "start_type_description_service")
                    and not n.startswith("qos_overrides.")}
        assert declared == listed, cls.NAME


def test_the_executor_is_chosen_on_the_command_line(monkeypatch):
    """Each executable spins the EventsExecutor unless ``--executor single`` is given before
    ``--ros-args``; another value is refused with the choices named, starting nothing."""
    from crawler_sm_adrc.nodes import base

    chosen = []
    monkeypatch.setattr(base, "run_node", lambda cls, args, executor, **kw: chosen.append((executor, args)) or 0)
    assert base.node_main(ControllerNode, ["controller_node", "--ros-args", "-p", "rate_hz:=50.0"]) == 0
    assert base.node_main(ControllerNode, ["controller_node", "--executor", "single"]) == 0
    assert [c[0] for c in chosen] == ["events", "single"]
    assert chosen[0][1] == ["controller_node", "--ros-args", "-p", "rate_hz:=50.0"]   # rcl gets it all
    out = _run("guidance_node", "--executor", "multi")
    assert out.returncode == 2 and "invalid choice: 'multi' (choose from 'events', 'single')" in out.stderr
    assert "[INFO]" not in out.stderr + out.stdout
