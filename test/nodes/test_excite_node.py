"""excite_node over real DDS on sim time: the sequence as published, limits stop it at zero."""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from conftest import SimClock, odometry
from crawler_sm_adrc.core.params import ParameterError, ros_parameters
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.identify.excitation import Excitation, ExcitationParams, limit_reason
from crawler_sm_adrc.interfaces import unpack_array
from crawler_sm_adrc.nodes.qos import MONITOR_QOS, ODOM_SUB_QOS
from crawler_sm_adrc.nodes.excite_node import ExciteNode

FAST = dict(step_time=0.2, chirp_time=0.4, prbs_time=0.6, prbs_hold=0.1)


def test_sequence_has_both_signs_zero_mean_and_repeats():
    ex = Excitation(ExcitationParams(**FAST))
    t = np.arange(0.0, ex.duration, 0.001)
    v, w = np.array([ex.at(x)[:2] for x in t]).T
    assert v.max() == pytest.approx(0.4) and v.min() == pytest.approx(-0.4)
    assert w.max() == pytest.approx(0.5) and w.min() == pytest.approx(-0.5)
    assert {ex.at(x)[2] for x in t} == {"v steps", "omega steps", "v chirp", "omega chirp", "prbs"}
    assert ex.at(ex.duration)[2] == "done"
    again = Excitation(ExcitationParams(**FAST))
    assert all(again.at(x) == ex.at(x) for x in t[::37])
    other = Excitation(ExcitationParams(**FAST, seed=2))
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


def make(harness, **params):
    values = {"use_sim_time": True, **FAST, **params}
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
    assert max(moving) == pytest.approx(0.4) and min(moving) == pytest.approx(-0.4)
    run_ticks(harness, clock, node, odom_pub, 5, odom=lambda k: odometry(x=3.5, y=2.0))
    assert node.state == "done" and "max_radius" in node.stop_reason
    cmds.clear()
    run_ticks(harness, clock, node, odom_pub, 5)
    assert cmds and all(m.twist.linear.x == 0.0 and m.twist.angular.z == 0.0 for m in cmds)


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
