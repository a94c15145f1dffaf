"""The simulated M8 board against the bridge: in one process on a virtual bus (stepped by an
injected clock, deterministic), with the real plant, and across two processes through a
python-can-remote server standing in for vcan."""

import json
import os
import subprocess
import sys
import threading
import time

import can
import pytest

from can_support import DBC, MAPPING, FakeClock, FirstOrderTracks
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams, Level
from crawler_sm_adrc.canbus.bus import BusSupervisor, run_tx_loop
from crawler_sm_adrc.canbus.codec import M8Codec
from crawler_sm_adrc.canbus.sim_board import BoardFaults, SimBoard
from crawler_sm_adrc.core.params import validate
from machine_speed import guard


class Loop:
    """Bridge and board on one virtual bus, both driven by one fake clock in 10 ms steps."""

    def __init__(self, bus_pair, plant=None, faults=BoardFaults(), **params):
        self.clock = FakeClock()
        self.bridge_bus, self.board_bus = bus_pair
        self.core = BridgeCore(M8Codec(DBC, MAPPING),
                               validate(BridgeParams, {"tx_rate_hz": 100.0, **params}), self.clock)
        self.core.bus_up()
        self.plant = plant or FirstOrderTracks()
        self.board = SimBoard(self.board_bus, M8Codec(DBC, MAPPING), self.plant, faults=faults,
                              clock=self.clock)
        self.commanding = True

    def run(self, seconds, cmd=(5.0, 5.0)):
        for _ in range(round(seconds / 0.01)):
            self.clock.advance(0.01)
            if self.commanding:
                self.core.on_track_cmd(list(cmd))
                self.bridge_bus.send(self.core.next_command())
            while (m := self.board_bus.recv(0)) is not None:
                self.board.handle(m)
            self.board.tick()
            while (m := self.bridge_bus.recv(0)) is not None:
                self.core.on_frame(m)

    def board_diag(self):
        return self.core.diagnostics()[1]


@pytest.fixture
def loop(bus_pair):
    return Loop(bus_pair)


def test_commands_drive_the_plant_and_feedback_comes_back(loop):
    loop.run(2.0, cmd=(4.0, 6.0))
    assert loop.board.received == 200 and not loop.board.rejected
    assert loop.board.u == (4.0, 6.0)
    fb = loop.core.feedback()
    assert fb["left"].speed == pytest.approx(loop.plant.v_left, abs=2e-4)     # 1 rpm resolution
    assert fb["right"].speed == pytest.approx(loop.plant.v_right, abs=2e-4)
    assert fb["left"].current == pytest.approx(loop.plant.i_left, abs=0.05)
    # frames at the board's rate: 100 Hz per side, 10 Hz status
    assert loop.core.counters.rx == pytest.approx(2 * 200 + 20, abs=3)
    o = loop.core.odometry()
    assert (o.x, o.y, o.theta) == (pytest.approx(loop.plant.x, abs=0.01), pytest.approx(loop.plant.y, abs=0.01),
                                   pytest.approx(loop.plant.theta, abs=0.01))
    assert loop.board_diag().level is Level.OK


def test_board_watchdog_zeroes_and_reports_command_timeout(loop):
    loop.run(0.5)
    loop.commanding = False
    loop.run(0.5)
    assert loop.board.u == (0.0, 0.0)
    d = loop.board_diag()
    assert d.level is Level.ERROR and "command_timeout" in d.message
    loop.commanding = True
    loop.run(0.2)
    assert loop.board.u == (5.0, 5.0) and loop.board_diag().level is Level.OK


def test_board_rejects_the_wrong_mode(bus_pair):
    loop = Loop(bus_pair, output_mode="speed")       # plant takes volts
    loop.run(0.5, cmd=(0.5, 0.5))
    assert loop.board.u == (0.0, 0.0)
    assert "mode_rejected" in loop.board_diag().message


def test_bridge_estop_stops_the_plant(loop):
    loop.run(0.5)
    assert loop.plant.v_left > 0.3
    loop.core.set_estop(True)
    loop.run(1.0)
    assert loop.board.u == (0.0, 0.0) and abs(loop.plant.v_left) < 1e-3


def test_dropped_frames(bus_pair):
    loop = Loop(bus_pair, faults=BoardFaults(drop_fraction=0.3, seed=4))
    loop.run(5.0)
    b = loop.board
    attempts = b.sent + b.dropped
    assert b.dropped / attempts == pytest.approx(0.3, abs=0.04)
    assert loop.core.counters.rx == b.sent              # what was sent arrived, nothing rejected
    assert not loop.core.counters.dropped


def test_bad_checksums_are_counted_exactly(bus_pair):
    loop = Loop(bus_pair, faults=BoardFaults(bad_checksum_fraction=0.2, seed=5))
    loop.run(3.0)
    b, c = loop.board, loop.core.counters
    assert 0.1 * b.sent < b.corrupted < 0.3 * b.sent
    assert c.dropped["bad_checksum"] == b.corrupted and c.rx == b.sent - b.corrupted
    assert loop.core.diagnostics()[0].level is Level.WARN


