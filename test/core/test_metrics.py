"""Tracking metrics (Tables 4/6), ITAE, improvement (eq. 47), offline errors, table and CSV."""

import csv
import io
import math

import numpy as np
import pytest

from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.core.metrics import (
    STAT_KEYS,
    TABLE_COLUMNS,
    errors_along_path,
    format_table,
    improvement,
    itae,
    metrics_to_csv,
    path_errors,
    tracking_metrics,
)
from crawler_sm_adrc.core.paths import u_path

T = [0.0, 1.0, 2.0, 3.0]
LAT = [0.10, -0.03, 0.04, -0.01]
LON = [0.0, 0.04, -0.03, 0.0]
HDG = [0.5, -0.2, 0.1, 0.0]


def test_hand_computed_statistics():
    m = tracking_metrics(T, LAT, LON, HDG, converge_threshold=0.05)
    w = m["whole"]
    pos = [0.10, 0.05, 0.05, 0.01]  # hypot: 3-4-5 triangles
    assert w["max_lateral"] == pytest.approx(0.10) and w["mean_lateral"] == pytest.approx(0.045)
    assert w["max_longitudinal"] == pytest.approx(0.04) and w["mean_longitudinal"] == pytest.approx(0.0175)
    assert w["max_position"] == pytest.approx(0.10) and w["mean_position"] == pytest.approx(0.0525)
    assert w["max_yaw"] == pytest.approx(0.5)
    assert w["std_position"] == pytest.approx(math.sqrt(np.mean((np.array(pos) - 0.0525) ** 2)))
    # trapezoid of t * pos: 0.5*(0 + 0.05) + 0.5*(0.05 + 0.10) + 0.5*(0.10 + 0.03)
    assert w["itae"] == pytest.approx(0.165)
    assert w["duration"] == 3.0 and w["samples"] == 4 and set(STAT_KEYS) <= set(w)
    # converged from the first |lateral| < 5 cm: t = 1 (samples 1..3), time measured from there
    c = m["converged"]
    assert m["converge_time"] == 1.0 and c["samples"] == 3
    assert c["max_lateral"] == pytest.approx(0.04) and c["max_position"] == pytest.approx(0.05)
    assert c["mean_position"] == pytest.approx((0.05 + 0.05 + 0.01) / 3)
    assert c["itae"] == pytest.approx(0.5 * (0 + 0.05) + 0.5 * (0.05 + 0.02))
    assert m["dropped"] == 0


def test_never_converged_is_said_not_nan():
    m = tracking_metrics(T, [0.3, 0.2, -0.4, 0.1], LON, HDG, converge_threshold=0.05)
    assert m["converged"] is None and m["converge_time"] is None
    assert all(math.isfinite(v) for v in m["whole"].values())
    table = format_table({"SMA": m}, section="converged")
    assert "| SMA | not converged |" in table


def test_non_finite_samples_are_dropped_and_counted():
    m = tracking_metrics([0, 1, 2, 3], [0.01, math.nan, 0.02, 0.03], [0, 0, math.inf, 0], [0, 0, 0, 0])
    assert m["dropped"] == 2 and m["whole"]["samples"] == 2
    assert m["whole"]["max_lateral"] == pytest.approx(0.03)
    with pytest.raises(ValueError, match="none of the 2 samples"):
        tracking_metrics([0, 1], [math.nan] * 2, [0, 0], [0, 0])


def test_itae_of_a_ramp():
    h, t_end = 0.01, 2.0
    t = np.arange(0.0, t_end + h / 2, h)
    # e = t: integral t^2 = T^3/3; the trapezoid rule adds T h^2 / 6 exactly for a parabola
    assert itae(t, t) == pytest.approx(t_end ** 3 / 3 + t_end * h ** 2 / 6, rel=1e-12)
    assert itae(t, -t) == itae(t, t)  # |e|
    assert itae(t + 1.7e9, t) == pytest.approx(itae(t, t), rel=1e-6)  # bag stamps: from t0
    assert itae([0.0], [5.0]) == 0.0
    with pytest.raises(ValueError, match="non-decreasing"):
        itae([0, 2, 1], [1, 1, 1])


