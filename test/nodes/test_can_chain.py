"""The whole chain through CAN: controller -> track_cmd -> can_bridge_node -> frames -> M8 board ->
feedback -> joint_states/wheel_odom. In one process on a python-can ``virtual`` bus (the SIL's CAN
mode against the direct SIL run), and across processes (the bridge and ``m8_sim_board`` as
separate programs on a python-can-remote server bound to 127.0.0.1, the stand-in for vcan)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

import can_support
from crawler_sm_adrc.canbus.codec import CommandFrame, FeedbackFrame, M8Codec, StatusFrame
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.nodes.base import labelled_array
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, STATE_PUB_QOS
from crawler_sm_adrc.sil.run import run_sil
from machine_speed import guard

ROOT = Path(__file__).resolve().parents[2]
DBC, MAPPING = ROOT / "config" / "m8.dbc", ROOT / "config" / "m8_mapping.yaml"
GAINS = config_path("gains", "u_psma.yaml")
# Lock-step waits this long (wall) for the controller before stepping on: a busy machine can
# stall one process past sim_node's 0.5 s default, and these runs must repeat exactly.
PATIENT = {"sim_node": {"lockstep_timeout": 30.0}}
# The hang guard: timed out after this long without a sim step (no cap on the whole run).
STALL = dict(timeout=None, stall_timeout=60.0)
SHORT = simulate.SimConfig(t_max=3.0)

# Stated tolerance of the CAN chain against the direct SIL run (same YAML, seeds, gains): the
# board applies each command in the same control period as sim_node alone would, so the only
# difference is the DBC's resolution (0.002 V per setpoint). Measured on the U path: true
# trajectories 8 um apart at most, metrics equal to 1e-6 m.
PATH_TOL = 0.001      # m, largest distance between the two true trajectories at equal times
METRIC_TOL = 0.001    # m (distance metrics) and rad (max yaw)
DIST_KEYS = ("max_lateral", "mean_lateral", "max_longitudinal", "mean_longitudinal",
             "max_position", "mean_position", "std_position")


def test_the_u_run_through_can_follows_the_direct_sil_run():
    r = run_sil("u", gains_file=GAINS, seed=1, **STALL, can=True, node_overrides=PATIENT)
    d = run_sil("u", gains_file=GAINS, seed=1, **STALL, node_overrides=PATIENT)
    assert r.done and d.done and not r.timed_out and r.lockstep_timeouts == 0
    assert r.progress[-1] > r.path.length - 0.1
    n = min(len(r.t), len(d.t))
    assert n > 2000 and abs(len(r.t) - len(d.t)) <= 2
    gr, gd = r.topics["ground_truth"], d.topics["ground_truth"]
    gap = np.hypot(gr["x"][:n] - gd["x"][:n], gr["y"][:n] - gd["y"][:n])
    assert gap.max() <= PATH_TOL, gap.max()
    for k in (*DIST_KEYS, "max_yaw"):
        assert abs(r.metrics["whole"][k] - d.metrics["whole"][k]) <= METRIC_TOL, k
    # every control period went through exactly one frame each way, none lost or refused
    c = r.can
    assert c["tx"] == r.steps + 1 or c["tx"] == r.steps, (c["tx"], r.steps)
    assert c["board"]["rejected"] == 0 and c["dropped"] == 0 and c["unknown"] == 0
    assert c["tx_failed"] == 0 and c["bus_faults"] == 0 and c["cmd_clamped"] == 0
    assert c["rx"] >= 2 * (r.steps - 1)
    # the board applied what the controller commanded, to the DBC's resolution, one for one
    mi, tc = r.topics["motor_input"], r.topics["track_cmd"]
    m = min(len(mi["t"]), len(tc["t"]))
    assert m >= r.steps - 1
    for side in ("left", "right"):
        np.testing.assert_allclose(mi[side][:m], tc[side][:m], atol=0.001 + 1e-9)
    assert np.max(np.abs(tc["left"])) > 1.0
    # feedback came back: the bridge's track speeds and dead reckoning follow the sim's own
    js = r.topics["joint_states"]
    assert len(js["t"]) >= r.steps - 5 and np.max(js["v_left"]) > 0.3
    wo, so = r.topics["wheel_odom"], r.topics["sim_wheel_odom"]
    k = min(len(wo["t"]), len(so["t"]))
    drift = np.hypot(wo["x"][:k] - so["x"][:k], wo["y"][:k] - so["y"][:k])
    # Both integrate the same encoder readings over the same sim times (the board stamps each
    # frame with its reading's time, and the bridge integrates over those stamps however late
    # its receive thread decodes them): what differs is the DBC's speed resolution, 3.7 mm here
    # loaded or not. Over decode times, a busy CPU made this 20 cm.
    assert drift.max() < 0.01, drift.max()


def test_can_runs_repeat_exactly():
    a = run_sil("v", gains_file=GAINS, seed=4, **STALL, sim_config=SHORT, can=True,
                node_overrides=PATIENT)
    b = run_sil("v", gains_file=GAINS, seed=4, **STALL, sim_config=SHORT, can=True,
                node_overrides=PATIENT)
    assert a.can["channel"] != b.can["channel"]          # a private bus per run
    n = min(len(a.t), len(b.t))
    assert n > 250 and a.lockstep_timeouts == b.lockstep_timeouts == 0
    for key in ("x", "y", "theta"):
        np.testing.assert_allclose(a.topics["ground_truth"][key][:n], b.topics["ground_truth"][key][:n],
                                   atol=1e-9)


# ----------------------------------------------------------------------------------------------
# Across processes: a python-can-remote server on 127.0.0.1 (as test/canbus/conftest.py does)

@pytest.fixture
def can_remote_server():
    """``ws://127.0.0.1:<port>/``: every client gets a virtual bus on one channel of the server."""
    with can_support.can_remote_server() as url:
        yield url


