"""Paths: resampling, tangent and curvature, U/V generators, files, windowed nearest point."""

import math
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.paths import (
    Path,
    load_waypoints,
    locate,
    project,
    save_waypoints,
    u_path,
    u_waypoints,
    v_path,
    v_waypoints,
    window_size,
)

CONFIG = FsPath(__file__).resolve().parents[2] / "config" / "paths"


def circle(radius, sweep, step_deg=1.0, ccw=True):
    phi = np.radians(np.arange(0.0, math.degrees(sweep) + 1e-9, step_deg))
    pts = np.stack([radius * np.sin(phi), radius * (1.0 - np.cos(phi))], axis=1)
    return pts if ccw else pts * [1.0, -1.0]


# --- construction and geometry -----------------------------------------------------------------

def test_polyline_arc_length_uniform_spacing_and_points_on_the_polyline():
    p = Path([(0, 0), (3, 4), (3, 10)], spacing=0.02)
    assert p.length == pytest.approx(11.0, abs=1e-12)
    assert np.allclose(np.diff(p.s), p.spacing, atol=1e-12) and p.spacing <= 0.02
    first = p.s <= 5.0  # on the segment (0,0)-(3,4): y = 4x/3; then x = 3
    assert np.allclose(p.y[first], p.x[first] * 4 / 3, atol=1e-12)
    assert np.allclose(p.x[~first], 3.0, atol=1e-12)
    assert np.allclose(p.alpha[5:240], math.atan2(4, 3)) and np.allclose(p.alpha[260:-5], math.pi / 2)
    assert p.point_at(5.0) == pytest.approx((3.0, 4.0))


def test_circle_arc_length_and_curvature_both_directions():
    radius, sweep = 2.0, 1.5 * math.pi
    for ccw, sign in ((True, 1.0), (False, -1.0)):
        p = Path(circle(radius, sweep, ccw=ccw))
        n = round(math.degrees(sweep))  # chords of the 1-degree polygon
        assert p.length == pytest.approx(n * 2 * radius * math.sin(math.radians(0.5)), rel=1e-12)
        assert p.length == pytest.approx(radius * sweep, rel=1e-4)
        inner = (p.s > 0.3) & (p.s < p.length - 0.3)
        assert np.allclose(p.kappa[inner], sign / radius, rtol=0.02)
        assert p.alpha[-1] - p.alpha[0] == pytest.approx(sign * sweep, abs=0.02)


def test_tangent_is_unwrapped_over_several_turns():
    phi = np.radians(np.arange(0.0, 3 * 360.0 + 1e-9, 2.0))
    p = Path(np.stack([np.cos(phi), np.sin(phi)], axis=1) * [1.0, 1.0] + np.outer(phi, [0.0, 0.05]))
    assert np.max(np.abs(np.diff(p.alpha))) < 0.05  # no 2 pi jumps between neighbours
    assert p.alpha[-1] - p.alpha[0] == pytest.approx(6 * math.pi, abs=0.1)


def test_u_path_geometry():
    p = u_path(leg=5.0, radius=1.0)
    assert p.length == pytest.approx(10.0 + math.pi, abs=1e-4)
    assert (p.x[-1], p.y[-1]) == pytest.approx((0.0, 2.0))
    legs = (p.s < 4.75) | (p.s > 5.25 + math.pi)  # the curvature step is smoothed over +-0.17 m
    turn = (p.s > 5.25) & (p.s < 4.75 + math.pi)
    assert np.allclose(p.kappa[legs], 0.0, atol=1e-6) and np.allclose(p.kappa[turn], 1.0, rtol=1e-3)
    assert p.alpha[-1] == pytest.approx(math.pi, abs=1e-6)
    right = u_path(left=False)
    assert right.y[-1] == pytest.approx(-2.0) and np.min(right.kappa) == pytest.approx(-1.0, rel=1e-3)


def test_v_path_geometry_and_abrupt_curvature():
    p = v_path(leg=5.0, included_angle=math.radians(60), fillet=0.3)
    turn = math.radians(120)
    cut = 0.3 * math.tan(turn / 2)
    assert p.length == pytest.approx(2 * (5.0 - cut) + 0.3 * turn, abs=1e-4)
    assert (p.x[-1], p.y[-1]) == pytest.approx((5 + 5 * math.cos(turn), 5 * math.sin(turn)))
    assert np.trapezoid(p.kappa, p.s) == pytest.approx(turn, abs=1e-3)  # total turn preserved
    assert p.kappa.max() == pytest.approx(1 / 0.3, rel=0.01)
    sharp = v_path(fillet=0.0)  # a raw corner: the curvature spike is spread over `smooth`
    assert np.trapezoid(sharp.kappa, sharp.s) == pytest.approx(turn, abs=1e-3)
    assert 0.5 < sharp.kappa.max() / (turn / sharp.params.smooth) < 0.8  # a bump, not a spike


