"""At the goal, in closed loop through the nodes (sim_node, guidance_node, controller_node): what
controller_node's ``standstill`` does once the robot is at rest on a zero cmd_vel."""

from __future__ import annotations

import time

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.sil.config import load_config
from crawler_sm_adrc.sil.run import SilStack, node_parameters

GAINS = config_path("gains", "u_psma.yaml")
LINGER = 6.0          # s of sim time the run goes on after the robot has stopped at the goal


def run_past_the_goal(path_file, standstill: str) -> dict:
    """A short straight run that goes on for LINGER s once the SIL run would have ended."""
    cfg = load_config(str(path_file), None, GAINS, 1, None)
    sc = simulate.SimConfig(t_max=30.0)
    per_node = node_parameters(cfg, sc, False, {"controller_node": {"standstill": standstill},
                                                "sim_node": {"end_at_goal": False}})   # linger
    stack = SilStack(cfg, sc, per_node, can=False, executor="single")
    try:
        deadline = time.monotonic() + 150.0
        assert stack.spin_until(stack.connected, deadline, 0.01)
        sim = stack.sim
        sim.start()
        assert stack.spin_until(lambda: stack.recorder.finished, deadline, 0.05)
        assert stack.recorder.done_at is not None and not stack.recorder.diverged
        t_end = sim.t
        assert stack.spin_until(lambda: sim.t >= t_end + LINGER, deadline, 0.05)
        sim.stop()
        stack.drain()
        return {"t_end": t_end, **stack.recorder.arrays(origin=sim.p.start_time)}
    finally:
        stack.close()


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    f = tmp_path_factory.mktemp("paths") / "straight.csv"
    f.write_text("x,y\n0.0,0.0\n0.6,0.0\n1.2,0.0\n")
    return f


def last_seconds(series: dict, t0: float) -> dict:
    keep = series["t"] >= t0
    return {k: v[keep] for k, v in series.items()}


def test_at_the_goal_the_default_zeroes_the_tracks_and_the_robot_stays(straight):
    r = run_past_the_goal(straight, "zero")
    t0 = r["t_end"] + 1.0
    track, truth = last_seconds(r["track_cmd"], t0), last_seconds(r["ground_truth"], t0)
    assert len(track["t"]) > 400                               # the controller kept publishing
    assert np.all(track["left"] == 0.0) and np.all(track["right"] == 0.0)
    assert np.ptp(truth["x"]) < 1e-3 and np.ptp(truth["y"]) < 1e-3  # no creep
    dist = last_seconds(r["disturbance"], t0)
    assert len(dist["t"]) == 0                                 # observers reset, not running


def test_at_the_goal_hold_keeps_a_closed_loop_command(straight):
    r = run_past_the_goal(straight, "hold")
    t0 = r["t_end"] + 1.0
    track = last_seconds(r["track_cmd"], t0)
    assert len(track["t"]) > 400
    assert np.max(np.abs(track["left"])) > 0.01               # the loop holds: never exactly 0
    assert len(last_seconds(r["disturbance"], t0)["t"]) > 400
