"""controller_node over real DDS: closed loop in lock-step sim time, live gains, safety, shutdown."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from conftest import TrackPlant, odometry, twist, undocumented_parameters
from crawler_sm_adrc.core.smadrc import ChannelGains, ControllerConfig, VelocityController
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, MONITOR_QOS, STATE_PUB_QOS
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.core.gainfile import dump_gains, load_gains_file
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]
GAINS = ROOT / "config" / "gains"
DT = 0.01


class Loop:
    """The controller, a TrackPlant and /clock in lock-step: one track_cmd per step, no races."""

    def __init__(self, harness, clock, node, plant=None):
        self.h, self.clock, self.node = harness, clock, node
        self.plant = plant or TrackPlant()
        self.inputs = []   # (v, omega, v_d, omega_d) the node saw at each step
        self.track = harness.collect(Float64MultiArray, "track_cmd", MONITOR_QOS)
        self.disturbance = harness.collect(Float64MultiArray, "controller/disturbance", MONITOR_QOS)
        self.odom_pub = harness.node.create_publisher(Odometry, "odom", STATE_PUB_QOS)
        self.cmd_pub = harness.node.create_publisher(TwistStamped, "cmd_vel", COMMAND_QOS)
        clock.wait_matched(node)
        assert harness.spin_until(lambda: self.odom_pub.get_subscription_count() > 0
                                  and self.cmd_pub.get_subscription_count() > 0
                                  and harness.node.count_publishers("track_cmd") > 0)
        harness.spin_for(0.05)

    def step(self, cmd=(0.5, 0.3), odom=True, odom_msg=None):
        node = self.node
        if odom:
            self.odom_pub.publish(odom_msg or self.plant.odometry())
            assert self.h.spin_until(lambda: node.odom_watch.age() == 0.0 or odom_msg is not None, 2.0)
        if cmd is not None:
            self.cmd_pub.publish(twist(*cmd))
            assert self.h.spin_until(lambda: node.cmd_watch.age() == 0.0, 2.0)
        n = len(self.track)
        if odom and odom_msg is None and cmd is not None:
            self.inputs.append((self.plant.v, self.plant.omega, *cmd))
        self.clock.advance(DT)
        assert self.h.spin_until(lambda: len(self.track) > n, 2.0), "no track_cmd for this step"
        assert len(self.track) == n + 1
        u = I.unpack_array(self.track[-1], ("left", "right"))
        self.plant.step(*u, DT)
        return tuple(u)

    def run(self, steps, **kw):
        return [self.step(**kw) for _ in range(steps)]


def make(harness, gains="u_spsma.yaml", **params):
    overrides = [Parameter("use_sim_time", value=True),
                 Parameter("gains_file", value=str(GAINS / gains) if gains else "")]
    overrides += [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]
    return harness.add(ControllerNode(context=harness.context, parameter_overrides=overrides))


def max_jump(us, lo, hi):
    return max(max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in zip(us[lo:hi - 1], us[lo + 1:hi]))


def test_closed_loop_is_the_core_controller_with_labelled_outputs(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    us = loop.run(300)
    assert loop.plant.v == pytest.approx(0.5, abs=0.01)
    assert loop.plant.omega == pytest.approx(0.3, abs=0.01)
    # a thin wrapper: the same commands as the core fed the same inputs
    core = VelocityController(*load_gains_file(GAINS / "u_spsma.yaml"), ControllerConfig(dt=DT))
    expected = [u for i in loop.inputs for u in core.step(*i)]
    assert [u for pair in us for u in pair] == pytest.approx(expected, abs=1e-12)
    assert [d.label for d in loop.track[-1].layout.dim] == ["left", "right"]
    assert [d.label for d in loop.disturbance[-1].layout.dim] == ["linear", "angular"]
    assert node.controller.linear.gains == load_gains_file(GAINS / "u_spsma.yaml")[0]


def _set(harness, pairs):
    req = SetParameters.Request(parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in pairs])
    return harness.call(SetParameters, "/controller_node/set_parameters", req).results


def test_gains_changed_mid_run_keep_the_command_continuous(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    us = loop.run(150)
    lin, ang = load_gains_file(GAINS / "u_psma.yaml")
    pairs = [(f"{ch}.{n}", float(getattr(g, n))) for ch, g in (("linear", lin), ("angular", ang))
             for n in ("k1", "k2", "k3", "b0", "beta1", "beta2", "beta3")]
    assert all(r.successful for r in _set(harness, pairs))   # `ros2 param load` does this
    us += loop.run(300)
    assert node.controller.linear.gains == lin and node.controller.angular.gains == ang
    # Swapping these gains without the bumpless shift jumps the command by about 1 V (measured
    # with the core); the node's swap must stay within the loop's own step-to-step motion.
    before, at = max_jump(us, 100, 150), max_jump(us, 149, 153)
    assert at < max(0.05, 3 * before), (before, at)
    assert loop.plant.v == pytest.approx(0.5, abs=0.01)
    assert loop.plant.omega == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize("bad, reason", [
    (("angular.b0", -1.0), "'b0' must be > 0.0"),
    (("linear.beta2", float("nan")), "'beta2' must be finite"),
    (("linear.k2", "high"), "must be DOUBLE"),
    (("u_max", 30.0), "read-only"),
    (("odom_timeout", 0.001), "shorter than one control period"),
])
def test_an_invalid_set_is_refused_whole_and_the_old_gains_stay(harness, sim_clock, bad, reason):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.run(3)
    old = node.controller.linear.gains, node.controller.angular.gains
    results = _set(harness, [("linear.k1", 300.0), bad])
    assert [r.successful for r in results] == [False, False]
    assert reason in results[0].reason
    loop.run(3)
    assert (node.controller.linear.gains, node.controller.angular.gains) == old
    assert node.get_parameter("linear.k1").value == old[0].k1


def test_reload_gains_good_broken_partial_missing(harness, sim_clock, tmp_path):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.run(3)
    reload = lambda: harness.call(Trigger, "/controller_node/reload_gains", Trigger.Request())  # noqa: E731
    target = tmp_path / "g.yaml"
    kept = node.controller.linear.gains, node.controller.angular.gains
    target.write_text(dump_gains(*kept))
    assert _set(harness, [("gains_file", str(target))])[0].successful

    target.write_text("controller_node: {ros__parameters: {linear: {k1: 1.0\n")          # broken
    r = reload()
    assert not r.success and "not valid YAML" in r.message
    partial = dump_gains(ChannelGains(k1=90.0), ChannelGains()).replace("      beta3: 3000.0\n", "", 1)
    target.write_text(partial)
    r = reload()
    assert not r.success and "missing parameter 'beta3'" in r.message
    target.unlink()
    r = reload()
    assert not r.success and "cannot read" in r.message
    loop.run(2)
    assert (node.controller.linear.gains, node.controller.angular.gains) == kept

    target.write_text(dump_gains(ChannelGains(k1=90.0), ChannelGains(b0=25.0)))
    r = reload()
    assert r.success and "linear.k1: 263.7 -> 90" in r.message and "angular.b0: 28.5 -> 25" in r.message
    loop.run(2)
    assert node.controller.linear.gains == ChannelGains(k1=90.0)
    assert node.controller.angular.gains == ChannelGains(b0=25.0)
    assert reload().message.startswith("no change")

    _set(harness, [("gains_file", "config/gains/v_spsma.yaml")])   # relative: the package share
    loop.run(1)                                          # a set gains_file is loaded: no reload
    assert node.controller.linear.gains == load_gains_file(GAINS / "v_spsma.yaml")[0]
    assert node.get_parameter("linear.k1").value == load_gains_file(GAINS / "v_spsma.yaml")[0].k1


def test_setting_gains_file_loads_it_and_an_unreadable_one_is_refused(harness, sim_clock, tmp_path):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.run(3)
    kept = node.controller.linear.gains, node.controller.angular.gains
    for bad, reason in ((tmp_path / "missing.yaml", "cannot read"),
                        (GAINS.parent / "params.yaml", "only linear.* and angular.*")):
        r = _set(harness, [("gains_file", str(bad))])[0]      # `ros2 param set` does this
        assert not r.successful and reason in r.reason
        loop.run(2)
        assert (node.controller.linear.gains, node.controller.angular.gains) == kept
        assert node.get_parameter("gains_file").value == str(GAINS / "u_spsma.yaml")
    assert _set(harness, [("gains_file", str(GAINS / "v_psma.yaml"))])[0].successful
    loop.run(1)
    assert (node.controller.linear.gains, node.controller.angular.gains) == \
        load_gains_file(GAINS / "v_psma.yaml")
    assert node.get_parameter("angular.b0").value == load_gains_file(GAINS / "v_psma.yaml")[1].b0


def test_a_gains_file_that_cannot_be_read_refuses_to_start(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-m", "crawler_sm_adrc.nodes.controller_node", "--ros-args",
         "--params-file", str(ROOT / "config" / "params.yaml"),
         "-p", f"gains_file:={tmp_path / 'u_mine.yaml'}"],
        env=env, cwd="/", capture_output=True, text=True, timeout=guard(60))
    assert out.returncode == 1
    assert "cannot start" in out.stderr and "u_mine.yaml" in out.stderr and "cannot read" in out.stderr


def _start_controller(params_file, *overrides):
    """controller_node in a subprocess, and what it printed until it runs (or cannot start); the
    output is read as it comes, since a full pipe would block the node."""
    args = [a for o in overrides for a in ("-p", o)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "crawler_sm_adrc.nodes.controller_node", "--ros-args",
         "--params-file", str(params_file), *args],
        env=dict(os.environ, PYTHONPATH=str(ROOT)), cwd="/", stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    out = []
    for line in proc.stdout:
        out.append(line)
        if "SM-ADRC at" in line or "cannot start" in line:
            break
    return proc, "".join(out)


def test_the_documented_tuned_gains_command_runs_those_gains_and_says_so(harness, tmp_path):
    """README: `controller_node --ros-args --params-file config/params.yaml -p gains_file:=...`."""
    mine = tmp_path / "u_mine.yaml"
    mine.write_text(dump_gains(ChannelGains(k1=90.0), ChannelGains(b0=25.0)))
    # Asked once the node says it runs: a request sent while it is still starting can be lost in
    # DDS's service discovery.
    proc, started = _start_controller(ROOT / "config" / "params.yaml", f"gains_file:={mine}")
    out = [started]
    try:
        from rcl_interfaces.srv import GetParameters
        get = lambda: harness.call(GetParameters, "/controller_node/get_parameters",  # noqa: E731
                                   GetParameters.Request(names=["gains_file", "linear.k1"]), 30.0)
        values = get().values
        assert values[0].string_value == str(mine) and values[1].double_value == 90.0
        proc.send_signal(signal.SIGINT)
        out.append(proc.stdout.read())
        assert proc.wait(guard(10)) == 0
        assert f"gains from {mine} (gains_file '{mine}')" in "".join(out)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_plain_p_after_the_params_file_wins_over_the_nodes_own_section(tmp_path):
    """`ros2 run ... controller_node --ros-args --params-file own.yaml -p cmd_timeout:=0.3`:
    the later argument wins, as in rcl; before the file, the file's section wins."""
    import rclpy
    from rclpy.context import Context
    from crawler_sm_adrc.nodes.command_line import init_context
    own = tmp_path / "own.yaml"
    own.write_text("/**:\n  ros__parameters: {use_sim_time: false}\n"
                   "/**/controller_node:\n  ros__parameters: {cmd_timeout: 0.4}\n")
    for args, expected in ((["--params-file", str(own), "-p", "cmd_timeout:=0.3"], 0.3),
                           (["-p", "cmd_timeout:=0.3", "--params-file", str(own)], 0.4)):
        ctx = Context()
        init_context(["controller_node", "--ros-args", *args], context=ctx, one_node=True)
        try:
            node = ControllerNode(context=ctx)
            assert node.p.cmd_timeout == expected and node.cmd_watch.timeout == expected
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)


