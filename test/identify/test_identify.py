"""Identification on synthetic data with known parameters, its refusals, and the written preset."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from synthbag import write_bag
from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams, load_plant_params
from crawler_sm_adrc.core.sensors import SensorParams
from crawler_sm_adrc.identify import IdentifyError, cut_segments, identify
from crawler_sm_adrc.identify.excitation import Excitation, ExcitationParams
from crawler_sm_adrc.identify.data import control_period, load_series
from crawler_sm_adrc.identify.fit import per_mass
from crawler_sm_adrc.identify.preset import read_uncertainty
from crawler_sm_adrc.identify.segments import Series
from crawler_sm_adrc.identify.synthetic import open_loop_run
from crawler_sm_adrc.tools import identify as cli
from crawler_sm_adrc.tools import tune

DT = 0.01
TRUTH = dataclasses.replace(PlantParams(), m=130.0, J=6.4, drive_left=0.8, tau=0.05, delay_steps=3,
                            skid=0.05, f=0.07, mu=0.8)
SHORT = ExcitationParams(mode="voltage", step_time=1.5, chirp_time=8.0, prbs_time=14.0)


def _series(run, noise=(0.0, 0.0), name="synthetic"):
    rng = np.random.default_rng(7)
    n = len(run["t"])
    return Series(name, DT, run["t"], run["u_left"], run["u_right"],
                  run["v"] + noise[0] * rng.standard_normal(n), run["omega"] + noise[1] * rng.standard_normal(n),
                  run["v_left"], run["v_right"], run["i_left"], run["i_right"])


def _saturated_run():
    """SHORT's sequence into TRUTH, with 1.5 s of 60 V on both tracks (clamped at 48 V)."""
    ex = Excitation(SHORT)
    n = int(ex.duration / DT)
    plant = CrawlerPlant(TRUTH, None, DT)
    out = {k: np.empty(n) for k in ("t", "u_left", "u_right", "v", "omega", "v_left", "v_right",
                                    "i_left", "i_right")}
    for k in range(n):
        t = k * DT
        ul, ur = ex.track_volts(*ex.at(t)[:2])
        if 20.0 <= t < 21.5:
            ul = ur = 60.0
        for key, val in (("t", t), ("u_left", ul), ("u_right", ur), ("v", plant.v), ("omega", plant.omega),
                         ("v_left", plant.v_left), ("v_right", plant.v_right), ("i_left", plant.i_left),
                         ("i_right", plant.i_right)):
            out[key][k] = val
        plant.step(ul, ur)
    return out


def test_recovers_known_parameters_under_noise_delay_and_saturation():
    s = _series(_saturated_run(), noise=(0.005, 0.01))
    segments, notes = cut_segments([s], TRUTH.u_max)
    assert any("saturated command" in n for n in notes)
    r = identify(segments, PlantParams(), notes=notes)
    truth, got = per_mass(TRUTH), per_mass(r.params)
    for side in ("left", "right"):
        for q in ("drive", "damping"):
            key = f"{q}_{side}_per_mass"
            assert got[key] == pytest.approx(truth[key], rel=0.10), key
    assert got["drive_left_per_mass"] / got["drive_right_per_mass"] == pytest.approx(0.8, rel=0.05)
    assert abs(r.params.tau - TRUTH.tau) <= DT
    assert abs(r.params.delay_steps - TRUTH.delay_steps) <= 1
    assert r.params.skid == pytest.approx(TRUTH.skid, abs=0.01)
    assert r.fit_held_out["v"] > 90 and r.fit_held_out["omega"] > 90
    assert "m" in r.kept and r.params.m == PlantParams().m      # mass: the base's, and said why
    assert all(0 <= r.rel_std[n] < 0.3 for n in r.estimated)


def _open_loop_series(truth, seed=3):
    return _series(open_loop_run(truth, SHORT, seed=seed), noise=(0.005, 0.01))


