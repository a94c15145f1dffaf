"""config/params.yaml as a ROS user runs it: in any namespace, with `ros2 param load`, with a typo.

CI has no ros2 CLI: `ros2 param load <node> <file>` is reproduced with the calls ros2cli makes
(rclpy's AsyncParameterClient.load_parameter_file, wildcard on, one SetParameters request),
`ros2 param dump` with its list/get calls and its YAML, and `ros2 run` by the argv it passes
(``init_context`` as ``run_node`` calls it, then the node's constructor).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.smadrc import GAIN_NAMES
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
from crawler_sm_adrc.nodes.command_line import StartupArguments, init_context
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "config" / "params.yaml"
GAINS = ROOT / "config" / "gains"


def _file_with(tmp_path, old: str, new: str) -> Path:
    """config/params.yaml with one line of a section changed (the same file for every robot)."""
    text = PARAMS.read_text()
    assert text.count(old) == 1, old
    f = tmp_path / "params.yaml"
    f.write_text(text.replace(old, new))
    return f


def test_two_robots_in_two_namespaces_both_take_the_same_file(harness, tmp_path):
    f = _file_with(tmp_path, "    cmd_timeout: 0.5 ", "    cmd_timeout: 0.35 ")
    robots = {}
    for ns in ("/robot1", "/robot2"):
        robots[ns] = harness.add(ControllerNode(context=harness.context, cli_args=[
            "--ros-args", "-r", f"__ns:={ns}", "--params-file", str(f)]))
    for ns, node in robots.items():
        assert node.get_fully_qualified_name() == f"{ns}/controller_node"
        assert node.p.cmd_timeout == 0.35 and node.cmd_watch.timeout == 0.35
        assert node.p.gains_file.endswith("v_spsma_sim.yaml")
        assert (node.controller.linear.gains, node.controller.angular.gains) == \
            load_gains_file(GAINS / "v_spsma_sim.yaml")


def test_guidance_in_a_namespace_takes_its_section(harness, tmp_path):
    f = _file_with(tmp_path, "    rate_hz: 50.0 ", "    rate_hz: 40.0 ")
    node = harness.add(GuidanceNode(context=harness.context, cli_args=[
        "--ros-args", "-r", "__ns:=/robot1", "--params-file", str(f)]))
    assert node.get_parameter("rate_hz").value == 40.0


def test_a_gains_file_applies_under_a_namespace_too(harness):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "-r", "__ns:=/robot2", "--params-file", str(PARAMS),
        "-p", "gains_file:=''", "--params-file", str(GAINS / "u_psma.yaml")]))
    assert (node.controller.linear.gains, node.controller.angular.gains) == \
        load_gains_file(GAINS / "u_psma.yaml")


def _load(harness, node_name: str, path: Path):
    """`ros2 param load <node_name> <path>` as Jazzy's ros2cli does it."""
    client = AsyncParameterClient(harness.node, node_name)
    assert harness.spin_until(lambda: client.services_are_ready(), 5.0)
    future = client.load_parameter_file(str(path), use_wildcard=True)
    assert harness.spin_until(future.done, 5.0)
    return future.result().results


def test_param_load_of_params_yaml_is_refused_whole_and_changes_nothing(harness):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(PARAMS)]))
    before = {n: p.value for n, p in node.get_parameters_by_prefix("").items()}
    results = _load(harness, "/controller_node", PARAMS)
    assert results and not any(r.successful for r in results)
    assert "is this another node's file?" in results[0].reason and "'path_file'" in results[0].reason
    harness.spin_for(0.05)
    assert {n: p.value for n, p in node.get_parameters_by_prefix("").items()} == before
    assert node.p.cmd_timeout == 0.5


