"""trials/analysis.py: where a recorded trial ends. The robot's own goal (guidance_node's "goal
reached" on /diagnostics) ends the metrics and the command statistics, even when the pose the
bag holds never comes within goal_tolerance of the path's end."""

from __future__ import annotations

import numpy as np
import pytest

from bagfixtures import write_sim_bag
from crawler_sm_adrc.core import metrics, simulate
from crawler_sm_adrc.core.guidance import GuidanceParams
from crawler_sm_adrc.core.paths import Path as RefPath
from crawler_sm_adrc.core.paths import load_waypoints
from crawler_sm_adrc.core.resources import resolve
from crawler_sm_adrc.trials import analysis

U_FILE = resolve("config/paths/u_path.csv")
SHORT = 0.04     # m: the true pose rests this much further short of the end (goal_tolerance 3 cm)


@pytest.fixture(scope="module")
def sim():
    return simulate.run(simulate.make_scenario("u"))


@pytest.fixture(scope="module")
def short(sim):
    """The run with its true pose moved SHORT back along the path's final direction: what a
    localisation error does to the truth while the robot's own latch fires where it did."""
    path = RefPath(load_waypoints(U_FILE))
    a = float(path.alpha[-1])
    series = dict(sim.series)
    series["x"] = sim.series["x"] - SHORT * np.cos(a)
    series["y"] = sim.series["y"] - SHORT * np.sin(a)
    return simulate.SimResult(t=sim.t, series=series, done=True, diverged=False, goal_time=sim.goal_time)


def test_the_truth_short_of_the_end_never_latches_by_itself(short):
    path = RefPath(load_waypoints(U_FILE))
    s = short.series
    e = metrics.path_errors(path, short.t, s["x"], s["y"], s["theta"], params=GuidanceParams())
    assert e.goal is None      # the premise of the tests below


def test_the_metrics_end_where_the_robot_reported_the_goal(short, tmp_path):
    write_sim_bag(tmp_path / "b", short, load_waypoints(U_FILE), t0=100.0)
    run = analysis.analyse(tmp_path / "b")
    assert run.source == "/ground_truth"
    assert run.metrics["goal_time"] == pytest.approx(short.goal_time, abs=1e-9)
    assert run.metrics["after_goal"] == pytest.approx(short.t[-1] - short.goal_time, abs=1e-9)
    assert any("reported 'goal reached'" in n and "never came within goal_tolerance" in n for n in run.notes)
    assert not any("cut short" in n for n in run.notes)
    assert run.commands.duration == pytest.approx(short.goal_time, abs=1e-9)   # the same window
    # the statistics are those of the errors up to that pose
    k = int(np.searchsorted(short.t, short.goal_time))
    want = metrics.tracking_metrics(run.t, run.errors["lateral"], run.errors["longitudinal"],
                                    run.errors["heading"], goal=k)
    assert run.metrics["whole"] == want["whole"]


def test_without_guidance_diagnostics_the_latch_runs_on_the_bags_pose(short, sim, tmp_path):
    write_sim_bag(tmp_path / "plain", short, load_waypoints(U_FILE), extras=False)
    run = analysis.analyse(tmp_path / "plain")
    assert run.metrics["goal_time"] is None
    assert any("no guidance_node status" in n for n in run.notes)
    assert any("never reported the goal: cut short?" in n for n in run.notes)
    write_sim_bag(tmp_path / "onpath", sim, load_waypoints(U_FILE), extras=False)
    assert analysis.analyse(tmp_path / "onpath").metrics["goal_time"] is not None


def test_a_robot_that_never_reported_the_goal_has_none(sim, tmp_path):
    cut = simulate.SimResult(t=sim.t, series=sim.series, done=False, diverged=False, goal_time=None)
    write_sim_bag(tmp_path / "b", cut, load_waypoints(U_FILE))
    run = analysis.analyse(tmp_path / "b")
    assert run.metrics["goal_time"] is None        # the true pose did reach it: the robot's word counts
    assert any("never reported 'goal reached'" in n for n in run.notes)
