"""crawler_bringup (nodes in one process) and the launch files."""

from __future__ import annotations

import ast
import os
import py_compile
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc.tools import bringup
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = sorted((ROOT / "launch").glob("*.launch.py"))
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _bringup(*args, **popen):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.bringup", *args], env=env,
                            cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT, **popen)


@pytest.fixture
def sil_params(tmp_path):
    """A SIL parameter file: shared frames in /**, real-time stepping (the run outlives the test)."""
    f = tmp_path / "sil.yaml"
    f.write_text(textwrap.dedent("""
        /**:
          ros__parameters:
            odom_frame: field
        guidance_node:
          ros__parameters:
            path_file: config/paths/u_path.csv
            path_frame: field
        controller_node:
          ros__parameters:
            gains_file: config/gains/u_psma.yaml
        sim_node:
          ros__parameters:
            terrain: flat
            real_time_factor: 1.0
    """))
    return f


@pytest.mark.parametrize("sig, executor", [(signal.SIGINT, "multi"), (signal.SIGTERM, "single"),
                                           (signal.SIGINT, "events"), (signal.SIGTERM, None)])
def test_sil_bringup_drives_then_stops_cleanly_with_a_final_zero_command(harness, sil_params, sig,
                                                                          executor):
    track = harness.collect(Float64MultiArray, "track_cmd", QOS)
    truth = harness.collect(Odometry, "ground_truth", QOS)
    proc = _bringup("--nodes", "sim,guidance,controller", "--params-file", str(sil_params),
                    *(("--executor", executor) if executor else ()))
    try:
        assert harness.spin_until(lambda: sum(1 for m in track if any(m.data)) > 30, 30.0), \
            "no non-zero track_cmd from the bringup"
        # /** reached sim_node (its poses are in the shared odom_frame) and guidance accepted them
        assert truth and truth[-1].header.frame_id == "field"
        assert truth[-1].twist.twist.linear.x > 0.05
        proc.send_signal(sig)
        assert proc.wait(guard(15)) == 0
        out = proc.stdout.read().decode()
        # its last messages arrive when this process gets to them: waited for, not read at once
        assert harness.spin_until(lambda: list(track[-1].data) == [0.0, 0.0], 10.0), out
        assert "final zero track_cmd sent" in out and "all nodes shut down" in out
        # the default: sim_node publishes from its stepping thread, so single, not events
        kind = {"multi": "MultiThreaded", "single": "SingleThreaded", "events": "Events",
                None: "SingleThreaded"}[executor]
        assert f"in one {kind}Executor" in out
        assert (bringup.MULTI_WARNING in out) == (executor == "multi")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_sil_trial_recorded_from_rest_to_the_goal_then_the_bringup_exits(tmp_path):
    """--record: the bag starts at rest at the first sim step (sim_node waits for the recorder),
    nothing is lost, and the trial ends by itself once the robot is at rest at the goal."""
    path = tmp_path / "line.csv"
    path.write_text("0,0\n2,0\n")
    params = tmp_path / "sil.yaml"
    params.write_text(textwrap.dedent(f"""
        guidance_node:
          ros__parameters:
            path_file: {path}
        sim_node:
          ros__parameters:
            terrain: flat
    """))
    bag = tmp_path / "trial"
    proc = _bringup("--nodes", "sim,guidance,controller", "--params-file", str(params),
                    "--record", str(bag))
    try:
        assert proc.wait(guard(120)) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = proc.stdout.read().decode()
    assert "waiting for crawler_record" in out or "crawler_record subscribed" in out, out
    assert "run ended at the goal" in out and "the simulation ended at the goal" in out, out
    from crawler_sm_adrc.trials import analysis, recording
    from crawler_sm_adrc.trials.bagread import read_bag
    stats = yaml.safe_load((bag / recording.STATS_FILE).read_text())
    assert stats["lost"] == 0, stats
    truth = read_bag(bag).messages["/ground_truth"]
    first, last = truth[0][1], truth[-1][1]
    assert first.header.stamp.sec == 0 and first.header.stamp.nanosec == 100_000_000   # start_time
    assert first.twist.twist.linear.x == 0.0 and abs(first.pose.pose.position.y - 0.2) < 1e-9
    assert abs(last.twist.twist.linear.x) < 0.005 and abs(last.pose.pose.position.x - 2.0) < 0.02
    run = analysis.analyse(bag, path_file=str(path))
    assert run.start_seen and run.metrics is not None and analysis.NOT_SEEN not in " ".join(run.notes)