def test_generators_refuse_bad_geometry():
    with pytest.raises(ValueError, match="radius"):
        u_waypoints(radius=0.0)
    with pytest.raises(ValueError, match="included_angle"):
        v_waypoints(included_angle=math.pi)
    with pytest.raises(ValueError, match="fillet"):
        v_waypoints(leg=0.5, fillet=1.0)


def test_duplicates_are_removed():
    p = Path([(0, 0), (0, 0), (1, 0), (1, 0), (1, 0), (2, 0)])
    assert p.waypoints.tolist() == [[0, 0], [1, 0], [2, 0]]
    assert p.length == pytest.approx(2.0)


@pytest.mark.parametrize("waypoints, message", [
    ([], "empty"),
    (np.zeros((0, 2)), "empty"),
    ([(1.0, 2.0)], "at least two distinct points, got 1"),
    ([(1.0, 2.0)] * 5, "all 5 waypoints are the same point"),
    ([(0, 0), (1, math.nan), (2, 0)], "waypoint 1 is not finite"),
    ([(0, 0), (math.inf, 0)], "waypoint 1 is not finite"),
    ([(0, 0, 0), (1, 0, 0)], "shape"),
    ([(0, 0), (1,)], "array of numbers"),
    ([("a", "b"), (1, 2)], "array of numbers"),
])
def test_bad_paths_raise_a_clear_error(waypoints, message):
    with pytest.raises(ValueError, match=message):
        Path(waypoints)


@pytest.mark.parametrize("waypoints", [[(-1e308, 0.0), (1e308, 0.0)],    # length overflows to inf
                                       [(0.0, 0.0), (1e5, 0.0)],          # 10^7 samples at 1 cm
                                       [(0.0, 0.0), (0.0, 1e12)]])        # 10^14 samples
def test_a_path_too_long_to_resample_is_a_value_error(waypoints):
    # not an OverflowError, nor seconds and gigabytes of resampling (100 km at 1 cm: 1.7 GB)
    with pytest.raises(ValueError, match="samples|length"):
        Path(waypoints)


def test_a_long_path_at_a_coarser_spacing_is_fine():
    assert Path([(0.0, 0.0), (1e5, 0.0)], spacing=1.0).length == pytest.approx(1e5)


def test_bad_resampling_parameters_are_refused():
    with pytest.raises(ParameterError, match="spacing"):
        Path([(0, 0), (1, 0)], spacing=0.0)
    with pytest.raises(ParameterError, match="smooth"):
        Path([(0, 0), (1, 0)], smooth=-1.0)


def test_a_path_shorter_than_the_spacing_still_has_three_samples():
    p = Path([(0, 0), (0.001, 0)])
    assert len(p) == 3 and p.length == pytest.approx(0.001)
    assert project(p, 0.01, 0.02, 0.0, 0.5, 1.0).s == pytest.approx(0.001)


def test_point_at_float_and_array_agree_and_clip():
    p = u_path()
    s = np.array([-1.0, 0.0, 2.345, 5.0 + math.pi / 2, p.length, p.length + 3.0])
    xs, ys = p.point_at(s)
    for k, sk in enumerate(s):
        assert p.point_at(float(sk)) == pytest.approx((xs[k], ys[k]), abs=1e-12)
    assert (xs[0], ys[0]) == pytest.approx((0.0, 0.0)) and (xs[-1], ys[-1]) == pytest.approx((0.0, 2.0))
    assert p.point_at(5.0 + math.pi / 2) == pytest.approx((6.0, 1.0), abs=1e-4)
    assert p.state_at(2.0)[2:] == pytest.approx((0.0, 0.0), abs=1e-9)