def test_fault_bits_reach_the_diagnostics(bus_pair):
    loop = Loop(bus_pair, faults=BoardFaults(left_faults=0b10, status_faults=0b100))
    loop.run(0.5)
    d = loop.board_diag()
    assert d.level is Level.ERROR
    assert "left driver fault: overtemperature" in d.message and "low_battery" in d.message
    assert d.values["left_faults"] == "0x2" and d.values["board_faults"] == "0x4"


def test_silence_is_feedback_lost_then_recovers(bus_pair):
    loop = Loop(bus_pair, faults=BoardFaults(silence_start=0.5, silence_duration=0.4))
    loop.run(0.5)
    assert loop.board_diag().level is Level.OK
    loop.run(0.2)
    d = loop.board_diag()
    assert d.level is Level.ERROR and "feedback lost" in d.message and not loop.core.odometry().valid
    loop.run(0.3)
    assert loop.board_diag().level is Level.OK and loop.board.silenced > 0


def test_with_the_real_plant(bus_pair):
    from crawler_sm_adrc.core.plant import CrawlerPlant
    plant = CrawlerPlant(dt=0.01)
    loop = Loop(bus_pair, plant=plant)
    loop.run(3.0, cmd=(5.0, 5.0))
    fb = loop.core.feedback()
    assert 0.2 < fb["left"].speed < 1.0 and fb["left"].speed == pytest.approx(plant.v_left, abs=2e-4)
    assert fb["left"].current == pytest.approx(float(plant.i_left), abs=0.05)
    o = loop.core.odometry()
    assert o.x == pytest.approx(plant.x, rel=0.02, abs=0.01) and abs(o.y) < 0.01


def test_board_thread_and_bridge_threads_in_real_time(channel):
    """The node's threads as they will run: TX loop + Notifier on the bridge side, board thread."""
    params = validate(BridgeParams, dict(interface="virtual", channel=channel, tx_rate_hz=50.0))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor.from_params(core)
    board_bus = can.Bus(interface="virtual", channel=channel)
    plant = FirstOrderTracks()
    board = SimBoard(board_bus, M8Codec(DBC, MAPPING), plant).start()
    stop = threading.Event()
    tx = threading.Thread(target=run_tx_loop, args=(core, sup, stop))
    tx.start()
    try:
        t_end = time.monotonic() + 1.5
        while time.monotonic() < t_end:
            core.on_track_cmd([5.0, 5.0])
            time.sleep(0.02)
        x = plant.x
        fb = core.feedback()
        # driving toward 0.5 m/s at 5 V (there once the threads keep up; the board's own
        # command timeout slows it whenever a busy machine stalls the TX thread past it)
        assert 0.0 < fb["left"].speed <= 0.5 + 0.01
        # where the plant was when it last reported (behind it by the feedback's age), less
        # the feedback gaps over which odometry pauses: this machine's scheduling, counted
        lag = 0.5 * (fb["left"].age + core.odom_paused)
        assert x - lag - 0.03 <= core.odometry().x <= x + 0.03, (fb["left"].age, core.odom_paused)
    finally:
        stop.set()
        tx.join(guard(5))
        time.sleep(0.05)
        board.stop()
        board_bus.shutdown()
    assert board.u == (0.0, 0.0)          # the last frames the board took were zero commands
    assert board.received == core.counters.tx > 0 and not board.rejected   # every frame sent


def test_board_and_bridge_in_two_processes_via_can_remote(can_remote_server):
    url = can_remote_server
    params = validate(BridgeParams, dict(interface="remote", channel=url, tx_rate_hz=50.0))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor.from_params(core)
    stop = threading.Event()
    tx = threading.Thread(target=run_tx_loop, args=(core, sup, stop))
    tx.start()
    proc = None
    try:
        deadline = time.monotonic() + guard(10)
        while not core.bus_ok:
            assert time.monotonic() < deadline, core.bus_error
            time.sleep(0.01)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
        proc = subprocess.Popen(
            [sys.executable, "-m", "crawler_sm_adrc.canbus.sim_board", "--interface", "remote",
             "--channel", url, "--dbc", str(DBC), "--mapping", str(MAPPING), "--duration", "3",
             "--bad-checksum", "0.1", "--seed", "3"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        while proc.poll() is None:
            core.on_track_cmd([5.0, 5.0])
            time.sleep(0.02)
        out, err = proc.communicate(timeout=guard(10))
        assert proc.returncode == 0, err
        board = json.loads(out.strip().splitlines()[-1])
        time.sleep(0.3)                   # frames still on their way through the server
    finally:
        stop.set()
        tx.join(guard(5))
        if proc is not None and proc.poll() is None:
            proc.kill()
    c = core.counters
    assert board["received"] >= 100 and not board["rejected"]
    assert c.dropped["bad_checksum"] == board["corrupted"] > 0
    assert c.rx == board["sent"] - board["corrupted"]
    o = core.odometry(time.monotonic())
    assert board["x"] > 0.5
    # the same within 3 %, but for the feedback gaps (a board process stalled over
    # feedback_timeout by this machine's load), over which odometry pauses and says so
    assert o.x <= board["x"] * 1.03 + 0.02
    assert o.x >= board["x"] * 0.97 - 0.02 - 0.6 * core.odom_paused, core.odom_paused