def test_param_load_of_a_gains_file_applies_it_whole(harness, sim_clock):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "-r", "__ns:=/robot1", "--params-file", str(PARAMS),
        "-p", "use_sim_time:=true"]))
    sim_clock.wait_matched(node)
    results = _load(harness, "/robot1/controller_node", GAINS / "u_psma.yaml")
    assert len(results) == 2 * len(GAIN_NAMES) and all(r.successful for r in results)
    sim_clock.advance(0.01)
    assert harness.spin_until(lambda: node.controller.linear.gains ==
                              load_gains_file(GAINS / "u_psma.yaml")[0], 5.0)
    assert node.controller.angular.gains == load_gains_file(GAINS / "u_psma.yaml")[1]


def _start(args, timeout=60):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "crawler_sm_adrc.nodes.controller_node",
                           "--ros-args", *args], env=env, cwd="/", capture_output=True,
                          text=True, timeout=guard(timeout))


def test_a_typo_in_the_nodes_own_section_refuses_to_start(tmp_path):
    f = _file_with(tmp_path, "    cmd_timeout: 0.5 ", "    cmd_timout: 0.3 ")
    out = _start(["--params-file", str(f)])
    assert out.returncode == 1
    assert "unknown parameter: 'cmd_timout'" in out.stderr
    assert "did you mean 'cmd_timeout'?" in out.stderr and "unknown_parameters: warn" in out.stderr


def test_unknown_parameters_warn_downgrades_the_typo_to_a_warning(harness, tmp_path):
    f = _file_with(tmp_path, "    cmd_timeout: 0.5 ", "    cmd_timout: 0.3 ")
    node = ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(f), "-p", "controller_node:unknown_parameters:=warn"])
    harness.add(node)
    assert node.startup.unknown_parameters == "warn" and node.p.cmd_timeout == 0.5
    assert not node.has_parameter("cmd_timout")


@pytest.fixture
def ros_run():
    """``ros2 run crawler_sm_adrc <exe> <args>`` in-process: a context initialised with the argv
    as ``run_node`` initialises it (one node per process), the node built in it."""
    contexts = []

    def start(node_cls, *args):
        ctx = Context()
        init_context([node_cls.NAME, *args], context=ctx, one_node=True)
        contexts.append(ctx)
        return node_cls(context=ctx)
    yield start
    for ctx in contexts:
        rclpy.shutdown(context=ctx)


def test_a_name_given_to_every_node_only_warns():
    # crawler_bringup runs several nodes on one command line: a plain -p for one is not an error
    ctx = Context()
    init_context(["crawler_bringup", "--ros-args", "--params-file", str(PARAMS), "-p",
                  "gains_file:=config/gains/u_psma.yaml"], context=ctx)
    try:
        node = GuidanceNode(context=ctx)
        assert node.get_parameter("rate_hz").value == 50.0 and not node.has_parameter("gains_file")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_a_typo_in_a_plain_p_of_a_node_executable_refuses_to_start(ros_run):
    with pytest.raises(param_specs.ParameterError) as exc:
        ros_run(ControllerNode, "--ros-args", "-p", "cmd_timout:=0.3")
    assert "unknown parameter: 'cmd_timout' (-p cmd_timout; did you mean 'cmd_timeout'?)" \
        in str(exc.value) and "unknown_parameters: warn" in str(exc.value)
    node = ros_run(ControllerNode, "--ros-args", "-p", "cmd_timout:=0.3",
                   "-p", "unknown_parameters:=warn")                  # the escape
    assert node.p.cmd_timeout == 0.5 and not node.has_parameter("cmd_timout")
    node.destroy_node()


def test_a_plain_p_after_the_params_file_wins_over_the_nodes_section(ros_run):
    path = "config/paths/u_path.csv"
    node = ros_run(GuidanceNode, "--ros-args", "--params-file", str(PARAMS), "-p",
                   f"path_file:={path}")
    assert node.get_parameter("path_file").value == path
    assert node.path_file_message is not None and node.get_parameter("rate_hz").value == 50.0
    node.destroy_node()
    # before the file: the file's section comes later and wins, as rcl orders two values
    node = ros_run(GuidanceNode, "--ros-args", "-p", f"path_file:={path}",
                   "--params-file", str(PARAMS))
    assert node.get_parameter("path_file").value == ""
    node.destroy_node()


