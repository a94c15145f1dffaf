"""crawler_report on bags of core-simulator runs: numbers equal the core's, figures, bad bags."""

from __future__ import annotations

import csv
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bagfixtures import odometry, write_sim_bag
from crawler_sm_adrc.core import metrics, simulate
from crawler_sm_adrc.core.guidance import GuidanceParams
from crawler_sm_adrc.core.paths import Path as RefPath
from crawler_sm_adrc.core.paths import load_waypoints
from crawler_sm_adrc.core.resources import resolve
from crawler_sm_adrc.tools import report
from crawler_sm_adrc.trials import analysis
from crawler_sm_adrc.trials.bagwrite import BagWriter, qos
from machine_speed import guard

U_FILE = resolve("config/paths/u_path.csv")
T0 = 100.0


@pytest.fixture(scope="module")
def sim():
    return simulate.run(simulate.make_scenario("u"))


@pytest.fixture(scope="module")
def bags(sim, tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    wp = load_waypoints(U_FILE)
    write_sim_bag(d / "mcap", sim, wp)
    write_sim_bag(d / "sqlite", sim, wp, storage="sqlite3", extras=False)
    write_sim_bag(d / "nopath", sim, None, extras=False)
    write_sim_bag(d / "odom_only", sim, wp, truth=False, extras=False)
    slower = simulate.run(simulate.make_scenario("u", guidance={"k_theta": 2.0}))
    write_sim_bag(d / "other", slower, wp, extras=False)
    return d, slower


def _core(result, true_pose=True, robot_goal=False):
    """The core's metrics of the bag's pose; ``robot_goal``: ending where the robot's own latch
    fired (the bag's guidance_node "goal reached"), else at the latch on that pose."""
    s = result.series
    k = "" if true_pose else "_meas"
    t = T0 + result.t
    e = metrics.path_errors(RefPath(load_waypoints(U_FILE)), t, s["x" + k], s["y" + k], s["theta" + k],
                            params=GuidanceParams())
    goal = int(np.searchsorted(result.t, result.goal_time)) if robot_goal else e.goal
    return metrics.tracking_metrics(t, e.lateral, e.longitudinal, e.heading, goal=goal)


def _close(a: dict, b: dict):
    for section in ("whole", "converged"):
        for key in metrics.STAT_KEYS:
            assert a[section][key] == pytest.approx(b[section][key], rel=1e-9, abs=1e-12), (section, key)
    assert a["converge_time"] == pytest.approx(b["converge_time"], abs=1e-9)


@pytest.mark.parametrize("bag,kw", [("mcap", {}), ("sqlite", {}), ("nopath", {"path_file": "u"}),
                                    ("mcap", {"path_file": str(U_FILE)})])
def test_numbers_equal_core_metrics(sim, bags, bag, kw):
    run = analysis.analyse(bags[0] / bag, **kw)
    assert run.source == "/ground_truth"
    _close(run.metrics, _core(sim, robot_goal=bag == "mcap"))   # mcap: with guidance_node's diagnostics
    # and the true-pose errors the simulator logged itself (at its guidance steps; it steps
    # the projection at the guidance period and with the terrain slope: sub-micron apart)
    np.testing.assert_allclose(run.errors["lateral"][::2], sim.series["lateral"][::2], atol=1e-5)


def test_odom_used_without_ground_truth(sim, bags):
    run = analysis.analyse(bags[0] / "odom_only")
    assert run.source == "/odom"
    assert "ground_truth" in run.missing
    _close(run.metrics, _core(sim, true_pose=False))


def test_cli_tables_csv_improvement_and_figures(sim, bags, tmp_path, capsys):
    d, slower = bags
    out = tmp_path / "out"
    rc = report.main([str(d / "mcap"), str(d / "other"), "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "## Whole run, start to goal (Tables 4/6)" in text and "## After first convergence" in text
    assert "The metrics end at the goal" in text
    base, other = _core(sim, robot_goal=True), _core(slower)
    expected_row = "| mcap | " + " | ".join(f"{base['whole'][k] * s:.2f}" for k, _, s in metrics.TABLE_COLUMNS)
    assert expected_row in text
    assert "errors from **/ground_truth**" in text
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [(r["run"], r["section"]) for r in rows] == [("mcap", "whole"), ("mcap", "converged"),
                                                        ("other", "whole"), ("other", "converged")]
    assert float(rows[2]["mean_lateral_m"]) == pytest.approx(other["whole"]["mean_lateral"], rel=1e-5)
    imp = list(csv.DictReader(open(out / "improvement.csv")))
    assert imp[0]["run"] == "other" and imp[0]["baseline"] == "mcap"
    for k, _ in analysis.IMPROVED:
        want = metrics.improvement(base["whole"][k], other["whole"][k])   # eq. 47
        assert float(imp[0][f"{k}_percent"]) == pytest.approx(want, rel=1e-5)
    # figures: non-empty PNGs of the size the plotting functions ask for (inches x 110 dpi)
    sizes = {"trajectory.png": (1210, 660), "errors.png": (1100, 880), "tracks.png": (1210, 319),
             "disturbance.png": (1100, 715), "disturbance_map_mcap.png": (880, 715)}
    for name, size in sizes.items():
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
        assert struct.unpack(">II", data[16:24]) == size, name
    assert (out / "diagnostics.png").stat().st_size > 5_000


def _parked(sim, seconds):
    """The run, then the robot standing at its final pose for ``seconds`` (0.01 s periods)."""
    n = int(seconds / 0.01)
    series = {k: np.concatenate([v, np.full(n, v[-1])]) for k, v in sim.series.items()}
    for k in ("v", "omega", "v_meas", "v_left", "v_right"):
        series[k][-n:] = 0.0
    t = np.concatenate([sim.t, sim.t[-1] + 0.01 * np.arange(1, n + 1)])
    return simulate.SimResult(t=t, series=series, done=True, diverged=False)


def test_time_parked_at_the_goal_is_not_counted(sim, tmp_path, capsys):
    """23 s parked after the goal would give ITAE 60 against 1.8: the metrics end at the goal."""
    write_sim_bag(tmp_path / "parked", _parked(sim, 20.0), load_waypoints(U_FILE), extras=False)
    run = analysis.analyse(tmp_path / "parked")
    plain = analysis.analyse(tmp_path / "parked", path_file="u")
    _close(run.metrics, _core(sim))                     # the same numbers as without the parking
    assert run.metrics["after_goal"] > 20.0 and plain.metrics["goal_time"] == run.metrics["goal_time"]
    assert any("not in the metrics" in n for n in run.notes)
    full = metrics.tracking_metrics(run.t, run.errors["lateral"], run.errors["longitudinal"],
                                    run.errors["heading"])
    assert full["whole"]["itae"] > 2 * run.metrics["whole"]["itae"]   # what it used to count
    report.main([str(tmp_path / "parked"), "-o", str(tmp_path / "o"), "--no-plots"])
    assert "| after the goal, not counted (s) |" in capsys.readouterr().out


def _late_bag(sim, path, k0):
    """A bag of the run from control period ``k0`` on (the recorder started late)."""
    cut = simulate.SimResult(t=sim.t[k0:], series={k: v[k0:] for k, v in sim.series.items()},
                             done=True, diverged=False)
    write_sim_bag(path, cut, load_waypoints(U_FILE), extras=False)


@pytest.mark.parametrize("k0,why", [(400, "mid-path"), (60, "already moving")])
def test_a_bag_without_the_runs_start_is_warned_and_its_maxima_not_reported(sim, tmp_path, capsys, k0, why):
    _late_bag(sim, tmp_path / "late", k0)
    write_sim_bag(tmp_path / "full", sim, load_waypoints(U_FILE), extras=False)
    run = analysis.analyse(tmp_path / "late")
    assert not run.start_seen and any(why in n and "WARNING" in n for n in run.notes), run.notes
    assert run.metrics["converged"] is not None         # from convergence on: still measured
    assert np.nanmax(np.abs(run.errors["lateral"])) < 0.2   # searched from where the robot is
    rc = report.main([str(tmp_path / "full"), str(tmp_path / "late"), "-o", str(tmp_path / "o"), "--no-plots"])
    cap = capsys.readouterr()
    out = cap.out
    assert rc == 0 and f"crawler_report: warning: late: " in cap.err and why in cap.err
    whole = out[out.index("## Whole run"):out.index("## After first convergence")]
    assert f"| late | {analysis.NOT_SEEN} |" in whole
    assert f"{run.metrics['whole']['max_lateral'] * 100:.2f}" not in whole.split("| late |")[1].split("\n")[0]
    rows = list(csv.DictReader(open(tmp_path / "o" / "metrics.csv")))
    late = [r for r in rows if r["run"] == "late"]
    assert late[0]["status"] == analysis.NOT_SEEN and late[0]["max_lateral_m"] == ""
    assert late[1]["status"] == "ok" and late[1]["max_lateral_m"] != ""
    imp = [r for r in csv.DictReader(open(tmp_path / "o" / "improvement.csv")) if r["section"] == "whole"]
    assert imp[0]["max_lateral_percent"] == ""


def test_a_bag_from_the_start_is_not_warned(bags):
    run = analysis.analyse(bags[0] / "mcap")
    assert run.start_seen and not any("WARNING" in n for n in run.notes)


def test_missing_topics_are_named_and_the_rest_reported(bags, capsys, tmp_path):
    rc = report.main([str(bags[0] / "sqlite"), "-o", str(tmp_path / "o")])
    text = capsys.readouterr().out
    assert rc == 0
    for topic in ("joint_states", "track_cmd", "controller/disturbance", "diagnostics"):
        assert f"missing `{topic}`" in text
    assert (tmp_path / "o" / "errors.png").is_file()
    assert not (tmp_path / "o" / "tracks.png").exists()


def test_no_path_reports_figures_but_fails(bags, capsys, tmp_path):
    rc = report.main([str(bags[0] / "nopath"), "-o", str(tmp_path / "o")])
    cap = capsys.readouterr()
    assert rc == 1 and "--path-file" in cap.out and "no reference path" in cap.err
    assert (tmp_path / "o" / "trajectory.png").is_file()


def test_cut_short_bag(sim, tmp_path):
    """A writer that never closed, stopped mid-run: reported, and said to be cut short."""
    w = write_sim_bag(tmp_path / "live", sim, load_waypoints(U_FILE), extras=False, close=False,
                      flush_period=1e9)
    w.flush()
    w.write_metadata()
    full = tmp_path / "live" / "live_0.mcap"
    data = full.read_bytes()
    (tmp_path / "cut").mkdir()
    shutil.copy(tmp_path / "live" / "metadata.yaml", tmp_path / "cut")
    (tmp_path / "cut" / "live_0.mcap").write_bytes(data[: len(data) // 2])
    run = analysis.analyse(tmp_path / "cut")
    text = " ".join(run.notes)
    assert "unfinished record" in text and "cut short" in text
    n = len(run.t)
    assert 0 < n < len(sim.t)
    np.testing.assert_allclose(run.x, sim.series["x"][:n], atol=1e-12)


def test_time_jump_uses_longest_monotonic_stretch(sim, tmp_path):
    with BagWriter(tmp_path / "j") as w:
        c = w.add_topic("/ground_truth", "nav_msgs/msg/Odometry", [qos()])
        s = sim.series
        for k in range(50):                       # a short run, then the clock restarts
            w.write(c, k, odometry(500.0 + 0.01 * k, s["x"][k], s["y"][k], s["theta"][k]))
        for k in range(len(sim.t)):
            w.write(c, 100 + k, odometry(T0 + sim.t[k], s["x"][k], s["y"][k], s["theta"][k]))
    run = analysis.analyse(tmp_path / "j", path_file=str(U_FILE))
    assert any("time goes back" in n for n in run.notes)
    assert len(run.t) == len(sim.t)
    _close(run.metrics, _core(sim))


def _cli(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(report.__file__).parents[2]),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "crawler_sm_adrc.tools.report", *args],
                          capture_output=True, text=True, env=env, timeout=guard(60))


def test_bad_input_clear_error_no_traceback(tmp_path):
    (tmp_path / "notabag").mkdir()
    (tmp_path / "notabag" / "readme.txt").write_text("x")
    with BagWriter(tmp_path / "empty") as w:
        w.add_topic("/odom", "nav_msgs/msg/Odometry")
    with BagWriter(tmp_path / "noodom") as w:
        c = w.add_topic("/track_cmd", "std_msgs/msg/Float64MultiArray")
        from bagfixtures import labelled
        for k in range(5):
            w.write(c, k, labelled(("left", "right"), (1, 2)))
    cases = {"notabag": "not a rosbag2 bag", "empty": "empty bag",
             "noodom": "neither ground_truth nor odom", "missing": "no such file"}
    r = _cli(*(str(tmp_path / c) for c in cases), "-o", str(tmp_path / "o"))
    assert r.returncode == 1
    assert "Traceback" not in r.stderr + r.stdout
    for case, msg in cases.items():
        assert msg in r.stderr, (case, r.stderr)
    assert _cli().returncode == 2


def test_report_and_bag_reading_need_no_ros():
    code = ("import sys, crawler_sm_adrc.tools.report, crawler_sm_adrc.trials.bagread, "
            "crawler_sm_adrc.trials.analysis, crawler_sm_adrc.trials.render, "
            "crawler_sm_adrc.trials.recording, crawler_sm_adrc.trials.plots, "
            "crawler_sm_adrc.trials.bagwrite; assert 'rclpy' not in sys.modules, 'rclpy imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=guard(60),
                       env={**os.environ, "PYTHONPATH": str(Path(report.__file__).parents[2])})
    assert r.returncode == 0, r.stderr


def test_arrays_without_the_labels_are_counted_not_dropped_silently(tmp_path):
    from bagfixtures import labelled
    with BagWriter(tmp_path / "b") as w:
        o = w.add_topic("/odom", "nav_msgs/msg/Odometry")
        c = w.add_topic("/track_cmd", "std_msgs/msg/Float64MultiArray")
        for k in range(20):
            t = 0.1 * k
            w.write(o, int(t * 1e9), odometry(t, 0.1 * k, 0.2, 0.0))
            w.write(c, int(t * 1e9), labelled(("left", "right"), (1.0, 2.0)) if k % 2
                    else labelled(("a", "b"), (1.0, 2.0)))
    run = analysis.analyse(tmp_path / "b", path_file="u")
    assert any(n.startswith("/track_cmd: 10 of 20 message(s) skipped") and "lacks" in n
               for n in run.notes), run.notes
    assert list(run.tracks["u_left"]) == [1.0] * 10


@pytest.mark.parametrize("text,why", [("", "no waypoints"), ("x,y\n", "at least two distinct points"),
                                      ("x,y\n1,2\n", "got 1 waypoint")])
def test_a_bad_path_file_is_one_clear_line(bags, tmp_path, text, why):
    f = tmp_path / "p.csv"
    f.write_text(text)
    r = _cli(str(bags[0] / "mcap"), "--path-file", str(f), "-o", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"--path-file '{f}'" in r.stderr and why in r.stderr
    with pytest.raises(analysis.ReportError, match=why):
        analysis.analyse(bags[0] / "mcap", path_file=str(f))


def test_a_corrupt_metadata_yaml_is_not_called_missing(bags, tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n  : :\n")
    r = _cli(str(tmp_path / "bad"), "-o", str(tmp_path / "o"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    line = [x for x in r.stderr.splitlines() if "bad" in x][0]
    assert "metadata.yaml is unreadable (ParserError" in line and "no metadata.yaml" not in line
    shutil.copytree(bags[0] / "mcap", tmp_path / "readable")
    (tmp_path / "readable" / "metadata.yaml").write_text("x: [\n")
    run = analysis.analyse(tmp_path / "readable")
    assert run.metrics is not None and any("unreadable (ParserError" in n for n in run.notes)


def test_report_cli_refuses_abbreviations_answers_help_and_ignores_ros_args(bags, tmp_path):
    r = _cli(str(bags[0] / "mcap"), "--no-plot")                  # --no-plots abbreviated
    assert r.returncode == 2 and "unrecognized arguments: --no-plot" in r.stderr
    r = _cli("--help")
    assert r.returncode == 0 and "usage: crawler_report" in r.stdout
    r = _cli(str(bags[0] / "mcap"), "--no-plots", "-o", str(tmp_path / "o"), "--ros-args", "-p", "a:=1")
    assert r.returncode == 0 and "ignoring ROS arguments" in r.stderr
