"""crawler_report's command saturation / total variation, missed deadlines and the paper's
rows beside its tables, on bags of core-simulator runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml

from bagfixtures import write_sim_bag
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.paths import load_waypoints
from crawler_sm_adrc.core.resources import resolve
from crawler_sm_adrc.tools import report
from crawler_sm_adrc.trials import analysis, commands

U_FILE = resolve("config/paths/u_path.csv")
T0 = 100.0


@pytest.fixture(scope="module")
def sim():
    return simulate.run(simulate.make_scenario("u"))


def _clipped(sim, limit):
    """The run with its track commands clamped at ``limit`` (a controller at its limit)."""
    series = dict(sim.series)
    for k in ("u_left", "u_right"):
        series[k] = np.clip(series[k], -limit, limit)
    return simulate.SimResult(t=sim.t, series=series, done=True, diverged=False, goal_time=sim.goal_time)


def _params_with_limit(tmp_path, u_max):
    doc = yaml.safe_load(resolve("config/params.yaml").read_text())
    doc["/**/controller_node"]["ros__parameters"]["u_max"] = u_max
    f = tmp_path / "params.yaml"
    f.write_text(yaml.safe_dump(doc))
    return f


def _window(run):
    return (run.t >= run.t[0]) & (run.t <= run.t[0] + run.metrics["goal_time"])


def test_total_variation_and_no_saturation_of_the_shipped_run(sim, tmp_path):
    write_sim_bag(tmp_path / "b", sim, load_waypoints(U_FILE))
    run = analysis.analyse(tmp_path / "b")
    c = run.commands
    assert c is not None and c.limit == 24.0 and c.unit == "V"
    keep = _window(run)          # the commands are stamped as the poses: the same window
    for track in commands.TRACKS:
        u = sim.series[f"u_{track}"][keep]
        assert c.tv[track] == pytest.approx(np.abs(np.diff(u)).sum(), rel=1e-9)
        assert np.abs(u).max() < 24.0 and c.saturated[track] == 0.0   # below the limit throughout
    assert c.duration == pytest.approx(run.metrics["goal_time"], abs=1e-9)


def test_saturation_share_against_the_limit_the_controller_ran_with(sim, tmp_path, capsys):
    limit = 0.8 * float(np.abs(sim.series["u_left"]).max())
    write_sim_bag(tmp_path / "sat", _clipped(sim, limit), load_waypoints(U_FILE))
    params = _params_with_limit(tmp_path, limit)
    run = analysis.analyse(tmp_path / "sat", params_file=params)
    assert run.command_limit == pytest.approx(limit)
    keep = _window(run)
    for track in commands.TRACKS:
        u = np.clip(sim.series[f"u_{track}"], -limit, limit)[keep]
        share = np.mean(np.abs(u[:-1]) >= limit * (1 - 1e-9))   # equal 0.01 s periods
        assert share > 0.0 or track == "right"
        assert run.commands.saturated[track] == pytest.approx(share, abs=1e-5)
    rc = report.main([str(tmp_path / "sat"), "--params-file", str(params), "-o", str(tmp_path / "o"),
                      "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0 and "## Track commands, start to goal" in out
    row = next(line for line in out.splitlines() if line.startswith("| sat | ±"))
    assert f"{100 * run.commands.saturated['left']:.1f}" in row
    csv_row = next(csv.DictReader(open(tmp_path / "o" / "commands.csv")))
    assert float(csv_row["saturated_left_share"]) == pytest.approx(run.commands.saturated["left"], rel=1e-5)
    assert float(csv_row["tv_right"]) == pytest.approx(run.commands.tv["right"], rel=1e-5)


def test_a_bag_without_track_commands_says_so(sim, tmp_path, capsys):
    write_sim_bag(tmp_path / "bare", sim, load_waypoints(U_FILE), extras=False)
    report.main([str(tmp_path / "bare"), "-o", str(tmp_path / "o"), "--no-plots"])
    out = capsys.readouterr().out
    assert "| bare | no track_cmd in the bag |" in out
    assert "| bare | no controller status with missed_steps in /diagnostics |" in out
    assert not (tmp_path / "o" / "commands.csv").exists()


def test_missed_deadlines_are_counted(sim, tmp_path, capsys):
    write_sim_bag(tmp_path / "late", sim, load_waypoints(U_FILE), missed=[150, 151, 700],
                  missed_before=4)
    run = analysis.analyse(tmp_path / "late")
    d = run.deadlines
    assert (d.missed, d.before, d.warnings, d.status) == (3, 4, 2, "controller_node")
    report.main([str(tmp_path / "late"), "-o", str(tmp_path / "o"), "--no-plots"])
    assert f"| late | 3 | {d.steps} | 4 | 2 |" in capsys.readouterr().out


def test_deadline_counts_survive_a_restarted_controller():
    notes = []
    d = analysis.deadlines([("c", 5, 100, False), ("c", 7, 200, True), ("c", 1, 50, False),
                            ("c", 2, 90, True)], notes)
    assert (d.missed, d.steps, d.before, d.warnings) == (2 + 1 + 1, 100 + 50 + 40, 5, 2)
    assert analysis.deadlines([], notes) is None
    two = analysis.deadlines([("a", 0, 1, False), ("b", 9, 9, False), ("a", 1, 2, False)], notes)
    assert two.missed == 1 and any("'a' only" in n for n in notes)


def test_the_papers_table_beside_the_tables_of_its_path(sim, tmp_path, capsys):
    write_sim_bag(tmp_path / "u", sim, load_waypoints(U_FILE), extras=False)
    report.main([str(tmp_path / "u"), "-o", str(tmp_path / "o"), "--no-plots"])
    out = capsys.readouterr().out
    whole = out[out.index("## Whole run"):out.index("## After first convergence")]
    assert "| paper SPSMA (Table 4) | 4.02 | 1.08 | 7.81 | 1.32 | 8.28 | 1.41 | 0.56 | 3.19 |" in whole
    assert "Table 6" not in whole
    # a path that is not the paper's: no paper rows
    wp = np.asarray(load_waypoints(U_FILE))[: len(load_waypoints(U_FILE)) // 2]
    write_sim_bag(tmp_path / "half", sim, wp, extras=False)
    report.main([str(tmp_path / "half"), "-o", str(tmp_path / "o2"), "--no-plots"])
    out = capsys.readouterr().out
    assert "paper SPSMA" not in out and "not shown for this path" in out


def test_command_stats_refuses_bad_input():
    with pytest.raises(ValueError, match="limit"):
        commands.command_stats([0, 1], [0, 0], [0, 0], 0.0)
    with pytest.raises(ValueError, match="u_left has 1 samples"):
        commands.command_stats([0, 1], [0], [0, 0], 24.0)
    assert commands.command_stats([0.0], [1.0], [1.0], 24.0) is None


def test_where_the_robot_stopped_is_shown(sim, tmp_path, capsys):
    write_sim_bag(tmp_path / "stop", sim, load_waypoints(U_FILE), extras=False)
    run = analysis.analyse(tmp_path / "stop")
    end = np.hypot(sim.series["x"][-1] - run.path.x[-1], sim.series["y"][-1] - run.path.y[-1])
    assert run.stop == pytest.approx(end, abs=1e-9)
    assert any("where the robot stopped" in n and f"{100 * end:.2f} cm" in n for n in run.notes)
    report.main([str(tmp_path / "stop"), "-o", str(tmp_path / "o"), "--no-plots"])
    out = capsys.readouterr().out
    assert "last pose from the path's end (cm)" in out and f"| {100 * end:.2f} |" in out