def test_a_node_rule_under_a_namespace_is_named_at_start(ros_run, capfd):
    node = ros_run(ControllerNode, "--ros-args", "-r", "__ns:=/robot2", "-p",
                   "controller_node:gains_file:=config/gains/u_sma.yaml")
    err = capfd.readouterr().err
    assert node.p.gains_file.endswith("v_spsma_sim.yaml")     # rcl applied nothing
    assert "-p controller_node:gains_file:=config/gains/u_sma.yaml does not apply to " \
           "/robot2/controller_node" in err and "give -p gains_file:=..." in err
    node.destroy_node()
    node = ros_run(ControllerNode, "--ros-args", "-r", "__ns:=/robot2", "-p",
                   "gains_file:=config/gains/u_sma.yaml")     # the form the WARN names
    assert node.p.gains_file == "config/gains/u_sma.yaml"
    node.destroy_node()


def test_the_params_yaml_header_names_the_forms_that_work_in_a_namespace():
    header = " ".join(PARAMS.read_text().split("\n/**:", 1)[0].replace("#", "").split())
    assert "under -r __ns:=/robot1 (in a namespace) it applies to nothing" in header
    assert "there give the plain `-p name:=value`" in header
    assert "a plain `-p name:=value` after the `--params-file` wins over this file" in header


# -- pure helpers, no ROS graph
def test_section_matching_follows_rcl():
    m = param_specs.section_matches
    assert m("/**", "/robot1/controller_node") and m("/**/controller_node", "/controller_node")
    assert m("/**/controller_node", "/a/b/controller_node") and m("controller_node", "/controller_node")
    assert not m("controller_node", "/robot1/controller_node")
    assert m("/*/controller_node", "/robot1/controller_node") and not m("/*/controller_node", "/controller_node")
    assert not m("/**/controller_node", "/robot1/guidance_node")
    doc = param_specs.load_yaml(PARAMS)
    flat = param_specs.ros_parameters(doc, "/robot1/controller_node")
    assert flat["cmd_timeout"] == 0.5 and flat["output_mode"] == "voltage" and "gains_file" not in flat


