"""The figures' layout rules: one tracks panel per run, a did-not-finish run cut from the time
axis, the turn found for the zoom inset, disturbances as the deviation from the run's mean."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from crawler_sm_adrc.core.paths import u_path, v_path
from crawler_sm_adrc.trials import plots


def _size(file):
    data = open(file, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def _run(t_end, n=200):
    t = np.linspace(0.0, t_end, n)
    return dict(t=t, v_left=np.sin(t), v_right=np.cos(t), u_left=t, u_right=-t, lateral=0.01 * t,
                longitudinal=0.0 * t, heading=0.0 * t, z3_v=5.0 + np.sin(t), z3_w=np.cos(t))


def test_tracks_has_one_row_of_panels_per_run(tmp_path):
    one = _size(plots.tracks({"A": _run(20)}, tmp_path / "1.png"))
    three = _size(plots.tracks({k: _run(20) for k in "ABC"}, tmp_path / "3.png"))
    assert three[0] == one[0] and three[1] > 2 * one[1]


def test_a_run_that_did_not_finish_does_not_stretch_the_time_axis():
    runs = {"A": _run(20.0), "B": _run(120.0)}
    assert plots._time_limit(runs, {"A": True, "B": False}) == pytest.approx(20.0)
    assert plots._time_limit(runs, {"A": True, "B": True}) is None      # all finished: as drawn
    assert plots._time_limit(runs, None) is None
    assert plots._label("B", {"B": False}) == "B (did not finish)"


def test_turn_zoom_is_the_vs_apex_and_the_us_turn_exit():
    v = v_path()
    x, y, half = plots.turn_point(v.x, v.y)
    i = int(np.argmax(np.abs(v.kappa)))
    assert np.hypot(x - v.x[i], y - v.y[i]) < 0.3 and half < 1.0
    u = u_path()                                   # legs along y = 0 and y = 2, turn at x = 5..6
    x, y, half = plots.turn_point(u.x, u.y)
    assert (x, y) == pytest.approx((5.0, 2.0), abs=0.1) and half == 0.5


def test_disturbance_figures_show_the_deviation_from_the_mean(tmp_path):
    d = plots.deviation([1.0, 2.0, np.nan, 3.0])
    assert np.nanmean(d) == pytest.approx(0.0) and np.isnan(d[2])
    for f in (plots.disturbance({"A": _run(20)}, tmp_path / "d.png", finished={"A": True}),
              plots.disturbance_map((np.arange(5.0), np.zeros(5)), np.arange(5.0), np.zeros(5),
                                    np.full(5, 7.0), tmp_path / "m.png"),
              plots.trajectories((np.arange(5.0), np.zeros(5)), {"A": (np.arange(5.0), np.zeros(5))},
                                 tmp_path / "t.png", finished={"A": False})):
        assert f.stat().st_size > 10_000
    assert "z3" in plots.Z3_CAPTION and "mean" in plots.Z3_CAPTION


@pytest.mark.parametrize("start,end", [(3.0, 2.26), (40.0, 2.1), (1e4, 1.5)])
def test_the_fitness_figure_keeps_its_labels_inside(start, end):
    """Fig. 6 on a log axis: a narrow range has wide tick labels (2.3×10^0); the y-label stays
    inside the figure."""
    curves = {"PSO": [np.geomspace(start, end, 60) * (1 + 0.01 * k) for k in range(3)],
              "SPSO": [np.geomspace(start, end * 0.99, 60)] * 3}
    assert plots.layout_problems(plots.fitness_figure(curves, "U path: best fitness, median "
                                                      "and range of 3 runs")) == []


def _fit_result(n_held, name):
    from types import SimpleNamespace

    from crawler_sm_adrc.identify.segments import Segment

    rng = np.random.default_rng(1)
    z = lambda: rng.normal(size=600)  # noqa: E731
    segs = [Segment(name, 12.5 + 10 * k, 0.01, z(), z(), 0.4 + 0.01 * z(), 0.1 * z(), z(), z(), z(), z(),
                    held_out=k < n_held) for k in range(n_held + 2)]
    return SimpleNamespace(segments=segs, sim={"v": [s.v + 0.01 * z() for s in segs],
                                               "omega": [s.omega - 0.01 * z() for s in segs]})


@pytest.mark.parametrize("n_held", [1, 4])
def test_the_identification_figures_labels_do_not_overlap(n_held, tmp_path):
    from crawler_sm_adrc.identify import report as identify_report

    result = _fit_result(n_held, "excite_2026-12-23-22-10-33_field_robot_slow_bag")
    assert plots.layout_problems(identify_report.held_out_figure(result)) == []
    assert plots.layout_problems(identify_report.residuals_figure(result)) == []
    files = identify_report.figures(result, tmp_path)
    assert [f.name for f in files] == ["identify_held_out.png", "identify_residuals.png"]


def test_layout_problems_finds_overlaps_and_clipping():
    plt = plots.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(4, 2))
    for ax in axes:
        ax.set_xlabel("a long label that runs into its neighbour's " * 2)
    ax.set_ylabel("y")
    found = plots.layout_problems(fig)
    assert any("overlaps" in p for p in found) and any("outside the figure" in p for p in found)
    plt.close(fig)