def test_a_node_that_cannot_start_fails_the_bringup_with_its_reason(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("sim_node:\n  ros__parameters:\n    plant: no_such_plant\n")
    proc = _bringup("--nodes", "sim,controller", "--params-file", str(f))
    assert proc.wait(guard(30)) == 1
    assert "no_such_plant" in proc.stdout.read().decode()


@pytest.mark.parametrize("args, message", [
    (["--nodes", "sim,planner"], "unknown node(s) ['planner']"),
    (["--nodes", "sim,sim"], "named twice"),
    (["--params-file", "/no/such.yaml"], "not found"),
])
def test_a_bad_command_line_exits_2_with_a_message(args, message):
    proc = _bringup(*args)
    assert proc.wait(guard(30)) == 2
    assert message in proc.stdout.read().decode()


def test_command_line_helpers():
    assert bringup.parse_nodes("controller, sim,guidance") == ["sim", "guidance", "controller"]
    ours, ros = bringup.split_ros_args(["--nodes", "sim", "--ros-args", "-p", "a:=1"])
    assert ours == ["--nodes", "sim"] and ros == ["--ros-args", "-p", "a:=1"]
    # the file, then use_sim_time, then the user's own arguments (which win at equal rank)
    assert bringup.ros_arguments(Path("/p.yaml"), True, ros) == [
        "--ros-args", "--params-file", "/p.yaml", "-p", "use_sim_time:=true", "--ros-args", "-p", "a:=1"]
    assert bringup.ros_arguments(None, None, []) == ["--ros-args"]
    assert bringup.resolve_params_file("config/params.yaml") == ROOT / "config" / "params.yaml"
    for key, exe in bringup.NODES.items():
        if key != "can_bridge" or (ROOT / "crawler_sm_adrc/nodes/can_bridge_node.py").exists():
            assert bringup.node_class(key).NAME == exe


# ---- launch files: not runnable here (no launch_ros), so compiled and checked statically

def _console_scripts() -> set[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "console_scripts"
                                                for t in node.targets):
            return {ast.literal_eval(e).split("=", 1)[0].strip() for e in node.value.elts}
    raise AssertionError("setup.py has no console_scripts list")


def _launch_nodes(path: Path) -> list[dict]:
    """package/executable/name of each launch_ros Node(...) call (literals or module constants)."""
    tree = ast.parse(path.read_text())
    consts = {t.id: ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
              and isinstance(n.value, ast.Constant) for t in n.targets if isinstance(t, ast.Name)}

    def value(v):
        return consts[v.id] if isinstance(v, ast.Name) else ast.literal_eval(v)

    return [{k.arg: value(k.value) for k in node.keywords if k.arg in ("package", "executable", "name")}
            for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Node"]


def _launch_arguments(path: Path) -> set[str]:
    return {ast.literal_eval(n.args[0]) for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "DeclareLaunchArgument"}


@pytest.mark.parametrize("path", LAUNCH, ids=lambda p: p.name)
def test_launch_file_compiles_and_names_existing_executables(path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / "x.pyc"), doraise=True)
    nodes = _launch_nodes(path)
    assert nodes and all(n["package"] == "crawler_sm_adrc" for n in nodes)
    assert {n["executable"] for n in nodes} <= _console_scripts()
    assert _launch_arguments(path) == {"params_file", "use_sim_time", "namespace", "path_file", "record"}


def _node_keywords(path: Path) -> list[dict[str, str]]:
    """Each Node(...) call's keywords, unparsed (CI has no launch_ros to evaluate them)."""
    return [{k.arg: ast.unparse(k.value) for k in n.keywords} for n in ast.walk(ast.parse(path.read_text()))
            if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]


def _argument_default(path: Path, name: str):
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "DeclareLaunchArgument" \
                and ast.literal_eval(n.args[0]) == name:
            return next(k.value for k in n.keywords if k.arg == "default_value")


@pytest.mark.parametrize("path", LAUNCH, ids=lambda p: p.name)
def test_launch_files_take_a_namespace_and_a_path_file(path):
    for kw in _node_keywords(path):
        assert kw["namespace"] == "namespace", kw
    guidance = [kw for kw in _node_keywords(path) if kw["executable"] == "'guidance_node'"]
    assert len(guidance) == 1 and "{'path_file': LaunchConfiguration('path_file')}" in guidance[0]["parameters"]


def test_sil_launch_drives_the_u_path_by_default_on_its_own_clock():
    path = ROOT / "launch" / "sil.launch.py"
    tree = ast.parse(path.read_text())
    consts = {t.id: ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
              for t in n.targets if isinstance(t, ast.Name)
              and isinstance(n.value, (ast.Constant, ast.List))}
    default = _argument_default(path, "path_file")
    value = consts[default.id] if isinstance(default, ast.Name) else ast.literal_eval(default)
    from crawler_sm_adrc.core.resources import resolve
    assert resolve(value).is_file() and resolve(value).name == "u_path.csv"   # what the README says
    # every node of the robot: /clock -> <namespace>/clock (two SIL robots, two clocks)
    assert consts["CLOCK_REMAP"] == [("/clock", "clock")]
    for kw in _node_keywords(path):
        assert kw.get("remappings") == "CLOCK_REMAP", kw


def test_launch_files_start_the_nodes_of_their_use():
    by_name = {p.name: {n["executable"] for n in _launch_nodes(p)} for p in LAUNCH}
    assert by_name == {"sil.launch.py": {"sim_node", "guidance_node", "controller_node", "crawler_record"},
                       "robot.launch.py": {"guidance_node", "controller_node", "can_bridge_node",
                                           "crawler_record"}}


def _started_nodes(path: Path) -> list[str]:
    """The executables in the order the LaunchDescription lists their Node actions."""
    tree = ast.parse(path.read_text())
    named = {t.id: n.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
             for t in n.targets if isinstance(t, ast.Name)}
    ld = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "LaunchDescription")
    out = []
    for e in ld.args[0].elts:
        e = named.get(e.id, e) if isinstance(e, ast.Name) else e
        if isinstance(e, ast.Call) and getattr(e.func, "id", "") == "Node":
            out.append(next(ast.literal_eval(k.value) for k in e.keywords if k.arg == "executable"))
    return out