def test_a_slow_motor_board_far_from_the_base_is_recovered():
    """A driver lag 6x the base's (beyond a 4x range around it) behind 5 periods of delay (the
    base: 1): recovered as such, not traded for a period less and drives a third weaker."""
    truth = dataclasses.replace(TRUTH, tau=0.12, delay_steps=5)
    segments, notes = cut_segments([_open_loop_series(truth)], truth.u_max)
    r = identify(segments, PlantParams(), notes=notes)
    assert abs(r.params.tau - truth.tau) <= DT
    assert r.params.delay_steps == truth.delay_steps
    a, b = per_mass(truth), per_mass(r.params)
    for key in ("drive_left_per_mass", "drive_right_per_mass", "damping_left_per_mass", "damping_right_per_mass"):
        assert b[key] == pytest.approx(a[key], rel=0.10), key
    assert set(r.delay_full_fits) >= {4, 5, 6}          # the neighbours of the best were fitted fully
    assert not any("search range" in x for x in r.limits)


def test_an_estimate_pressed_against_its_search_range_is_said():
    """A base far from the robot (J 6.4 kg m² from a base of 1): the value can move only 4x, and
    the report says it stopped at the range's edge rather than passing it off as found."""
    segments, notes = cut_segments([_open_loop_series(TRUTH)], TRUTH.u_max)
    r = identify(segments, dataclasses.replace(PlantParams(), J=1.0), notes=notes, delays=[TRUTH.delay_steps])
    assert r.params.J == pytest.approx(4.0, rel=1e-3)
    assert any(x.startswith("J = 4 is at the top of its search range") for x in r.limits), r.limits


def test_refuses_constant_speed_and_no_driving():
    n = 3000
    t = np.arange(n) * DT
    still = Series("still", DT, t, np.full(n, 20.0), np.full(n, 20.0), np.full(n, 1.2), np.zeros(n),
                   *(np.full(n, np.nan) for _ in range(4)))
    segments, _ = cut_segments([still], 48.0)
    with pytest.raises(IdentifyError, match="constant speed"):
        identify(segments, PlantParams())
    parked = dataclasses.replace(still, v=np.zeros(n))
    segments, notes = cut_segments([parked], 48.0)
    assert segments == [] and any("standstill" in x for x in notes)
    with pytest.raises(IdentifyError, match="no usable segment"):
        identify(segments, PlantParams())


@pytest.fixture(scope="module")
def bag_run():
    return open_loop_run(TRUTH, SHORT, sensors=SensorParams(), seed=2)


def test_refuses_bags_without_commands_or_odometry(tmp_path, bag_run):
    short = {k: v[:1500] for k, v in bag_run.items()}
    no_cmd = write_bag(tmp_path / "no_cmd", short, commands=False)
    with pytest.raises(IdentifyError, match="no track_cmd"):
        cli.run([no_cmd], tmp_path / "a.yaml")
    no_odom = write_bag(tmp_path / "no_odom", short, truth=False, odom=False)
    with pytest.raises(IdentifyError, match="no odometry"):
        cli.run([no_odom], tmp_path / "b.yaml")
    assert cli.main([str(no_odom), "--out", str(tmp_path / "c.yaml")]) == 2


def test_cli_joins_bags_and_writes_a_complete_preset_and_report(tmp_path, bag_run):
    half = len(bag_run["t"]) // 2
    a = write_bag(tmp_path / "a", {k: v[:half] for k, v in bag_run.items()})
    b = write_bag(tmp_path / "b", {k: v[half:] for k, v in bag_run.items()}, t0=500.0)
    out = tmp_path / "robot.yaml"
    assert cli.main([str(a), str(b), "--out", str(out), "--terrain", "flat"]) == 0
    p = load_plant_params(out)                 # complete: every field present
    text = out.read_text()
    assert "kept from the base preset" in text and "m: mass is not separable" in text
    rel = read_uncertainty(out)
    assert set(rel) >= {"drive_left", "drive_right", "tau"} and all(v >= 0 for v in rel.values())
    assert p.drive_left / p.drive_right == pytest.approx(0.8, rel=0.05)
    assert abs(p.delay_steps - TRUTH.delay_steps) <= 1
    md = (tmp_path / "robot_report" / "identify.md").read_text()
    assert "held-out" in md and "What limited the fit" in md
    assert (tmp_path / "robot_report" / "identify_held_out.png").stat().st_size > 0
    assert "a:" in md and "b:" in md                             # both bags' notes
    assert math.isfinite(p.tau)
    # the preset round trip: crawler_tune on it (and its samples), sim_node loads it unchanged
    gains = tmp_path / "g.yaml"
    assert tune.main(["u", "--plant", str(out), "--plant-samples", "2", "--particles", "2", "--iterations", "1",
                      "--horizon", "0.5", "--workers", "1", "--quiet", "--output", str(gains)]) == 0
    assert f"plants tuned on (2, mean fitness): {out} (nominal); {out} (sample 1)" in gains.read_text()
    assert sim_node_plant(out) == p


