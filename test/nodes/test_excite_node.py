"""excite_node over real DDS on sim time: the sequence as published, limits stop it at zero,
the watch of a ringing loop, and the executable's exit when the run ends."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from conftest import SimClock, odometry
from crawler_sm_adrc.core.params import ParameterError, ros_parameters
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.identify.excitation import ChannelWatch, Excitation, ExcitationParams, limit_reason
from crawler_sm_adrc.interfaces import unpack_array
from crawler_sm_adrc.nodes.qos import MONITOR_QOS, ODOM_SUB_QOS
from crawler_sm_adrc.nodes.excite_node import ExciteNode
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]

FAST = dict(step_time=0.2, chirp_time=0.4, prbs_time=0.6, prbs_hold=0.1)


def test_sequence_has_both_signs_zero_mean_and_repeats():
    ex = Excitation(ExcitationParams(**FAST, probe_scale=1.0))
    t = np.arange(0.0, ex.duration, 0.001)
    v, w = np.array([ex.at(x)[:2] for x in t]).T
    assert v.max() == pytest.approx(0.4) and v.min() == pytest.approx(-0.4)
    assert w.max() == pytest.approx(0.5) and w.min() == pytest.approx(-0.5)
    assert {ex.at(x)[2] for x in t} == {"v steps", "omega steps", "v chirp", "omega chirp", "prbs"}
    assert ex.at(ex.duration)[2] == "done"
    again = Excitation(ExcitationParams(**FAST, probe_scale=1.0))
    assert all(again.at(x) == ex.at(x) for x in t[::37])
    other = Excitation(ExcitationParams(**FAST, seed=2, probe_scale=1.0))
    assert any(other.at(x) != ex.at(x) for x in t if ex.at(x)[2] == "prbs")


def test_limits_name_the_one_reached_and_bad_settings_are_refused():
    p = ExcitationParams()
    assert limit_reason(p, 1.0, 0.3, 0.2, 1.0, 1.0) is None
    assert "max_speed" in limit_reason(p, 1.0, -0.7, 0.0, 0.0, 0.0)
    assert "max_turn_rate" in limit_reason(p, 1.0, 0.0, 0.9, 0.0, 0.0)
    assert "max_radius" in limit_reason(p, 1.0, 0.0, 0.0, 2.5, 2.5)
    assert "max_duration" in limit_reason(p, 180.0, 0.0, 0.0, 0.0, 0.0)
    assert "non-finite" in limit_reason(p, 1.0, float("nan"), 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="max_speed"):
        ExcitationParams(v_amp=1.0)
    with pytest.raises(ValueError, match="max_voltage"):
        ExcitationParams(mode="voltage", uv_amp=20.0, uw_amp=10.0)
    volts = Excitation(ExcitationParams(mode="voltage", max_voltage=10.0))
    assert volts.track_volts(8.0, 4.0) == (4.0, 10.0)


def test_a_clean_probe_goes_on_at_full_amplitude_and_a_ringing_loop_at_a_smaller_one():
    p = ExcitationParams(**FAST, w_amp=0.6, max_turn_rate=1.5)
    clean, ringing = Excitation(p), Excitation(p)
    assert clean.amplitudes() == pytest.approx((0.2, 0.3))          # the probe: probe_scale 0.5
    watch = ChannelWatch(clean, 1)
    assert watch.check(0.3, 0.32, "omega steps") is None             # 7 % over: within 50 %
    assert watch.check(0.0, 0.05, "omega steps") is None             # the probe ended clean
    assert watch.check(-0.3, -0.3, "omega steps") is None and clean.scale[1] == 0.5  # steps: zero mean
    assert "first step clean" in watch.check(0.1, 0.0, "v chirp")
    assert clean.scale[1] == 1.0 and not watch.reduced
    watch = ChannelWatch(ringing, 1)
    assert watch.check(0.3, 0.35, "omega steps") is None
    said = watch.check(0.3, 0.1, "omega steps")                      # back to a third: it rings
    assert said.startswith("omega loop rings") and ringing.scale[1] == 0.25 and watch.reduced
    assert "min_scale" in said and not watch.active                  # 0.5 x 0.5: the floor, limits alone
    assert ChannelWatch(ringing, 0).check(0.2, 0.31, "v steps").startswith("v loop overshoots")
    assert ringing.scale[0] == 0.25
    volts = Excitation(ExcitationParams(**FAST, mode="voltage"))     # open loop: nothing to watch
    assert volts.scale == [1.0, 1.0] and ChannelWatch(volts, 1).check(4.0, 3.0, "omega steps") is None


def make(harness, **params):
    values = {"use_sim_time": True, "exit_when_done": False, **FAST, **params}
    return harness.add(ExciteNode(context=harness.context,
                                  parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))


def run_ticks(harness, clock, node, odom_pub, n, odom=lambda k: odometry(), got=None):
    for k in range(n):
        odom_pub.publish(odom(k))
        harness.spin_for(0.005)
        clock.advance(0.02)
        harness.spin_until(lambda: got is None or len(got) > 0, 0.2)
        harness.spin_for(0.005)


def test_reference_mode_publishes_the_sequence_and_a_radius_limit_stops_it_at_zero(harness):
    clock = SimClock(harness)
    node = make(harness)
    clock.wait_matched(node)
    cmds = harness.collect(TwistStamped, "cmd_vel", MONITOR_QOS)
    odom_pub = harness.node.create_publisher(type(odometry()), "odom", ODOM_SUB_QOS)
    run_ticks(harness, clock, node, odom_pub, 45)
    assert node.state == "running"
    moving = [m.twist.linear.x for m in cmds]
    # the steps a probe at half the amplitude (clean: no overshoot), then the full one
    assert max(moving) == pytest.approx(0.2) and min(moving) == pytest.approx(-0.2)
    assert node.sequence.scale == [1.0, 0.5]            # v done; omega still in its steps
    run_ticks(harness, clock, node, odom_pub, 5, odom=lambda k: odometry(x=3.5, y=2.0))
    assert node.state == "done" and "max_radius" in node.stop_reason
    cmds.clear()
    run_ticks(harness, clock, node, odom_pub, 5)
    assert cmds and all(m.twist.linear.x == 0.0 and m.twist.angular.z == 0.0 for m in cmds)


def test_on_the_wall_clock_beside_a_simulation_it_says_so_when_the_run_starts(harness):
    """crawler_excite --params-file config/excite.yaml beside sim_node (which publishes /clock):
    the sequence would run in wall seconds, not the sim's; the node says so at the start."""
    clock = SimClock(harness)                      # a /clock publisher in the graph
    odom_pub = harness.node.create_publisher(type(odometry()), "odom", ODOM_SUB_QOS)
    wall = make(harness, use_sim_time=False)
    assert harness.spin_until(lambda: wall.count_publishers("/clock") > 0, guard(5.0))
    assert harness.spin_until(lambda: (odom_pub.publish(odometry()), wall.state == "running")[1],
                              guard(5.0))
    assert "use_sim_time:=true" in wall.clock_note and "/clock" in wall.clock_note
    harness.remove(wall)
    wall.destroy_node()
    timed = make(harness)                          # on sim time: nothing to say
    clock.wait_matched(timed)
    run_ticks(harness, clock, timed, odom_pub, 3)
    assert timed.state == "running" and timed.clock_note == ""


