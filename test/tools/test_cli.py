"""Every tool's command line: --help without starting anything, unknown and abbreviated flags
refused, ROS arguments stripped (with a line) or passed to ROS; the shared helpers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from crawler_sm_adrc import cli
from machine_speed import guard

REPO = Path(__file__).resolve().parents[2]
#: tool -> (module, a prefix of one of its long options)
TOOLS = {
    "crawler_demo": ("crawler_sm_adrc.tools.demo", "--back"),
    "crawler_tune": ("crawler_sm_adrc.tools.tune", "--particle"),
    "crawler_compare": ("crawler_sm_adrc.tools.compare", "--particle"),
    "m8_sim_board": ("crawler_sm_adrc.canbus.sim_board", "--interf"),
    "crawler_report": ("crawler_sm_adrc.tools.report", "--no-plot"),
    "crawler_record": ("crawler_sm_adrc.tools.record", "--no-pre"),
    "crawler_bringup": ("crawler_sm_adrc.tools.bringup", "--node"),
    "crawler_identify": ("crawler_sm_adrc.tools.identify", "--hold"),
}
#: these pass ROS arguments to ROS; the others start no node and say they ignore them
ROS_TOOLS = {"crawler_record", "crawler_bringup"}


def _run(args, code=None, timeout=60):
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=guard(timeout), stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("tool", TOOLS)
def test_help_answers_without_starting_anything(tool, tmp_path):
    module, _ = TOOLS[tool]
    r = _run([module, "--ros-args", "-p", "a:=1", "--", "--help"])
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: {tool}") and "Traceback" not in r.stderr
    # nothing started: no node's log line, no bus, no output files
    for started in ("running ", "m8_sim_board: virtual", "recording", "[INFO]"):
        assert started not in r.stdout + r.stderr, (started, r.stderr)
    if tool not in ROS_TOOLS:
        assert "ignoring ROS arguments (this tool starts no ROS node): --ros-args -p a:=1" in r.stderr


@pytest.mark.parametrize("tool", TOOLS)
def test_unknown_and_abbreviated_flags_are_refused(tool):
    module, prefix = TOOLS[tool]
    for flag in ("--no-such-flag", prefix):
        r = _run([module, flag, "1"])
        assert r.returncode == 2, (flag, r.stderr)
        assert f"unrecognized arguments: {flag}" in r.stderr or "error:" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr


def test_split_ros_args_follows_rcl():
    assert cli.split_ros_args(["a", "--ros-args", "-p", "x:=1", "--", "b", "--ros-args", "-r", "c:=d"]) == (
        ["a", "b"], ["--ros-args", "-p", "x:=1", "--ros-args", "-r", "c:=d"])
    assert cli.split_ros_args(["a", "--", "b"]) == (["a", "--", "b"], [])


def test_require_names_the_missing_package_and_its_keys(monkeypatch):
    import importlib

    real = importlib.import_module

    def without_rosbags(name, *args):
        if name.split(".")[0] == "rosbags":
            raise ModuleNotFoundError("No module named 'rosbags'", name="rosbags")
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", without_rosbags)
    with pytest.raises(cli.MissingDependency, match=r"t needs the Python package 'rosbags'.*"
                                                    r"pip install rosbags; rosdep key python3-rosbags-pip"):
        cli.require("t", "rosbags")
    assert cli.require("t", "json").dumps([]) == "[]"


def test_check_new_file(tmp_path):
    f = tmp_path / "x"
    assert cli.check_new_file(f, False) == f
    f.write_text("")
    with pytest.raises(cli.CommandLineError, match="exists: not overwritten"):
        cli.check_new_file(f, False)
    assert cli.check_new_file(f, True) == f


def test_ctrl_c_and_a_missing_package_are_one_line_anywhere(capsys):
    def interrupted():
        raise KeyboardInterrupt

    def missing():
        raise cli.MissingDependency("x needs the Python package 'y'")

    assert cli.run("x", interrupted) == 130 and "x: interrupted" in capsys.readouterr().err
    assert cli.run("x", missing) == 1 and "x: error: x needs the Python package 'y'" in capsys.readouterr().err
    # outside run(): a tool's module-level imports
    for raise_it, text in (("raise KeyboardInterrupt", "interrupted"),
                           ("raise cli.MissingDependency(\"t needs the Python package 'q'\")", "needs the Python package 'q'")):
        r = _run(None, code=f"import sys; sys.argv = ['tool']\nfrom crawler_sm_adrc import cli\n{raise_it}")
        assert r.returncode != 0 and text in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_the_shared_integer_types_accept_their_range_and_name_what_was_expected():
    import argparse
    assert cli.positive_int("3") == 3 and cli.non_negative_int("0") == 0
    for parse, text, message in ((cli.positive_int, "0", "must be a positive integer, got 0"),
                                 (cli.non_negative_int, "-1", "must be a non-negative integer"),
                                 (cli.int_at_least(3, "at least 3"), "2", "at least 3 integer"),
                                 (cli.positive_int, "2.5", "expected a positive integer, got '2.5'")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            parse(text)