def sim_node_plant(preset):
    import os

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.nodes.sim_node import SimNode

    context = Context()
    rclpy.init(context=context)
    try:
        node = SimNode(context=context, autostart=False,
                       parameter_overrides=[Parameter("plant", value=str(preset))])
        try:
            return node.plant_params
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_bags_a_rounding_step_apart_share_one_period_and_far_apart_are_refused(tmp_path, bag_run):
    half = len(bag_run["t"]) // 2
    a = write_bag(tmp_path / "a", {k: v[:half] for k, v in bag_run.items()})
    late = {k: v[half:] for k, v in bag_run.items()}
    late["t"] = late["t"] * 0.99                 # stamps that estimate 0.0099 s, not 0.01 s
    b = write_bag(tmp_path / "b", late, t0=500.0)
    result, _, md = cli.run([a, b], tmp_path / "ab.yaml", terrain="flat")
    assert {n.split(" at dt ")[1].split()[0] for n in result.notes if " at dt " in n} == {"0.01"}
    c = write_bag(tmp_path / "c", {k: v[:half] for k, v in bag_run.items()}, every=2, t0=900.0)
    with pytest.raises(IdentifyError, match="different control periods"):
        cli.run([a, c], tmp_path / "ac.yaml", terrain="flat")


def test_commands_received_anywhere_in_their_period_keep_the_period_and_the_plant(tmp_path, bag_run):
    # A controller answering each odometry when it has run: its command reaches the bag 10-90 %
    # into the period, drifting with the load (here: later and later for a second, then early
    # again). Single intervals then spread over 0.2-1.8 periods; their median reads 10.1 ms.
    n = len(bag_run["t"])
    lag = DT * (0.1 + 0.8 * (np.arange(n) % 100) / 100)
    assert round(float(np.median(np.diff(np.arange(n) * DT + lag))), 4) == 0.0101
    assert control_period(np.arange(n) * DT + lag) == DT
    bag = write_bag(tmp_path / "late", bag_run, cmd_lag=lag)
    s = load_series(bag)
    assert s.dt == DT and s.t[0] == pytest.approx(50.0, abs=1e-9)   # the odometry's phase
    # each period's command is the one that was sent in it
    k = np.searchsorted(bag_run["t"] + 50.0, s.t[:200] + 1e-9) - 1
    np.testing.assert_array_equal(s.u_left[:200], bag_run["u_left"][k])
    segments, notes = cut_segments([s], TRUTH.u_max)
    r = identify(segments, PlantParams(), notes=notes)
    truth, got = per_mass(TRUTH), per_mass(r.params)
    # flat ground and ground-truth speeds: the plant is the truth but for the sensor-free fit's
    # rounding; tolerances per parameter
    for key, tol in (("drive_left_per_mass", 0.02), ("drive_right_per_mass", 0.02),
                     ("damping_left_per_mass", 0.02), ("damping_right_per_mass", 0.02)):
        assert got[key] == pytest.approx(truth[key], rel=tol), key
    assert r.params.tau == pytest.approx(TRUTH.tau, abs=0.002)
    assert r.params.delay_steps == TRUTH.delay_steps


def test_the_preset_is_written_outside_the_packages_own_config(tmp_path, monkeypatch, capsys):
    from crawler_sm_adrc.core.resources import config_path
    monkeypatch.chdir(tmp_path)
    assert cli.output_file(None, [str(tmp_path / "runs" / "excite_1")]) == \
        Path("plant", "excite_1.yaml")                       # the default: ./plant/<bag>.yaml
    target = config_path("plant", "my_robot.yaml")
    assert cli.main(["no_such_bag", "--out", str(target)]) == 2   # refused before any data
    err = capsys.readouterr().err
    assert "is inside the package's own" in err and "--out plant/my_robot.yaml" in err
    assert not target.exists()