@pytest.mark.parametrize("path", LAUNCH, ids=lambda p: p.name)
def test_launch_record_argument_starts_the_recorder_first_and_only_when_given(path):
    """record:=<bag> runs crawler_record into <bag> (its clock the robot's), before the nodes
    it records; without it, no recorder."""
    assert _argument_default(path, "record").value == ""
    nodes = _node_keywords(path)
    recorder = [kw for kw in nodes if kw["executable"] == "'crawler_record'"]
    assert len(recorder) == 1
    condition = recorder[0]["condition"].replace("recording", "NotEqualsSubstitution(LaunchConfiguration('record'), '')")
    assert condition == "IfCondition(NotEqualsSubstitution(LaunchConfiguration('record'), ''))"
    assert "{'output': LaunchConfiguration('record')}" in recorder[0]["parameters"]
    assert _started_nodes(path)[0] == "crawler_record"
    if path.name == "sil.launch.py":
        assert recorder[0]["remappings"] == "CLOCK_REMAP"


def test_sil_launch_holds_the_sim_for_its_recorder_and_ends_with_the_sim():
    """sim_node's wait_for_recorder is true exactly when record:= is given, and the launch
    shuts down when sim_node exits (end_at_goal): the recorder then closes its bag."""
    text = (ROOT / "launch" / "sil.launch.py").read_text()
    tree = ast.parse(text)
    sim = [kw for kw in _node_keywords(ROOT / "launch" / "sil.launch.py") if kw["executable"] == "'sim_node'"]
    assert len(sim) == 1 and "'wait_for_recorder': ParameterValue(recording, value_type=bool)" in sim[0]["parameters"]
    assigns = {t.id: ast.unparse(n.value) for n in ast.walk(tree) if isinstance(n, ast.Assign)
               for t in n.targets if isinstance(t, ast.Name)}
    assert assigns["recording"] == "NotEqualsSubstitution(LaunchConfiguration('record'), '')"
    handlers = [ast.unparse(n) for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "OnProcessExit"]
    assert len(handlers) == 1 and "target_action=sim" in handlers[0] and "Shutdown(" in handlers[0]
    # the parameter the launch sets exists, with the defaults the launch relies on
    from crawler_sm_adrc.core.params import SimNodeParams
    assert SimNodeParams().wait_for_recorder is False and SimNodeParams().end_at_goal is True


@pytest.mark.parametrize("path", LAUNCH, ids=lambda p: p.name)
def test_launch_file_generates_a_description_where_launch_ros_exists(path):
    pytest.importorskip("launch_ros")
    import importlib.util
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    ld = module.generate_launch_description()
    assert len(ld.entities) == {"sil.launch.py": 10, "robot.launch.py": 9}[path.name]


def test_default_executor_is_events_only_without_publishing_threads():
    assert bringup.default_executor(["guidance", "controller"]) == "events"
    assert bringup.default_executor(["sim", "guidance", "controller"]) == "single"
    assert bringup.default_executor(["guidance", "controller", "can_bridge"]) == "single"
    assert bringup.build_parser().parse_args([]).executor == "auto"
