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
from crawler_sm_adrc.tools.bagwrite import BagWriter, qos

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


def _core(result, true_pose=True):
    s = result.series
    k = "" if true_pose else "_meas"
    t = T0 + result.t
    lat, lon, hdg, _ = metrics.errors_along_path(RefPath(load_waypoints(U_FILE)), t, s["x" + k],
                                                 s["y" + k], s["theta" + k], params=GuidanceParams())
    return metrics.tracking_metrics(t, lat, lon, hdg)


def _close(a: dict, b: dict):
    for section in ("whole", "converged"):
        for key in metrics.STAT_KEYS:
            assert a[section][key] == pytest.approx(b[section][key], rel=1e-9, abs=1e-12), (section, key)
    assert a["converge_time"] == pytest.approx(b["converge_time"], abs=1e-9)


@pytest.mark.parametrize("bag,kw", [("mcap", {}), ("sqlite", {}), ("nopath", {"path_file": "u"}),
                                    ("mcap", {"path_file": str(U_FILE)})])
def test_numbers_equal_core_metrics(sim, bags, bag, kw):
    run = report.analyse(bags[0] / bag, **kw)
    assert run.source == "/ground_truth"
    _close(run.metrics, _core(sim))
    # and the true-pose errors the simulator logged itself (at its guidance steps; it steps
    # the projection at the guidance period and with the terrain slope: sub-micron apart)
    np.testing.assert_allclose(run.errors["lateral"][::2], sim.series["lateral"][::2], atol=1e-5)


def test_odom_used_without_ground_truth(sim, bags):
    run = report.analyse(bags[0] / "odom_only")
    assert run.source == "/odom"
    assert "ground_truth" in run.missing
    _close(run.metrics, _core(sim, true_pose=False))


def test_cli_tables_csv_improvement_and_figures(sim, bags, tmp_path, capsys):
    d, slower = bags
    out = tmp_path / "out"
    rc = report.main([str(d / "mcap"), str(d / "other"), "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "## Whole run (Tables 4/6)" in text and "## After first convergence" in text
    base, other = _core(sim), _core(slower)
    expected_row = "| mcap | " + " | ".join(f"{base['whole'][k] * s:.2f}" for k, _, s in metrics.TABLE_COLUMNS)
    assert expected_row in text
    assert "errors from **/ground_truth**" in text
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [(r["run"], r["section"]) for r in rows] == [("mcap", "whole"), ("mcap", "converged"),
                                                        ("other", "whole"), ("other", "converged")]
    assert float(rows[2]["mean_lateral"]) == pytest.approx(other["whole"]["mean_lateral"], rel=1e-12)
    imp = list(csv.DictReader(open(out / "improvement.csv")))
    assert imp[0]["run"] == "other" and imp[0]["baseline"] == "mcap"
    for k, _ in report.IMPROVED:
        want = metrics.improvement(base["whole"][k], other["whole"][k])   # eq. 47
        assert float(imp[0][k]) == pytest.approx(want, rel=1e-9)
    # figures: non-empty PNGs of the size the plotting functions ask for (inches x 110 dpi)
    sizes = {"trajectory.png": (770, 660), "errors.png": (880, 880), "tracks.png": (880, 660),
             "disturbance.png": (880, 660), "disturbance_map_mcap.png": (770, 660)}
    for name, size in sizes.items():
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
        assert struct.unpack(">II", data[16:24]) == size, name
    assert (out / "diagnostics.png").stat().st_size > 5_000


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
    run = report.analyse(tmp_path / "cut")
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
    run = report.analyse(tmp_path / "j", path_file=str(U_FILE))
    assert any("time goes back" in n for n in run.notes)
    assert len(run.t) == len(sim.t)
    _close(run.metrics, _core(sim))


def _cli(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(report.__file__).parents[2]),
                                                        os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "crawler_sm_adrc.tools.report", *args],
                          capture_output=True, text=True, env=env, timeout=60)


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
    code = ("import sys, crawler_sm_adrc.tools.report, crawler_sm_adrc.tools.bagio, "
            "crawler_sm_adrc.tools.bagwrite; assert 'rclpy' not in sys.modules, 'rclpy imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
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
    run = report.analyse(tmp_path / "b", path_file="u")
    assert any(n.startswith("/track_cmd: 10 of 20 message(s) skipped") and "lacks" in n
               for n in run.notes), run.notes
    assert list(run.tracks["u_left"]) == [1.0] * 10