def test_improvement_eq47():
    assert improvement(10.0, 4.0) == pytest.approx(60.0)
    assert improvement(4.0, 10.0) == pytest.approx(-150.0)
    assert improvement(10.25, 8.28) == pytest.approx(19.22, abs=0.005)  # paper: U max position
    with pytest.raises(ValueError, match="baseline n1 is 0"):
        improvement(0.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        improvement(math.nan, 1.0)


def test_bad_series_are_refused():
    with pytest.raises(ValueError, match="'lateral' has 3 samples"):
        tracking_metrics(T, LAT[:3], LON, HDG)
    with pytest.raises(ValueError, match="non-decreasing"):
        tracking_metrics([0, 2, 1, 3], LAT, LON, HDG)
    with pytest.raises(ValueError, match="no samples"):
        tracking_metrics([], [], [], [])
    with pytest.raises(ValueError, match="converge_threshold"):
        tracking_metrics(T, LAT, LON, HDG, converge_threshold=0.0)


def test_offline_errors_equal_the_guidance_online():
    path = u_path()
    params = GuidanceParams()
    g = Guidance(path, params)
    dt = 0.02
    x, y, th, v = 0.0, 0.2, 0.0, 0.0
    rec = []
    for k in range(900):
        o = g.step(x, y, th, v, dt)
        rec.append((k * dt, x, y, th, o.lateral, o.longitudinal, o.heading, o.progress))
        v, th = o.v_d, th + o.omega_d * dt
        x, y = x + v * math.cos(th) * dt, y + v * math.sin(th) * dt
    t, xs, ys, ths, lat, lon, hdg, prog = np.array(rec).T
    out = errors_along_path(path, t + 1000.0, xs, ys, ths, params.v0)  # any time origin
    for a, b in zip(out, (lat, lon, hdg, prog)):
        assert np.allclose(a, b, atol=1e-9, rtol=0)
    slow = errors_along_path(path, t, xs, ys, ths, v0=0.25)  # a slower reference lags less
    assert slow[1][-1] == pytest.approx(lon[-1] - 0.25 * t[-1], abs=1e-9)


def test_format_table_in_the_papers_order_and_units():
    m = tracking_metrics(T, LAT, LON, HDG)
    table = format_table([("SPSMA", m), ("PSMA", m["whole"])])
    lines = table.strip().splitlines()
    assert lines[0] == "| Controller | " + " | ".join(h for _, h, _ in TABLE_COLUMNS) + " |"
    assert [h for _, h, _ in TABLE_COLUMNS][:2] == ["Max lateral (cm)", "Avg lateral (cm)"]
    assert lines[2] == "| SPSMA | 10.00 | 4.50 | 4.00 | 1.75 | 10.00 | 5.25 | 0.50 | 3.19 |"
    assert lines[3].replace("PSMA", "SPSMA") == lines[2]
    with pytest.raises(ValueError, match="section"):
        format_table({"a": m}, section="best")


def test_metrics_csv_round_trip(tmp_path):
    runs = {"SMA": tracking_metrics(T, [0.3, 0.2, 0.4, 0.1], LON, HDG), "SPSMA": tracking_metrics(T, LAT, LON, HDG)}
    text = metrics_to_csv(runs, tmp_path / "m.csv")
    assert (tmp_path / "m.csv").read_text() == text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [(r["run"], r["section"]) for r in rows] == [("SMA", "whole"), ("SMA", "converged"),
                                                         ("SPSMA", "whole"), ("SPSMA", "converged")]
    assert rows[1]["max_lateral_m"] == "" and rows[1]["converge_time_s"] == ""
    assert rows[1]["status"] == "not converged" and rows[2]["status"] == "ok"
    assert float(rows[3]["mean_position_m"]) == pytest.approx(runs["SPSMA"]["converged"]["mean_position"], rel=1e-6)
    assert float(rows[2]["converge_time_s"]) == 1.0
    assert {"max_yaw_rad", "itae_m_s2", "itae_heading_rad_s2", "duration_s", "samples"} <= set(rows[0])
    with pytest.raises(ValueError, match="not a tracking_metrics"):
        metrics_to_csv({"x": runs["SMA"]["whole"]})


def test_csv_floats_rounded_and_marked_runs_without_numbers():
    m = tracking_metrics([0.0, 0.1, 0.3], [0.1 + 0.2, 0.1, 0.0], [0, 0, 0], [0, 0, 0])
    text = metrics_to_csv([("A", m), ("B", "did not finish"), ("C", m)], status={"C": "start not in the bag"})
    assert "0.30000000000000004" not in text and ",0.3," in text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [(r["run"], r["status"]) for r in rows] == [
        ("A", "ok"), ("A", "ok"), ("B", "did not finish"), ("B", "did not finish"),
        ("C", "start not in the bag"), ("C", "ok")]
    assert rows[2]["max_lateral_m"] == "" and rows[4]["max_lateral_m"] == "" and rows[5]["max_lateral_m"]
    table = format_table([("A", m), ("B", "did not finish")])
    assert "| B | did not finish |" in table and "| A | 30.00 |" in table


def test_metrics_end_at_the_goal():
    t = np.arange(6.0)
    lat = np.array([0.1, 0.05, 0.02, 0.01, 0.01, 0.01])    # parked at the goal from t = 3
    m = tracking_metrics(t, lat, np.zeros(6), np.zeros(6), goal=3)
    assert m["whole"]["duration"] == 3.0 and m["whole"]["samples"] == 4
    assert m["goal_time"] == 3.0 and m["after_goal"] == 2.0
    full = tracking_metrics(t, lat, np.zeros(6), np.zeros(6))
    assert full["goal_time"] is None and full["whole"]["itae"] > m["whole"]["itae"]
    with pytest.raises(ValueError, match="goal index"):
        tracking_metrics(t, lat, np.zeros(6), np.zeros(6), goal=6)


def test_path_errors_goal_is_the_guidance_latch():
    """The goal sample is where guidance's own done latch (goal_tolerance) sets, not a copy."""
    path = u_path()
    params = GuidanceParams(goal_tolerance=0.2)
    g = Guidance(path, params)
    s = np.linspace(0.0, path.length, 400)
    x, y = np.interp(s, path.s, path.x), np.interp(s, path.s, path.y)
    th = np.interp(s, path.s, path.alpha)
    t = s / params.v0
    e = path_errors(path, t, x, y, th, params=params)
    online = [bool(g.step(a, b, c, 0.0, dt).done) for a, b, c, dt in zip(x, y, th, np.diff(t, prepend=0.0))]
    assert e.done.tolist() == online
    assert e.goal == online.index(True) and e.progress[e.goal] >= path.length - 0.2
    assert e.progress[e.goal - 1] < path.length - 0.2
    mid = path_errors(path, t[200:], x[200:], y[200:], th[200:], params=params, s_hint=float(s[200]))
    assert np.nanmax(np.abs(mid.lateral)) < 0.01       # searched from where the robot is