# --- nearest point -----------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(a=st.floats(-math.pi, math.pi), along=st.floats(0.3, 7.7), off=st.floats(-1.5, 1.5))
def test_projection_on_a_straight_line_is_the_signed_distance(a, along, off):
    c, s_ = math.cos(a), math.sin(a)
    p = Path([(1.0, -2.0), (1.0 + 8 * c, -2.0 + 8 * s_)])
    x, y = 1.0 + along * c - off * s_, -2.0 + along * s_ + off * c
    P = project(p, x, y, along, 0.5, 1.0)
    assert P.s == pytest.approx(along, abs=1e-9)
    assert P.y_e == pytest.approx(off, abs=1e-9)  # > 0 left of the direction of travel
    assert (P.x_p, P.y_p) == pytest.approx((1.0 + along * c, -2.0 + along * s_), abs=1e-9)
    assert math.remainder(P.alpha - a, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert P.kappa == pytest.approx(0.0, abs=1e-9)


def test_projection_on_a_circle_gives_the_radial_offset():
    radius = 3.0  # fine waypoints: outside a polygon's vertex the nearest point sticks to it
    p = Path(circle(radius, math.pi, step_deg=0.25))
    for phi in np.linspace(0.3, math.pi - 0.3, 7):
        for off in (-0.8, -0.1, 0.0, 0.4):  # off > 0: towards the centre = left of a CCW arc
            r = radius - off
            P = project(p, r * math.sin(phi), radius - r * math.cos(phi), radius * phi, 0.5, 1.0)
            assert P.s == pytest.approx(radius * phi, abs=2e-3)
            assert P.y_e == pytest.approx(off, abs=1e-3)
            assert P.kappa == pytest.approx(1 / radius, rel=0.02)


def test_search_stays_on_the_current_leg_of_a_u():
    """Robot 1.05 m off leg 1 (0.95 m from leg 2): the window keeps it on leg 1, and back."""
    p = u_path(leg=5.0, radius=1.0)  # legs at y = 0 and y = 2
    assert locate(p, 2.0, 1.05) > 8.0  # the global nearest point is on leg 2: the trap is real
    s = 0.0
    for x in np.arange(0.0, 4.8, 0.01):
        P = project(p, x, 1.05, s, 0.5, 1.0)
        s = P.s
        assert P.y_p == pytest.approx(0.0, abs=1e-9) and P.s == pytest.approx(x, abs=1e-9)
        assert P.y_e == pytest.approx(1.05, abs=1e-9)
    s = p.length - 4.8  # leg 2, driven in -x, with the robot nearer to leg 1
    for x in np.arange(4.8, 0.0, -0.01):
        P = project(p, x, 0.95, s, 0.5, 1.0)
        s = P.s
        assert P.y_p == pytest.approx(2.0, abs=1e-9) and P.s == pytest.approx(p.length - x, abs=1e-9)
        assert P.y_e == pytest.approx(1.05, abs=1e-9)  # leg 2 runs in -x: y < 2 is its left


def test_search_follows_progress_through_the_tip_of_a_v():
    p = v_path()
    s_prev = 0.0
    for s_true in np.arange(0.0, p.length, 0.02):  # 0.3 m to the outside of the path
        x, y, a, _ = p.state_at(float(s_true))
        P = project(p, x + 0.3 * math.sin(a), y - 0.3 * math.cos(a), s_prev, 0.5, 1.0)
        assert P.s >= s_prev - 1e-9  # progress never runs back or leaps to the other leg
        assert P.s - s_prev < 0.8
        s_prev = P.s
    assert s_prev > p.length - 0.03


def test_window_limits_the_search_and_the_ends_clip():
    p = Path([(0, 0), (10, 0)])
    assert project(p, 7.0, 0.5, 2.0, 0.5, 1.0).s == pytest.approx(3.0, abs=0.011)  # window edge
    P = project(p, -3.0, 1.0, 0.0, 0.5, 1.0)
    assert (P.s, P.index, P.y_e) == (0.0, 0, pytest.approx(1.0))
    P = project(p, 12.0, -1.0, 10.0, 0.5, 1.0)
    assert (P.s, P.index, P.y_e) == (pytest.approx(10.0), len(p) - 1, pytest.approx(-1.0))
    with pytest.raises(ValueError, match="back"):
        project(p, 0.0, 0.0, 0.0, -0.1, 1.0)
    with pytest.raises(ValueError, match="ahead"):
        project(p, 0.0, 0.0, 0.0, 0.5, 0.0)
    with pytest.raises(ValueError, match="finite"):
        project(p, math.nan, 0.0, 0.0, 0.5, 1.0)
    with pytest.raises(ValueError, match="finite"):
        project(p, np.zeros(3), np.zeros(3), np.array([0.0, math.inf, 1.0]), 0.5, 1.0)


def test_batched_projection_equals_scalar():
    rng = np.random.default_rng(7)
    p = v_path()
    n = 64
    s_hint = rng.uniform(-0.2, p.length + 0.2, n)
    hx, hy = p.point_at(s_hint)
    x, y = hx + rng.normal(0, 0.5, n), hy + rng.normal(0, 0.5, n)
    B = project(p, x, y, s_hint, 0.5, 1.0)
    for k in range(n):
        S = project(p, float(x[k]), float(y[k]), float(s_hint[k]), 0.5, 1.0)
        assert S.index == B.index[k]
        assert np.allclose(S[:2] + S[2:], [B[f][k] for f in range(len(B))], atol=1e-9, rtol=0)


def _exhaustive_nearest(p, x, y, s_hint, back, w):
    w = min(w, len(p))
    first = min(max(math.floor((s_hint - back) / p.spacing), 0), len(p) - w)
    return first + int(np.hypot(p.x[first:first + w] - x, p.y[first:first + w] - y).argmin())


@settings(max_examples=300, deadline=None)
@given(s=st.floats(-0.3, 13.5), off=st.floats(-0.6, 0.6), lead=st.floats(-0.4, 0.9),
       ahead=st.sampled_from([0.15, 0.3, 1.0, 2.5]))
def test_two_pass_search_finds_the_nearest_sample_of_the_window(s, off, lead, ahead):
    """Closer to the path than its radius of curvature (U: 1 m), the coarse-then-fine search
    picks the sample the exhaustive search picks, for one robot and for a swarm."""
    p = u_path()
    hx, hy = p.point_at(min(max(s, 0.0), p.length))
    a = float(np.interp(min(max(s, 0.0), p.length), p.s, p.alpha))
    x, y = float(hx) - math.sin(a) * off, float(hy) + math.cos(a) * off
    want = _exhaustive_nearest(p, x, y, s - lead, 0.5, window_size(p, 0.5, ahead))
    got = project(p, x, y, s - lead, 0.5, ahead).index
    batch = project(p, np.array([x, x]), np.array([y, y]), np.array([s - lead, 0.0]), 0.5, ahead)
    assert got == batch.index[0]
    # equal, or an equally near sample (a tie up to rounding)
    d = [math.hypot(p.x[i] - x, p.y[i] - y) for i in (got, want)]
    assert got == want or d[0] <= d[1] + 1e-12


@settings(max_examples=300, deadline=None)
@given(x=st.floats(-2.0, 8.0), y=st.floats(-1.0, 3.0), start=st.integers(0, 1100),
       w=st.integers(1, 160), stride=st.sampled_from([1, 2, 8]), grid=st.booleans())
def test_one_robots_search_picks_the_first_smallest_squared_distance_as_argmin(x, y, start, w,
                                                                             stride, grid):
    """The one-robot search (sample by sample, passing over a sample whose dx*dx is not below
    the best) picks numpy's argmin of dx*dx + dy*dy on the same samples, ties included (on a
    grid robot, many samples are equally near)."""
    from crawler_sm_adrc.core.paths import _nearest_in_slice
    p = u_path() if not grid else Path([(0.0, 0.0), (12.0, 0.0)], spacing=0.25)
    if grid:                      # on the line, halfway between samples: two equal distances
        x, y = (round(x * 4.0) + 0.5) / 4.0, 0.0
    start = start % len(p) if not grid else max(0, min(start % 48, int(x * 4.0)))  # tie in window
    w = min(w, len(p) - start)
    px, py, _ = p.float_tables
    dx, dy = p.x[start:start + w:stride] - x, p.y[start:start + w:stride] - y
    assert _nearest_in_slice(px, py, start, w, stride, x, y) == int((dx * dx + dy * dy).argmin())


def test_a_long_paths_chord_table_read_row_by_row_gives_the_same_projection(monkeypatch):
    """One robot reads its path as Python floats (Path.float_tables): a listed chord table, or a
    long path's array read row by row; the same values and types, and the swarm's samples."""
    from crawler_sm_adrc.core import paths
    listed = v_path()
    assert isinstance(listed.float_tables[2], list)        # made at the first use
    monkeypatch.setattr(paths, "_LISTED_ROWS", 10)
    unlisted = v_path()
    assert isinstance(unlisted.float_tables[2], paths._RowsAsFloats)
    assert len(unlisted.float_tables[2]) == len(listed.float_tables[2]) == len(listed) - 1
    rng = np.random.default_rng(3)
    s_hint = rng.uniform(0.0, listed.length, 40)
    hx, hy = listed.point_at(s_hint)
    x, y = hx + rng.normal(0, 0.3, 40), hy + rng.normal(0, 0.3, 40)
    batch = project(listed, x, y, s_hint, 0.5, 1.0)
    for k in range(40):
        a = project(listed, float(x[k]), float(y[k]), float(s_hint[k]), 0.5, 1.0)
        b = project(unlisted, float(x[k]), float(y[k]), float(s_hint[k]), 0.5, 1.0)
        assert repr(a) == repr(b) and all(type(v) is float for v in a[2:])
        assert a.index == batch.index[k]


def test_window_cost_does_not_depend_on_path_length():
    short, long_ = Path([(0, 0), (10, 0)]), Path([(0, 0), (10000, 0)])
    assert window_size(short, 0.5, 1.0) == window_size(long_, 0.5, 1.0) == 151
    P = project(long_, 5000.004, 0.3, 4999.9, 0.5, 1.0)
    assert P.s == pytest.approx(5000.004, abs=1e-6) and P.y_e == pytest.approx(0.3)


# --- files -------------------------------------------------------------------------------------

def test_csv_and_yaml_round_trip(tmp_path):
    pts = v_waypoints()
    for name in ("p.csv", "p.yaml", "p.yml"):
        save_waypoints(tmp_path / name, pts, comment="a comment\nover two lines")
        assert np.allclose(load_waypoints(tmp_path / name), pts, atol=1e-6)
    save_waypoints(tmp_path / "q.csv", u_path())  # a Path saves its waypoints
    assert np.allclose(load_waypoints(tmp_path / "q.csv"), u_waypoints(), atol=1e-6)


def test_csv_header_optional_and_columns_by_name(tmp_path):
    (tmp_path / "a.csv").write_text("0,0\n1.5,2\n3,4\n")
    (tmp_path / "b.csv").write_text("t,Y,X,z\n0,0,0,9\n1,2,1.5,9\n\n2,4,3,9\n")
    for f in ("a.csv", "b.csv"):
        assert load_waypoints(tmp_path / f).tolist() == [[0, 0], [1.5, 2], [3, 4]]


def test_yaml_forms(tmp_path):
    (tmp_path / "a.yaml").write_text("- [0, 0]\n- [1.5, 2]\n")
    (tmp_path / "b.yaml").write_text("- {x: 0, y: 0}\n- {x: 1.5, y: 2.0}\n")
    (tmp_path / "c.yaml").write_text("frame_id: odom\nwaypoints:\n  - [0, 0]\n  - {x: 1.5, y: 2}\n")
    for f in ("a.yaml", "b.yaml", "c.yaml"):
        assert load_waypoints(tmp_path / f).tolist() == [[0, 0], [1.5, 2]]


@pytest.mark.parametrize("name, text, message", [
    ("a.csv", "x,y\n0,0\n1,oops\n", "line 3"),
    ("b.csv", "a,b\n0,0\n", "no 'x' and 'y'"),
    ("c.csv", "x,y\n0\n", "line 2"),
    ("d.csv", "# only a comment\n", "no waypoints"),
    ("e.yaml", "x: 1\n", "expected a list"),
    ("f.yaml", "- [0, 0]\n- [1, 2, 3]\n", "waypoint 1"),
    ("g.yaml", "- [0, 0]\n- [1, true]\n", "waypoint 1"),
    ("h.yaml", "- [0, 0\n", "not valid YAML"),
    ("i.txt", "0,0\n", "unknown format"),
])
def test_bad_files_name_the_problem(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(ValueError, match=message):
        load_waypoints(tmp_path / name)


def test_missing_file_and_bad_save(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        load_waypoints(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="unknown format"):
        save_waypoints(tmp_path / "p.json", [(0, 0), (1, 0)])
    with pytest.raises(ValueError, match="not finite"):
        save_waypoints(tmp_path / "p.csv", [(0, 0), (math.nan, 0)])


def test_shipped_path_files_are_the_default_generators():
    assert np.allclose(load_waypoints(CONFIG / "u_path.csv"), u_waypoints(), atol=1e-6)
    assert np.allclose(load_waypoints(CONFIG / "v_path.yaml"), v_waypoints(), atol=1e-6)