def test_startup_arguments_read_the_rules_in_their_order(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters: {a: 0}\n/**/ctl:\n  ros__parameters: {cmd_timeout: 0.4}\n")
    args = StartupArguments.parse(["prog", "--extra", "--ros-args", "--params-file", str(f), "-p",
                                   "cmd_timeout:=0.3", "-p", "ctl:x:=[1, 2]", "-r", "__ns:=/r",
                                   "-p", "a:=''", "--", "-p", "ignored:=1"])
    assert args.params_files == (str(f),) and args.plain == (("cmd_timeout", 0.3), ("a", ""))
    assert args.targeted == (("ctl", "x", [1, 2]),)
    # as rcl: '-p ctl:x:=' is for /ctl only, a section '/**/ctl' for ctl in every namespace
    assert args.own_names("/ctl") == {"cmd_timeout": f"{f} section '/**/ctl'", "x": "-p ctl:x"}
    assert args.own_names("/r/ctl") == {"cmd_timeout": f"{f} section '/**/ctl'"}
    assert args.later_plain_values("/r/ctl") == {"cmd_timeout": 0.3, "a": ""}
    (line,) = args.misaddressed("/r/ctl")
    assert line.startswith("-p ctl:x:=[1.0, 2.0] does not apply to /r/ctl") or \
        line.startswith("-p ctl:x:=[1, 2] does not apply to /r/ctl")
    assert args.misaddressed("/ctl") == []
    late = StartupArguments.parse(["--ros-args", "-p", "cmd_timeout:=0.3", "--params-file", str(f)])
    assert late.later_plain_values("/ctl") == {}     # the file came later
    assert StartupArguments.parse(["--ros-args", "-p", "a:=1"]).own_names("/ctl") == {}
    assert StartupArguments.parse(["--ros-args", "-p", "a:=1"], plain_is_own=True) \
        .own_names("/ctl") == {"a": "-p a"}


# -- gains_file says which gains run: `ros2 param load` of a gains file, reload, dump and restart
def _client(harness, node_name: str) -> AsyncParameterClient:
    client = AsyncParameterClient(harness.node, node_name)
    assert harness.spin_until(lambda: client.services_are_ready(), 5.0)
    return client


def _done(harness, future):
    assert harness.spin_until(future.done, 5.0)
    return future.result()


def _dump(harness, node_name: str) -> str:
    """`ros2 param dump <node_name>` as Jazzy's ros2cli does it: list, get, nest at '.'."""
    client = _client(harness, node_name)
    names = sorted(_done(harness, client.list_parameters()).result.names)
    values = _done(harness, client.get_parameters(names)).values
    section: dict = {}
    for name, value in zip(names, values):
        *groups, last = name.split(".")
        d = section
        for g in groups:
            d = d.setdefault(g, {})
        d[last] = parameter_value_to_python(value)
    return yaml.dump({node_name: {"ros__parameters": section}}, default_flow_style=False)


def _running_gains(node):
    return node.controller.linear.gains, node.controller.angular.gains


def _load_over_another_file(harness, sim_clock, node):
    """`ros2 param set gains_file v_sma.yaml`, then `ros2 param load` of u_spsma.yaml."""
    sim_clock.wait_matched(node)
    client = _client(harness, "/controller_node")
    (r,) = _done(harness, client.set_parameters([Parameter(
        "gains_file", Parameter.Type.STRING, "config/gains/v_sma.yaml")])).results
    assert r.successful
    sim_clock.advance(0.01)
    assert harness.spin_until(lambda: _running_gains(node) ==
                              load_gains_file(GAINS / "v_sma.yaml"), 5.0)
    assert all(r.successful for r in _load(harness, "/controller_node", GAINS / "u_spsma.yaml"))
    sim_clock.advance(0.01)
    assert harness.spin_until(lambda: _running_gains(node) ==
                              load_gains_file(GAINS / "u_spsma.yaml"), 5.0)
    return client


def test_param_load_of_a_gains_file_clears_gains_file_and_reload_cannot_go_back(harness, sim_clock):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(PARAMS), "-p", "use_sim_time:=true"]))
    client = _load_over_another_file(harness, sim_clock, node)
    (value,) = _done(harness, client.get_parameters(["gains_file"])).values
    assert value.string_value == ""                      # the parameters say which gains run
    r = harness.call(Trigger, "/controller_node/reload_gains", Trigger.Request())
    assert not r.success and "gains_file is ''" in r.message
    sim_clock.advance(0.01)
    harness.spin_for(0.05)
    assert _running_gains(node) == load_gains_file(GAINS / "u_spsma.yaml")
    # loading the file gains_file names changes nothing and keeps it
    (r,) = _done(harness, client.set_parameters([Parameter(
        "gains_file", Parameter.Type.STRING, "config/gains/u_spsma.yaml")])).results
    assert r.successful
    assert all(r.successful for r in _load(harness, "/controller_node", GAINS / "u_spsma.yaml"))
    (value,) = _done(harness, client.get_parameters(["gains_file"])).values
    assert value.string_value == "config/gains/u_spsma.yaml"


def test_a_dump_restarts_the_node_on_the_gains_it_ran(harness, sim_clock, tmp_path, capfd):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(PARAMS), "-p", "use_sim_time:=true"]))
    _load_over_another_file(harness, sim_clock, node)
    dumped = tmp_path / "d.yaml"
    dumped.write_text(_dump(harness, "/controller_node"))
    harness.remove(node)
    node.destroy_node()
    capfd.readouterr()
    again = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(dumped)]))
    assert _running_gains(again) == load_gains_file(GAINS / "u_spsma.yaml")
    assert again.get_parameter("linear.k1").value == load_gains_file(GAINS / "u_spsma.yaml")[0].k1
    assert "wins over" not in capfd.readouterr().err