def test_voltage_mode_publishes_clipped_track_volts_and_stale_odom_ends_the_run(harness):
    clock = SimClock(harness)
    node = make(harness, mode="voltage", uv_amp=6.0, uw_amp=6.0, max_voltage=12.0)
    clock.wait_matched(node)
    tracks = harness.collect(Float64MultiArray, "track_cmd", MONITOR_QOS)
    odom_pub = harness.node.create_publisher(type(odometry()), "odom", ODOM_SUB_QOS)
    run_ticks(harness, clock, node, odom_pub, 40)
    values = np.array([unpack_array(m, ("left", "right")) for m in tracks])
    assert np.abs(values).max() <= 12.0 and np.abs(values).max() >= 6.0
    assert node.state == "running"
    for _ in range(20):            # no odom for 0.4 s of sim time
        clock.advance(0.02)
        harness.spin_for(0.01)
    assert harness.spin_until(lambda: node.state == "done", 5.0)   # its last /clock, however late
    assert node.stop_reason == "odom stale"


def test_bad_parameters_are_refused_and_excite_yaml_documents_every_parameter(harness):
    with pytest.raises((ParameterError, ValueError), match="max_speed"):
        ExciteNode(context=harness.context, parameter_overrides=[Parameter("v_amp", value=2.0)])
    node = make(harness)
    section = ros_parameters(yaml.safe_load(config_path("excite.yaml").read_text()), "excite_node")
    ours = [n for n in node.get_parameters_by_prefix("") if node.parameter_gate.owns(n)]
    assert ours and sorted(set(ours) - set(section)) == []
    assert re.search(r"crawler_excite", config_path("excite.yaml").read_text())


def _excite_process(*params):
    args = [sys.executable, "-m", "crawler_sm_adrc.nodes.excite_node", "--ros-args"]
    for k, v in {**FAST, "odom_timeout": 1.0, **dict(params)}.items():
        args += ["-p", f"{k}:={v}"]
    return subprocess.Popen(args, env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)


@pytest.mark.parametrize("far, code", [(False, 0), (True, 3)])
def test_the_executable_sends_zero_and_exits_when_the_run_ends(harness, far, code):
    """Complete: exit 0; stopped at a limit (here max_radius): exit 3; zero sent first either way."""
    cmds = harness.collect(TwistStamped, "cmd_vel", MONITOR_QOS)
    odom_pub = harness.node.create_publisher(type(odometry()), "odom", ODOM_SUB_QOS)
    proc = _excite_process()
    try:
        deadline = guard(60.0)
        import time
        end = time.monotonic() + deadline
        while proc.poll() is None and time.monotonic() < end:
            moved = far and any(m.twist.linear.x != 0.0 for m in cmds)
            odom_pub.publish(odometry(x=5.0 if moved else 0.0))
            harness.spin_for(0.02)
        out = proc.stdout.read().decode() if proc.poll() is not None else ""
        assert proc.poll() == code, out
        harness.spin_for(0.2)
        assert any(m.twist.linear.x != 0.0 for m in cmds)               # it ran
        assert cmds[-1].twist.linear.x == 0.0 and cmds[-1].twist.angular.z == 0.0
        assert ("sequence complete" if code == 0 else "max_radius") in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
