"""Full stack in the loop: sim_node + guidance_node + controller_node over DDS (crawler_sm_adrc.sil)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.sil.config import load_config
from crawler_sm_adrc.sil.reference import run_core
from crawler_sm_adrc.sil.run import prepare_sil, run_demo_trial, run_sil

GAINS = config_path("gains", "u_psma.yaml")   # a gain set that finishes the U path in the core
# Lock-step waits this long (wall) for the controller before stepping on: a busy machine can
# stall one process past sim_node's 0.5 s default, and these runs must repeat exactly.
PATIENT = {"sim_node": {"lockstep_timeout": 30.0}}
# The hang guard: a run ends as timed out after this long without a sim step, however long a
# slow or busy machine takes over the whole run (no wall-clock cap on it).
STALL = dict(timeout=None, stall_timeout=60.0)
SHORT = simulate.SimConfig(t_max=3.0)

# Stated tolerance of a SIL run against the core alone (same YAML, seeds, gains; docs/sil.md):
# the nodes add one control period of latency between guidance and controller (cmd_vel goes
# over DDS after the controller's timer of the same tick has fired) and the controller's first
# command is zero (no cmd_vel yet). Measured: metrics within 0.9 cm / 0.017 rad, trajectories
# within 2.4 cm, 0.6 cm on average (U and V, five gain sets; the gap is largest in the initial
# 20 cm transient and shrinks below 0.6 cm once on the path).
DIST_TOL = 0.015      # m, each distance metric (max and mean)
YAW_TOL = 0.05        # rad, max yaw error
PATH_TOL = 0.04       # m, largest distance between the two true trajectories at equal times
DIST_KEYS = ("max_lateral", "mean_lateral", "max_longitudinal", "mean_longitudinal",
             "max_position", "mean_position", "std_position")


def test_a_u_run_through_the_nodes_reaches_the_end_and_matches_the_core():
    r = run_sil("u", gains_file=GAINS, seed=1, **STALL, node_overrides=PATIENT)
    c = run_core("u", gains_file=GAINS, seed=1)
    assert r.done and c.done and not r.diverged and not r.timed_out
    assert r.lockstep_timeouts == 0                     # the controller ran at every tick
    assert r.progress[-1] > r.path.length - 0.1         # the truth reached the path's end
    rm, cm = r.metrics["whole"], c.metrics["whole"]
    for k in DIST_KEYS:
        assert abs(rm[k] - cm[k]) <= DIST_TOL, (k, rm[k], cm[k])
    assert abs(rm["max_yaw"] - cm["max_yaw"]) <= YAW_TOL
    n = min(len(r.t), len(c.t))
    gt = r.topics["ground_truth"]
    gap = np.hypot(np.interp(c.t[:n], r.t, gt["x"]) - c.series["x"][:n],
                   np.interp(c.t[:n], r.t, gt["y"]) - c.series["y"][:n])
    assert gap.max() <= PATH_TOL, gap.max()
    assert abs(r.sim_time - c.t[-1]) < 0.5


def test_on_the_rtk_sensors_the_nodes_localise_and_track_as_the_core():
    """10 Hz fixes, 50 ms late, odom at 50 Hz with the pose held between fixes."""
    cfg = load_config("v", sensors="rtk")
    assert cfg.localisation.fix_latency == 0.05 and cfg.localisation.mode == "filter"
    r = run_sil("v", gains_file=GAINS, seed=1, **STALL, sensors="rtk", node_overrides=PATIENT)
    c = run_core("v", gains_file=GAINS, seed=1, sensors="rtk")
    assert r.done and c.done and not r.diverged and r.lockstep_timeouts == 0
    assert len(r.topics["odom"]["t"]) / r.sim_time == pytest.approx(50.0, rel=0.05)
    rm, cm = r.metrics["whole"], c.metrics["whole"]
    for k in DIST_KEYS:
        assert abs(rm[k] - cm[k]) <= DIST_TOL, (k, rm[k], cm[k])
    assert r.metrics["converged"]["mean_lateral"] < 0.012


def test_messages_flow_end_to_end_at_the_nodes_rates():
    r = run_sil("u", gains_file=GAINS, seed=2, **STALL, sim_config=SHORT)
    assert not r.done and r.sim_time == pytest.approx(3.0, abs=0.05)   # stopped at t_max
    per_s = {k: len(v["t"]) / r.sim_time for k, v in r.topics.items()}
    for topic, rate in (("ground_truth", 100), ("odom", 100), ("joint_states", 100),
                        ("track_cmd", 100), ("disturbance", 100), ("cmd_vel", 50),
                        ("tracking_error", 50)):
        assert per_s[topic] == pytest.approx(rate, rel=0.05), (topic, per_s[topic])
    for v in r.topics.values():
        assert np.all(np.diff(v["t"]) >= 0.0)
    # the loop is closed: commands drive the robot along the path at about v0
    assert np.max(np.abs(r.topics["track_cmd"]["left"])) > 1.0
    assert r.topics["cmd_vel"]["v_d"][-1] == pytest.approx(0.5, abs=0.15)
    assert r.topics["ground_truth"]["v"][-1] == pytest.approx(0.5, abs=0.15)
    assert r.topics["tracking_error"]["progress"][-1] > 1.0
    # what guidance published agrees with the truth's errors (the measurement noise apart)
    lat = r.on_truth_time("tracking_error", "lateral")
    assert np.median(np.abs(lat[100:] - r.lateral[100:])) < 0.03


def test_a_run_is_deterministic():
    a = run_sil("v", gains_file=GAINS, seed=4, **STALL, sim_config=SHORT,
                node_overrides=PATIENT)
    b = run_sil("v", gains_file=GAINS, seed=4, **STALL, sim_config=SHORT,
                node_overrides=PATIENT)
    n = min(len(a.t), len(b.t))
    assert n > 250
    for k in ("x", "y", "theta"):
        np.testing.assert_allclose(a.topics["ground_truth"][k][:n], b.topics["ground_truth"][k][:n],
                                   atol=1e-9)


def test_demo_trial_series_share_the_truth_time_base():
    d = run_demo_trial("u", gains_file=GAINS, seed=1, sim_config=SHORT, **STALL)
    n = len(d["t"])
    for k in ("x", "y", "lateral", "longitudinal", "heading", "v_left", "v_right", "u_left",
              "u_right", "z3_v", "z3_w"):
        assert len(d[k]) == n and np.all(np.isfinite(d[k][5:])), k
    assert set(d["metrics"]) >= {"whole", "converged"} and d["path"].length > 10.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(path="w"), "neither 'u', 'v' nor an existing waypoint file"),
    (dict(gains_file="/no/such/gains.yaml"), "not found"),
    (dict(seed=-1), "seed must be a non-negative integer"),
    (dict(timeout=0), "timeout must be a positive"),
    (dict(stall_timeout=-1.0), "stall_timeout must be a positive"),
    (dict(timeout=None), "nothing would end a hung run"),
    (dict(node_overrides={"planner": {}}), "unknown node 'planner'"),
])
def test_bad_arguments_are_refused_before_any_node_starts(kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_sil(**kwargs)


def test_a_run_that_stops_stepping_ends_as_timed_out_after_the_stall_timeout():
    """The hang guard counts wall time without a sim step, not the run's length: a controller
    that stops answering holds sim_node (lock-step, patient) and the run ends timed out."""
    t0 = time.monotonic()
    with prepare_sil("u", gains_file=GAINS, seed=1, node_overrides=PATIENT) as trial:
        pub = trial.nodes["controller"].track_pub
        publish, sent = pub.publish, []

        def publish_100(msg):
            if len(sent) < 100:
                sent.append(1)
                publish(msg)
        pub.publish = publish_100
        r = trial.run(timeout=None, stall_timeout=3.0)
    assert r.timed_out and not r.done and 90 <= r.steps <= 101, r.steps
    assert time.monotonic() - t0 >= 3.0
