"""crawler_demo, the main job: tables in the paper's form and the figures, both backends."""

from __future__ import annotations

import pytest

from crawler_sm_adrc.tools import demo


def test_gain_sets_in_the_papers_order():
    sets = demo.gain_sets("u")
    assert list(sets)[:3] == ["SMA", "PSMA", "SPSMA"]
    assert all(f.is_file() for f in sets.values())


@pytest.mark.parametrize("backend", ["core", "nodes"])
def test_demo_prints_the_table_and_writes_the_figures(tmp_path, capsys, backend):
    rc = demo.main(["--no-fitness", "--backend", backend, "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "[U SMA] reached the end" in out
    assert "| Controller | Max lateral (cm) |" in out and "after first convergence" in out
    for name in ("trajectory", "errors", "tracks", "disturbance"):
        png = tmp_path / f"u_{name}.png"
        assert png.stat().st_size > 10_000, png
    assert (tmp_path / "u_metrics.csv").read_text().count("\n") >= 2


def test_unknown_gain_set_is_a_clear_error_listing_the_valid_keys(tmp_path, capsys):
    assert demo.main(["--no-fitness", "--backend", "core", "--paths", "u", "--gains", "smaa", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown gain set(s) smaa" in err and "choose from" in err
    for key in ("sma", "psma", "spsma"):
        assert key in err.split("choose from")[1]


def test_gains_run_in_the_order_given_the_first_is_the_baseline(tmp_path, capsys):
    assert list(demo.gain_sets("u", ["spsma", "sma"])) == ["SPSMA", "SMA"]
    assert demo.main(["--no-fitness", "--backend", "core", "--paths", "u", "--gains", "spsma", "sma", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.index("[U SPSMA]") < out.index("[U SMA]")
    assert "Improvement over SPSMA (eq. 47)" in out and "  SMA: max_position" in out


def test_one_gain_set_prints_no_empty_improvement_heading(tmp_path, capsys):
    assert demo.main(["--no-fitness", "--backend", "core", "--paths", "u", "--gains", "sma", "--out", str(tmp_path)]) == 0
    assert "Improvement over" not in capsys.readouterr().out


def test_a_run_that_did_not_finish_is_a_did_not_finish_row(tmp_path, capsys):
    """The paper's V SPSMA set chatters in this plant and never finishes the V path."""
    assert demo.main(["--no-fitness", "--backend", "core", "--paths", "v", "--gains", "sma", "spsma", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "[V SPSMA] did NOT reach the end" in out
    line = next(x for x in out.splitlines() if x.startswith("[V SPSMA] did NOT reach the end"))
    assert "chatter between the limits" in line and "docs/tuning.md" in line   # why, on its line
    assert "| SPSMA | ±24 V | 9" in out        # and its commands at the limit in the table
    assert out.count("| SPSMA | did not finish |") == 2          # both tables
    assert "  SPSMA: did not finish" in out and "-14387" not in out
    assert "SPSMA,did not finish,whole" in (tmp_path / "v_metrics.csv").read_text()


def test_demo_ros_args_are_ignored_with_a_line(tmp_path, capsys):
    assert demo.main(["--no-fitness", "--backend", "core", "--paths", "u", "--gains", "sma", "--out", str(tmp_path),
                      "--ros-args", "-p", "x:=1"]) == 0
    assert "ignoring ROS arguments" in capsys.readouterr().err


def test_demo_through_the_can_chain(tmp_path, capsys):
    rc = demo.main(["--no-fitness", "--can", "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    assert "[U SMA] reached the end" in capsys.readouterr().out


def test_can_needs_the_nodes_backend(tmp_path):
    with pytest.raises(SystemExit):
        demo.main(["--no-fitness", "--can", "--backend", "core", "--out", str(tmp_path)])


def test_the_papers_table_beside_and_the_fitness_figure(tmp_path, capsys):
    """Table 4's rows after the whole-run table; Fig. 6 from a (tiny) PSO and SPSO tuning."""
    rc = demo.main(["--backend", "core", "--paths", "u", "--gains", "sma", "--out", str(tmp_path),
                    "--fitness-budget", "3", "2", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    whole = out[out.index("whole run"):out.index("after first convergence")]
    assert "| paper SPSMA (Table 4) | 4.02 | 1.08 |" in whole
    assert "[U fitness] PSO " in out and "SPSO " in out
    assert (tmp_path / "u_fitness.png").stat().st_size > 10_000


def test_fitness_budget_must_be_positive(tmp_path):
    with pytest.raises(SystemExit):
        demo.main(["--backend", "core", "--fitness-budget", "0", "2", "2", "--out", str(tmp_path)])


def test_two_sim_tuned_sets_are_said_to_be_one_tuning_or_two(tmp_path):
    from crawler_sm_adrc.core.resources import config_path

    v = {k: config_path("gains", f"v_{k.split()[0].lower()}_sim.yaml")
         for k in ("PSMA (sim-tuned)", "SPSMA (sim-tuned)")}
    lines = demo.same_tuning_lines(v, {})
    assert len(lines) == 1 and "two tunings with different gains" in lines[0]
    assert "differ by 0.017 %" in lines[0]          # 3.29647 and 3.29703 in the files' headers
    twin = tmp_path / "v_twin_sim.yaml"
    twin.write_text(v["PSMA (sim-tuned)"].read_text())
    same = demo.same_tuning_lines({"PSMA (sim-tuned)": v["PSMA (sim-tuned)"], "TWIN (sim-tuned)": twin}, {})
    assert "identical gains" in same[0] and "the same point" in same[0]


def test_why_not_finished_reads_the_commands():
    import numpy as np

    from crawler_sm_adrc.trials import commands

    t = np.arange(0.0, 10.0, 0.01)
    chatter = commands.command_stats(t, 24 * np.sign(np.sin(300 * t)), -24 * np.sign(np.sin(300 * t)), 24.0)
    assert "chatter" in demo.why_not_finished(chatter)
    stuck = commands.command_stats(t, np.full_like(t, 24.0), np.full_like(t, 24.0), 24.0)
    assert "sat at the limit" in demo.why_not_finished(stuck)
    calm = commands.command_stats(t, np.sin(t), np.cos(t), 24.0)
    assert demo.why_not_finished(calm).startswith("not chatter nor the limit")


def test_help_lists_the_field_loop(capsys):
    with pytest.raises(SystemExit):
        demo.main(["--help"])
    assert "--field-loop" in capsys.readouterr().out


def test_the_field_loop_runs_its_nodes_at_warn(tmp_path):
    """A node's INFO lines do not reach the console under --field-loop (WARN does; --verbose
    keeps INFO): the field loop's own nodes log through the same process-wide level."""
    import os
    import subprocess
    import sys

    code = ("import rclpy, sys\n"
            "from crawler_sm_adrc.tools import demo, field_loop\n"
            "def fake(argv):\n"
            "    rclpy.init(); n = rclpy.create_node('probe_node')\n"
            "    n.get_logger().info('INFO-LINE'); n.get_logger().warning('WARN-LINE')\n"
            "    n.destroy_node(); rclpy.shutdown(); return 0\n"
            "field_loop.main = fake\n"
            "sys.exit(demo.main(sys.argv[1:]))\n")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for extra, info in (([], False), (["--verbose"], True)):
        r = subprocess.run([sys.executable, "-c", code, "--field-loop", *extra], capture_output=True,
                           text=True, timeout=120, env=env, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        text = r.stdout + r.stderr
        assert "WARN-LINE" in text and ("INFO-LINE" in text) == info, text