def test_a_broken_gains_file_at_start_refuses_to_start(harness, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller_node:\n  ros__parameters:\n    linear: {k1: -3.0}\n")
    with pytest.raises(Exception, match="missing parameter|'k1' must be > 0.0"):
        ControllerNode(context=harness.context, parameter_overrides=[Parameter("gains_file", value=str(bad))])


def test_stale_odom_zeroes_within_timeout_plus_one_period_and_recovers(harness, sim_clock):
    node = make(harness)
    diags = harness.collect(DiagnosticArray, "/diagnostics", 10)
    loop = Loop(harness, sim_clock, node)
    loop.run(100)
    last_good = loop.plant.odometry()
    steps = [loop.step(odom=False) for _ in range(30)]
    zero_from = next(k for k, u in enumerate(steps) if u == (0.0, 0.0))
    # step k runs at (k + 1) * DT after the last odom; zero is due once the age exceeds 0.2 s
    assert (zero_from + 1) * DT <= node.p.odom_timeout + DT + 1e-9
    assert all(u == (0.0, 0.0) for u in steps[zero_from:])
    assert any(u != (0.0, 0.0) for u in steps[:zero_from])   # not stopped before the timeout
    assert node.controller.linear.z3 == 0.0 and node.controller.angular.sliding_integral == 0.0
    assert harness.spin_until(lambda: any(s.level == DiagnosticStatus.WARN and s.message == "odom stale"
                                          for a in diags for s in a.status), 3.0)
    # Recovery: the first command is the one a freshly started controller gives (no stale state).
    odom = loop.plant.odometry()
    fresh = VelocityController(node.controller.linear.gains, node.controller.angular.gains,
                               ControllerConfig(dt=DT))
    expected = fresh.step(odom.twist.twist.linear.x, odom.twist.twist.angular.z, 0.5, 0.3)
    assert loop.step(odom_msg=odom) == pytest.approx(expected, abs=1e-9)
    loop.run(300)
    assert loop.plant.v == pytest.approx(0.5, abs=0.01)
    assert last_good is not None


def _stamped(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10**9, ns % 10**9
    return msg


@pytest.mark.parametrize("sync", [True, False])
def test_odom_of_the_coming_step_is_used_at_once_and_the_tick_then_passes(harness, sim_clock, sync):
    """sync_to_odom: odom stamped for the coming step (as a lock-step sim sends it, before its
    /clock) is answered at once, one step per period; the tick passes. Unsynchronised, and for
    odom stamped right after a tick (or unstamped), the step waits for the tick."""
    node = make(harness, sync_to_odom=sync)
    loop = Loop(harness, sim_clock, node)
    loop.run(5)                                   # unstamped odom: the ticks step
    plant, P = loop.plant, int(DT * 1e9)
    for k in range(20):
        n = len(loop.track)
        loop.cmd_pub.publish(twist(0.5, 0.3))
        assert harness.spin_until(lambda: node.cmd_watch.age() == 0.0, 2.0)
        early_in_period = k % 5 == 4              # stamped just after the last tick: not due
        stamp = sim_clock.ns + (P // 4 if early_in_period else P)
        loop.odom_pub.publish(_stamped(plant.odometry(), stamp))
        answered = harness.spin_until(lambda: len(loop.track) > n, 0.3)
        assert answered == (sync and not early_in_period)
        sim_clock.advance(DT)
        assert harness.spin_until(lambda: len(loop.track) > n, 2.0)
        harness.spin_for(0.02)
        assert len(loop.track) == n + 1           # one step per period, early or at the tick
        plant.step(*I.unpack_array(loop.track[-1], ("left", "right")), DT)
    assert node.control_steps == 25


def test_a_late_tick_gives_one_step_counted_late_and_queued_odom_no_burst(harness, sim_clock):
    """A stall of 5 periods (the clock jumps): one step, not five; it is counted late with the 4
    periods it skipped, diagnostics say so; odom that queued up meanwhile (stamped over a period
    before the clock) takes no step of its own."""
    node = make(harness, sync_to_odom=True)
    loop = Loop(harness, sim_clock, node)
    loop.run(20)
    assert (node.late_steps, node.missed_steps) == (0, 0)
    n, P = len(loop.track), int(DT * 1e9)
    loop.cmd_pub.publish(twist(0.5, 0.3))
    sim_clock.advance(5 * DT)
    assert harness.spin_until(lambda: len(loop.track) > n, 2.0)
    for k in range(4):                               # the odom of the stalled periods
        loop.odom_pub.publish(_stamped(loop.plant.odometry(), sim_clock.ns - (4 - k) * P - P // 2))
        assert harness.spin_until(lambda: node.odom_watch.age() == 0.0, 2.0)
    harness.spin_for(0.05)
    assert len(loop.track) == n + 1                  # one step for the stall, none for its odom
    assert (node.late_steps, node.missed_steps) == (1, 4)
    assert node.longest_step_gap == pytest.approx(5 * DT)
    assert node.diagnostics.message == "running, deadline missed"
    loop.run(3)
    assert (node.late_steps, node.missed_steps) == (1, 4) and node.stale_stops == 0


def test_stale_cmd_vel_zeroes_the_command(harness, sim_clock):
    node = make(harness, cmd_timeout=0.1)
    loop = Loop(harness, sim_clock, node)
    loop.run(50)
    steps = [loop.step(cmd=None) for _ in range(15)]
    zero_from = next(k for k, u in enumerate(steps) if u == (0.0, 0.0))
    assert (zero_from + 1) * DT <= 0.1 + DT + 1e-9 and zero_from >= 8
    assert node.diagnostics.message == "cmd_vel stale"
    assert loop.step() != (0.0, 0.0)


def test_a_zero_cmd_vel_brakes_then_zeroes_and_resets_at_rest_until_a_new_command(harness, sim_clock):
    node = make(harness)
    assert node.p.standstill == "zero"                       # the default
    loop = Loop(harness, sim_clock, node)
    loop.run(150)                                            # moving at 0.5 m/s, 0.3 rad/s
    braking = loop.run(5, cmd=(0.0, 0.0))
    assert all(u != (0.0, 0.0) for u in braking)             # still moving: braked in closed loop
    us = loop.run(300, cmd=(0.0, 0.0))
    k = next(i for i, u in enumerate(us) if u == (0.0, 0.0))
    assert all(u == (0.0, 0.0) for u in us[k:])              # at rest: exactly zero from then on
    assert abs(loop.plant.v) < 0.02 and abs(loop.plant.omega) < 0.05
    assert node.controller.disturbance == (0.0, 0.0)         # observers reset, not drifting
    assert node.diagnostics.message == "standstill"
    moving = loop.run(100)                                   # a new command: running again
    assert all(u != (0.0, 0.0) for u in moving) and loop.plant.v == pytest.approx(0.5, abs=0.05)
    assert node.diagnostics.message == "running"


def test_standstill_hold_keeps_controlling_at_rest(harness, sim_clock):
    node = make(harness, standstill="hold")
    loop = Loop(harness, sim_clock, node)
    loop.run(150)
    us = loop.run(300, cmd=(0.0, 0.0))
    assert abs(loop.plant.v) < 0.02
    assert all(u != (0.0, 0.0) for u in us)                  # the loop stays closed
    assert node.diagnostics.message == "running"
    refused = node.set_parameters([Parameter("standstill", value="brake")])[0]
    assert not refused.successful and "standstill" in refused.reason


def test_non_finite_inputs_are_ignored_and_counted(harness, sim_clock):
    node = make(harness)
    loop = Loop(harness, sim_clock, node)
    loop.run(20)
    loop.odom_pub.publish(odometry(v=math.nan))
    loop.cmd_pub.publish(twist(math.inf, 0.0))
    assert harness.spin_until(lambda: node.rejects.total == 2, 2.0)
    assert node.rejects.counts == {"odom": 1, "cmd_vel": 1}
    u = loop.run(5)
    assert all(math.isfinite(x) and x != 0.0 for pair in u for x in pair)
    assert node.controller.rejected_steps == 0


def test_params_file_with_shared_section_reaches_the_node(harness, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(textwrap.dedent("""
        /**:
          ros__parameters:
            use_sim_time: true
            odom_timeout: 0.3
        controller_node:
          ros__parameters:
            output_mode: speed
            speed_max: 0.8
            gains_file: config/gains/v_psma.yaml
            linear: {k1: 150}
    """))
    node = harness.add(ControllerNode(context=harness.context,
                                      cli_args=["--ros-args", "--params-file", str(f)]))
    assert node.get_parameter("use_sim_time").value is True
    assert node.p.odom_timeout == 0.3 and node.odom_watch.timeout == 0.3
    assert node.config.output_mode == "speed" and node.controller.limit == 0.8
    # the gains file wins over a gain given as a parameter; the parameter shows what is in use
    assert node.controller.linear.gains == load_gains_file(GAINS / "v_psma.yaml")[0]
    assert node.get_parameter("linear.k1").value == pytest.approx(331.72)


def test_the_default_params_file_starts_the_node_in_voltage_mode(harness):
    node = harness.add(ControllerNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(ROOT / "config" / "params.yaml")]))
    assert node.config.output_mode == "voltage"
    assert node.p.rate_hz == 100.0 and node.p.odom_timeout == 0.2
    # The default gains are the package's best: the simulation-tuned set named in params.yaml.
    assert (node.controller.linear.gains, node.controller.angular.gains) == \
        load_gains_file(GAINS / "v_spsma_sim.yaml")


def test_sigint_sends_a_final_zero_command_and_exits_0(harness):
    got = harness.collect(Float64MultiArray, "track_cmd", MONITOR_QOS)
    odom_pub = harness.node.create_publisher(Odometry, "odom", STATE_PUB_QOS)
    cmd_pub = harness.node.create_publisher(TwistStamped, "cmd_vel", COMMAND_QOS)
    plant = TrackPlant()

    def feed():
        if got:
            plant.step(*got[-1].data, 0.02)
        odom_pub.publish(plant.odometry())
        cmd_pub.publish(twist(0.5, 0.0))
    harness.node.create_timer(0.02, feed)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "crawler_sm_adrc.nodes.controller_node", "--ros-args",
         "--params-file", str(ROOT / "config" / "params.yaml")],
        env=env, cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert harness.spin_until(lambda: sum(1 for m in got if any(m.data)) > 20, 30.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(guard(10)) == 0
        # its last messages arrive when this process gets to them: waited for, not read at once
        assert harness.spin_until(lambda: list(got[-1].data) == [0.0, 0.0], 10.0), got[-1].data
        assert "final zero track_cmd sent" in proc.stdout.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_params_yaml_documents_every_parameter_with_the_real_defaults(harness):
    node = harness.add(ControllerNode(context=harness.context))
    assert undocumented_parameters(node) == []
