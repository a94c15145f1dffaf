"""config/params.yaml as a ROS user runs it: in any namespace, with `ros2 param load`, with a typo.

CI has no ros2 CLI: `ros2 param load <node> <file>` is reproduced with the calls ros2cli makes
(rclpy's AsyncParameterClient.load_parameter_file, wildcard on, one SetParameters request).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from rclpy.parameter_client import AsyncParameterClient

from crawler_sm_adrc.core import params as P
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.smadrc import GAIN_NAMES
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
from crawler_sm_adrc.nodes.parameters import StartupArguments, shadowed_overrides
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


def test_a_name_given_to_every_node_only_warns(harness):
    # crawler_bringup runs several nodes on one command line: a plain -p for one is not an error
    node = harness.add(GuidanceNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(PARAMS), "-p", "gains_file:=config/gains/u_psma.yaml"]))
    assert node.get_parameter("rate_hz").value == 50.0


# -- pure helpers, no ROS graph
def test_section_matching_follows_rcl():
    m = P.section_matches
    assert m("/**", "/robot1/controller_node") and m("/**/controller_node", "/controller_node")
    assert m("/**/controller_node", "/a/b/controller_node") and m("controller_node", "/controller_node")
    assert not m("controller_node", "/robot1/controller_node")
    assert m("/*/controller_node", "/robot1/controller_node") and not m("/*/controller_node", "/controller_node")
    assert not m("/**/controller_node", "/robot1/guidance_node")
    doc = P.load_yaml(PARAMS)
    flat = P.ros_parameters(doc, "/robot1/controller_node")
    assert flat["cmd_timeout"] == 0.5 and flat["output_mode"] == "voltage" and "gains_file" not in flat


def test_startup_arguments_and_shadowed_overrides(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters: {a: 0}\n/**/ctl:\n  ros__parameters: {cmd_timeout: 0.4}\n")
    args = StartupArguments.parse(["prog", "--extra", "--ros-args", "--params-file", str(f), "-p",
                                   "cmd_timeout:=0.3", "-p", "ctl:x:=[1, 2]", "-r", "__ns:=/r",
                                   "--", "-p", "ignored:=1"])
    assert args.params_files == (str(f),) and args.plain == (("cmd_timeout", 0.3),)
    assert args.targeted == (("ctl", "x", [1, 2]),)
    # as rcl: '-p ctl:x:=' is for /ctl only, a section '/**/ctl' for ctl in every namespace
    assert args.own_names("/ctl") == {"cmd_timeout": f"{f} section '/**/ctl'", "x": "-p ctl:x"}
    assert args.own_names("/r/ctl") == {"cmd_timeout": f"{f} section '/**/ctl'"}
    (line,) = shadowed_overrides(args, "/ctl", {"cmd_timeout": 0.4})
    assert line.startswith(f"-p cmd_timeout:=0.3 was shadowed by {f} section '/**/ctl' (0.4)")
    assert "-p ctl:cmd_timeout:=" in line
    assert shadowed_overrides(args, "/ctl", {"cmd_timeout": 0.3}) == []