class Sniffer:
    """A third participant on the remote bus: every frame, decoded as the bridge would."""

    def __init__(self, url: str):
        self.bus = can.Bus(interface="remote", channel=url)
        self.codec = M8Codec(DBC, MAPPING)
        self.commands: list[CommandFrame] = []
        self.feedback = self.status = 0
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.05)

    def _on(self, msg):
        ev = self.codec.decode(msg)
        if isinstance(ev, CommandFrame):
            self.commands.append(ev)
        elif isinstance(ev, FeedbackFrame):
            self.feedback += 1
        elif isinstance(ev, StatusFrame):
            self.status += 1

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


def _stop(proc, sig=signal.SIGTERM, timeout=60.0):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(guard(timeout))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_bridge_and_board_as_separate_processes_frames_both_ways(harness, can_remote_server, sig):
    url = can_remote_server
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    board = subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.canbus.sim_board",
                              "--interface", "remote", "--channel", url],
                             env=env, cwd="/", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    node = subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.nodes.can_bridge_node", "--ros-args",
                             "--params-file", str(ROOT / "config" / "params.yaml"),
                             # node-qualified: the file's own section beats a plain -p
                             "-p", "can_bridge_node:interface:=remote",
                             "-p", f"can_bridge_node:channel:={url}", "-p", "can_bridge_node:bitrate:=0"],
                            env=env, cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    sniffer = Sniffer(url)
    try:
        pub = harness.node.create_publisher(Float64MultiArray, "track_cmd", COMMAND_QOS)
        joints = harness.collect(JointState, "joint_states", STATE_PUB_QOS)
        harness.node.create_timer(0.02, lambda: pub.publish(labelled_array(("left", "right"), (8.0, 4.0))))
        # the board's plant turns (left faster), its feedback comes back as joint_states
        live = lambda: [f for f in sniffer.commands if f.enable]   # noqa: E731
        # The sniffer is a third client of the server: its frames come when its own thread gets
        # them, so it is waited for (what it must see), never read at an instant.
        assert harness.spin_until(lambda: joints and joints[-1].velocity[0] > 0.3 and len(live()) > 20
                                  and sniffer.feedback > 40 and sniffer.status > 2, 120.0), \
            node.stdout.read1().decode() if node.poll() is not None else \
            f"joint_states {len(joints)}, sniffer {len(live())} live, {sniffer.feedback} feedback, " \
            f"{sniffer.status} status"
        js = joints[-1]
        assert js.velocity[0] > js.velocity[1] > 0.0 and js.effort[0] > 0.0
        last = live()[-1]
        assert (round(last.left, 3), round(last.right, 3)) == (8.0, 4.0)
        assert _stop(node, sig) == 0
        # the bridge has exited: its last frames (3 zeros) are on their way to the sniffer
        zero = lambda f: (f.left, f.right, f.enable) == (0.0, 0.0, False)   # noqa: E731
        deadline = time.monotonic() + guard(60.0)
        while not all(zero(f) for f in sniffer.commands[-3:]) and time.monotonic() < deadline:
            time.sleep(0.05)
        last = sniffer.commands[-3:]
        assert len(last) == 3 and all(zero(f) for f in last), last
        assert "bus closed after 3 zero command frames" in node.stdout.read().decode()
        assert _stop(board) == 0
        summary = json.loads(board.stdout.read().decode().strip().splitlines()[-1])
        assert summary["received"] > 20 and not summary["rejected"] and summary["x"] > 0.1
    finally:
        sniffer.close()
        _stop(node, signal.SIGKILL)
        _stop(board, signal.SIGKILL)


def test_crawler_bringup_runs_the_can_chain_with_remaps(harness):
    """The SIL through CAN without crawler_sm_adrc.sil: the four nodes in one crawler_bringup process,
    sim_node remapped onto the board (docs/can_bridge_node.md), the bridge's simulated board."""
    from nav_msgs.msg import Odometry

    truth = harness.collect(Odometry, "ground_truth", STATE_PUB_QOS)
    joints = harness.collect(JointState, "joint_states", STATE_PUB_QOS)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "crawler_sm_adrc.tools.bringup", "--nodes", "sim,guidance,controller,can_bridge",
         "--executor", "events", "--ros-args",
         "-r", "sim_node:track_cmd:=m8_board/motor_input", "-r", "sim_node:joint_states:=m8_board/encoders",
         "-r", "sim_node:wheel_odom:=sim/wheel_odom",
         "-p", "can_bridge_node:interface:=virtual", "-p", f"can_bridge_node:channel:=bringup-{uuid.uuid4().hex}",
         "-p", "can_bridge_node:bitrate:=0", "-p", "can_bridge_node:sim_board:=true",
         "-p", "guidance_node:path_file:=config/paths/u_path.csv"],
        env=env, cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert harness.spin_until(lambda: truth and truth[-1].pose.pose.position.x > 0.5 and len(joints) > 50,
                                  120.0), proc.stdout.read1().decode() if proc.poll() is not None else "stalled"
        info = harness.node.get_publishers_info_by_topic("/joint_states")
        assert [i.node_name for i in info] == ["can_bridge_node"]       # sim_node's went to the board
        assert max(j.velocity[0] for j in joints) > 0.2
        assert _stop(proc, signal.SIGINT) == 0
        out = proc.stdout.read().decode()
        assert "bus closed after 3 zero command frames" in out and "final zero track_cmd sent" in out
    finally:
        _stop(proc, signal.SIGKILL)
