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
    rc = demo.main(["--backend", backend, "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "[U SMA] reached the end" in out
    assert "| Controller | Max lateral (cm) |" in out and "after first convergence" in out
    for name in ("trajectory", "errors", "tracks", "disturbance"):
        png = tmp_path / f"u_{name}.png"
        assert png.stat().st_size > 10_000, png
    assert (tmp_path / "u_metrics.csv").read_text().count("\n") >= 2


def test_unknown_gain_set_is_a_clear_error_listing_the_valid_keys(tmp_path, capsys):
    assert demo.main(["--backend", "core", "--paths", "u", "--gains", "smaa", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown gain set(s) smaa" in err and "choose from" in err
    for key in ("sma", "psma", "spsma"):
        assert key in err.split("choose from")[1]


def test_gains_run_in_the_order_given_the_first_is_the_baseline(tmp_path, capsys):
    assert list(demo.gain_sets("u", ["spsma", "sma"])) == ["SPSMA", "SMA"]
    assert demo.main(["--backend", "core", "--paths", "u", "--gains", "spsma", "sma", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.index("[U SPSMA]") < out.index("[U SMA]")
    assert "Improvement over SPSMA (eq. 47)" in out and "  SMA: max_position" in out


def test_one_gain_set_prints_no_empty_improvement_heading(tmp_path, capsys):
    assert demo.main(["--backend", "core", "--paths", "u", "--gains", "sma", "--out", str(tmp_path)]) == 0
    assert "Improvement over" not in capsys.readouterr().out


def test_a_run_that_did_not_finish_is_a_did_not_finish_row(tmp_path, capsys):
    """The paper's V SPSMA set chatters in this plant and never finishes the V path."""
    assert demo.main(["--backend", "core", "--paths", "v", "--gains", "sma", "spsma", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "[V SPSMA] did NOT reach the end" in out
    assert out.count("| SPSMA | did not finish |") == 2          # both tables
    assert "  SPSMA: did not finish" in out and "-14387" not in out
    assert "SPSMA,did not finish,whole" in (tmp_path / "v_metrics.csv").read_text()


def test_demo_ros_args_are_ignored_with_a_line(tmp_path, capsys):
    assert demo.main(["--backend", "core", "--paths", "u", "--gains", "sma", "--out", str(tmp_path),
                      "--ros-args", "-p", "x:=1"]) == 0
    assert "ignoring ROS arguments" in capsys.readouterr().err


def test_demo_through_the_can_chain(tmp_path, capsys):
    rc = demo.main(["--can", "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    assert "[U SMA] reached the end" in capsys.readouterr().out


def test_can_needs_the_nodes_backend(tmp_path):
    with pytest.raises(SystemExit):
        demo.main(["--can", "--backend", "core", "--out", str(tmp_path)])
