"""can_bridge_node in-process over real DDS, its frames observed ON THE BUS by a second
participant (another python-can ``virtual`` Bus on the node's channel): steady TX, watchdog,
estop, bad track_cmd, feedback to joint_states/wheel_odom/diagnostics, faults through a Bus
wrapper, an absent interface, parameters, a mapping the DBC refutes, shutdown zeros."""

from __future__ import annotations

import threading
import time
import uuid
from pathlib import Path

import can
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from can_support import FaultyBus
from conftest import undocumented_parameters
from crawler_sm_adrc.canbus.codec import CommandFrame, M8Codec
from crawler_sm_adrc.canbus.sim_board import SimBoard
from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams
from crawler_sm_adrc.nodes.base import labelled_array
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, STATE_PUB_QOS
from crawler_sm_adrc.nodes import can_bridge_node as M
from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode

ROOT = Path(__file__).resolve().parents[2]
DBC, MAPPING = ROOT / "config" / "m8.dbc", ROOT / "config" / "m8_mapping.yaml"
TX_HZ, CMD_TIMEOUT = 50.0, 0.2
PERIOD = 1.0 / TX_HZ


class Observer:
    """A second participant on the bus: every command frame it sees, with its arrival time."""

    def __init__(self, channel: str):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.codec = M8Codec(DBC, MAPPING)
        self.frames: list[tuple[float, CommandFrame]] = []
        self.other = 0
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.02)

    def _on(self, msg):
        ev = self.codec.decode(msg)
        if isinstance(ev, CommandFrame):
            self.frames.append((time.monotonic(), ev))
        else:
            self.other += 1

    def since(self, t: float) -> list[CommandFrame]:
        return [f for at, f in list(self.frames) if at >= t]

    def live(self, t: float, value=(3.0, 4.0)) -> list[CommandFrame]:
        return [f for f in self.since(t) if f.enable and (round(f.left, 3), round(f.right, 3)) == value]

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


def is_zero(f: CommandFrame) -> bool:
    return (f.left, f.right, f.enable) == (0.0, 0.0, False)


class Adapter:
    """The node's ``open_bus``: a new FaultyBus per open, OSError while unplugged."""

    def __init__(self, channel: str, unplugged: bool = False):
        self.channel, self.unplugged, self.attempts, self.buses = channel, unplugged, 0, []

    def __call__(self):
        self.attempts += 1
        if self.unplugged:
            raise OSError(19, "No such device")
        self.buses.append(FaultyBus(self.channel))
        return self.buses[-1]


@pytest.fixture
def channel():
    return f"bridge-{uuid.uuid4().hex}"


@pytest.fixture
def observer(channel):
    obs = Observer(channel)
    yield obs
    obs.close()


class Rig:
    """The node, its observer, a track_cmd publisher and the node's /diagnostics."""

    def __init__(self, harness, channel, observer, open_bus=None, **params):
        values = {**dict(interface="virtual", channel=channel, tx_rate_hz=TX_HZ, cmd_timeout=CMD_TIMEOUT,
                         reconnect_min=0.05, reconnect_max=0.2), **params}
        self.h, self.obs = harness, observer
        self.node = harness.add(CanBridgeNode(
            context=harness.context, open_bus=open_bus,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))
        self.pub = harness.node.create_publisher(Float64MultiArray, "track_cmd", COMMAND_QOS)
        self.diag = harness.collect(DiagnosticArray, "/diagnostics", 50)
        self.joints = harness.collect(JointState, "joint_states", STATE_PUB_QOS)
        self.odom = harness.collect(Odometry, "wheel_odom", STATE_PUB_QOS)
        assert harness.spin_until(lambda: self.pub.get_subscription_count() > 0)
        if open_bus is None and values["interface"] == "virtual":
            # The bridge opens its bus in its TX thread: frames sent before that are never seen.
            assert harness.spin_until(lambda: self.node.core.bus_ok, 5.0)

    def send(self, left=3.0, right=4.0, labels=("left", "right")):
        self.pub.publish(labelled_array(labels, (left, right)))

    def feed(self, seconds: float, value=(3.0, 4.0), rate=TX_HZ) -> float:
        """track_cmd at ``rate`` for ``seconds`` (spinning); the time of the last publish."""
        end, last = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            self.send(*value)
            last = time.monotonic()
            self.h.spin_for(1.0 / rate)
        return last

    def status(self, since: int = 0) -> DiagnosticStatus | None:
        for msg in reversed(self.diag[since:]):
            for s in msg.status:
                if s.name == "can_bridge_node":
                    return s
        return None

    def wait_status(self, level: int, text: str = "", timeout: float = 5.0,
                    since: int | None = None) -> DiagnosticStatus:
        """The node's latest status published (after message ``since``, default: now) with
        ``level`` and ``text`` in its message."""
        mark = len(self.diag) if since is None else since
        self.node._publish_diagnostics()      # now, not at the next 1 Hz tick

        def ok():
            s = self.status(mark)
            return s is not None and s.level == level and text in s.message
        assert self.h.spin_until(ok, timeout), (level, text, self.status(mark))
        return self.status(mark)

    def estop(self, on: bool):
        return self.h.call(SetBool, "can_bridge_node/estop", SetBool.Request(data=on))


def next_status(rig: Rig, since: int, level, text: str, timeout: float = 2.0) -> DiagnosticStatus:
    """The first status after message ``since`` with ``level`` and ``text`` (no refresh: a fault
    the node recovers from quickly must have been published on its own)."""
    def find():
        for msg in rig.diag[since:]:
            for s in msg.status:
                if s.name == "can_bridge_node" and s.level == level and text in s.message:
                    return s
        return None
    assert rig.h.spin_until(lambda: find() is not None, timeout), (level, text, rig.status(since))
    return find()


def values(status: DiagnosticStatus) -> dict[str, str]:
    """Key values as text."""
    return {kv.key: kv.value for kv in status.values}


class Decisions:
    """The node's own account of its command frames, in the order sent, on its own clock: the
    core clock when each frame was made, the TX grid's next point and the periods skipped so far
    right after it, and the frame; and each accepted track_cmd's arrival on that clock. Nothing
    here depends on how fast the machine is: it is what the node decided and when, by its clock."""

    def __init__(self, node):
        core = node.core
        self.frames: list[tuple[float, float | None, int, CommandFrame]] = []
        self.arrivals: list[float] = []
        codec = M8Codec(DBC, MAPPING)
        next_command, on_track_cmd = core.next_command, core.on_track_cmd

        def record_frame(now=None):
            now = core.clock() if now is None else now
            msg = next_command(now)
            self.frames.append((now, node.tx_grid.next_time, node.tx_grid.skipped, codec.decode(msg)))
            return msg

        def record_arrival(values, now=None):
            now = core.clock() if now is None else now
            ok = on_track_cmd(values, now)
            if ok:
                self.arrivals.append(now)
            return ok

        with node._tx_lock:                   # between two frames: the log starts at a frame
            self.offset = core.counters.tx    # frames sent before the log (bus index of frame 0)
            core.next_command, core.on_track_cmd = record_frame, record_arrival


def assert_on_the_grid(frames) -> None:
    """Consecutive frames sent on the TX grid: each one period after the last, or after the
    periods counted as skipped; none made before it was due, none more than the two catch-up
    periods after its own point (later than that, the grid skips ahead instead)."""
    for (t0, n0, k0, _), (t1, n1, k1, _) in zip(frames, frames[1:]):
        assert n1 - n0 == pytest.approx(PERIOD * (1 + k1 - k0), abs=1e-9), (t0, n0, t1, n1)
        assert n0 - 1e-9 <= t1 < n1 + 2 * PERIOD, (n0, t1, n1)


def test_steady_rate_and_watchdog_on_the_bus(harness, channel, observer):
    rig = Rig(harness, channel, observer)
    log = Decisions(rig.node)
    assert harness.spin_until(lambda: len(log.frames) >= 20, 10.0)   # no track_cmd yet
    idle = list(log.frames)
    assert all(is_zero(f) for *_, f in idle)
    assert_on_the_grid(idle)                  # zero frames at tx_rate_hz on the node's own clock
    # A track_cmd is sent on arrival, not at the next grid tick: by the callback that received
    # it, before it returns, or (the TX thread holding the bus just then) by the TX thread it
    # woke, as its next frame.
    sent = []
    send_now = rig.node._send_now
    rig.node._send_now = lambda: sent.append((send_now(), rig.node.core.counters.tx))
    t0 = time.monotonic()
    rig.send()
    assert harness.spin_until(lambda: sent and rig.obs.live(t0), 10.0)
    here, tx_after = sent[0]
    first_live = next(i for i, (*_, f) in enumerate(log.frames) if f.enable)
    assert log.frames[first_live][0] >= log.arrivals[0] - 1e-3
    assert first_live <= tx_after - log.offset - (1 if here else -1), (here, first_live, tx_after)
    # The watchdog, on the node's clock: after the last track_cmd, every frame is live until
    # cmd_timeout has passed since it arrived, and zero from then on, still on the grid.
    rig.feed(0.5)
    n_fed = len(log.arrivals)

    def zeros_after_timeout():
        a = log.arrivals[-1]
        return len([1 for t, *_ in log.frames if t - a > CMD_TIMEOUT]) >= 10
    assert harness.spin_until(zeros_after_timeout, 10.0)
    assert len(log.arrivals) == n_fed         # no track_cmd since
    last = log.arrivals[-1]
    after = [fr for fr in log.frames if fr[0] >= last + PERIOD]
    assert any(f.enable for *_, f in after)                            # live until the watchdog
    for t, _, _, f in after:
        assert f.enable == (t - last <= CMD_TIMEOUT) and (f.enable or is_zero(f)), (t - last, f)
    zeros = [fr for fr in after if not fr[3].enable]
    assert_on_the_grid(zeros[1:])             # zero from then on, still steady
    # the bus carried exactly what the node decided, in order, none lost
    assert harness.spin_until(lambda: len(observer.frames) >= log.offset + len(log.frames), 10.0)
    seen = [f for _, f in observer.frames][log.offset:log.offset + len(log.frames)]
    assert [(f.counter, f.enable) for f in seen] == [(f.counter, f.enable) for *_, f in log.frames]
    counters = [f.counter for _, f in observer.frames]
    assert all((b - a) % 16 == 1 for a, b in zip(counters, counters[1:]))   # none lost or reordered
    s = rig.wait_status(DiagnosticStatus.STALE, "no feedback from the board yet")
    assert "watchdog: no track_cmd" in values(s)["command"]
    assert 0 <= int(values(s)["tx_periods_skipped"]) <= rig.node.tx_grid.skipped   # counted


def test_estop_latches_zero_and_release_waits_for_a_fresh_track_cmd(harness, channel, observer):
    rig = Rig(harness, channel, observer, cmd_timeout=0.5)
    rig.feed(0.2)
    r = rig.estop(True)
    t_latch = time.monotonic()
    assert r.success and r.message == "estop latched: zero command until released"
    rig.feed(0.3)                                                     # commands keep coming
    latched = observer.since(t_latch + 0.005)
    assert len(latched) >= 10 and all(is_zero(f) for f in latched)
    assert rig.estop(True).message == "estop already latched"
    # WARN on the bus side; the node's level is STALE while no board answers on this bus
    assert "CAN bus: estop latched" in rig.wait_status(DiagnosticStatus.STALE).message
    r = rig.estop(False)
    t_release = time.monotonic()          # last track_cmd < 0.1 s ago: the watchdog is not it
    assert r.success and r.message == "estop released: zero command until a fresh track_cmd arrives"
    assert harness.spin_until(lambda: len(observer.since(t_release)) >= 8, 5.0)
    held = observer.since(t_release)
    assert len(held) >= 8 and all(is_zero(f) for f in held)
    assert rig.estop(False).message == "estop was not latched"
    t_fresh = time.monotonic()
    rig.send()
    assert harness.spin_until(lambda: observer.live(t_fresh), 1.0)


@pytest.mark.parametrize("bad", [
    dict(left=float("nan")), dict(right=float("inf")), dict(labels=("left", "speed")),
])
def test_bad_track_cmd_is_ignored_counted_and_does_not_feed_the_watchdog(harness, channel, observer, bad):
    rig = Rig(harness, channel, observer)
    log = Decisions(rig.node)
    rig.feed(0.1)
    for _ in range(3):
        rig.send(**{"left": 3.0, "right": 4.0, **bad})
        harness.spin_for(0.1)
    # on the node's clock: every frame made cmd_timeout after the last good track_cmd is zero
    last = log.arrivals[-1]
    assert harness.spin_until(lambda: len([1 for t, *_ in log.frames if t - last > CMD_TIMEOUT]) >= 5, 10.0)
    assert log.arrivals[-1] == last                   # the bad ones were not taken
    late = [f for t, *_, f in log.frames if t - last > CMD_TIMEOUT]
    assert late and all(is_zero(f) for f in late)
    assert rig.node.core.counters.cmd_ignored == 3
    v = values(rig.wait_status(DiagnosticStatus.STALE))
    assert v["track_cmd_ignored"] == "3" and v["ignored_track_cmd"] == "3"
    three = Float64MultiArray(data=[1.0, 2.0, 3.0])                   # unlabelled, wrong size
    rig.pub.publish(three)
    assert harness.spin_until(lambda: rig.node.core.counters.cmd_ignored == 4)


def test_feedback_becomes_joint_states_wheel_odom_and_diagnostics(harness, channel, observer):
    rig = Rig(harness, channel, observer)
    plant = CrawlerPlant(PlantParams(), None, 0.01, input_mode="voltage")
    board_bus = can.Bus(interface="virtual", channel=channel)
    board = SimBoard(board_bus, M8Codec(DBC, MAPPING), plant).start()
    try:
        rig.feed(2.0, value=(6.0, 6.0))              # the 1 Hz diagnostics go out meanwhile
        board.stop()                                  # the board goes silent, the plant stops
        # its last frames reach ROS, however late: decoded by the bridge, then published
        assert harness.spin_until(lambda: rig.node.core.counters.rx >= board.sent, 10.0)
        assert harness.spin_until(lambda: rig.joints and rig.node.core.joint_state() is not None
                                  and tuple(rig.joints[-1].velocity)
                                  == tuple(rig.node.core.joint_state().velocity), 10.0)
        assert rig.joints and rig.odom
        js = rig.joints[-1]
        assert list(js.name) == ["left_track", "right_track"]
        v = plant.v_left
        assert v > 0.3
        # one feedback period (10 ms) of acceleration apart at most, plus 1 rpm of resolution
        assert js.velocity[0] == pytest.approx(v, abs=0.03) and js.velocity[1] == pytest.approx(v, abs=0.03)
        assert js.effort[0] == pytest.approx(plant.i_left, abs=3.0) and js.effort[0] > 0.0
        assert js.position[0] > 0.2
        o = rig.odom[-1]
        assert o.header.frame_id == "odom" and o.child_frame_id == "base_link"
        # where the plant stopped, less the feedback gaps over which odometry pauses (counted)
        paused = rig.node.core.odom_paused
        assert plant.x - 0.05 - 1.0 * paused <= o.pose.pose.position.x <= plant.x + 0.05, paused
        assert abs(o.pose.pose.position.y) < 0.01 and o.twist.twist.linear.x == pytest.approx(v, abs=0.03)
        ok = [st for m in rig.diag for st in m.status
              if st.name == "can_bridge_node" and st.level == DiagnosticStatus.OK]
        assert ok and "CAN bus up, board feedback fresh" in ok[-1].message, rig.status()
        kv = values(ok[-1])
        assert float(kv["battery_voltage"]) == pytest.approx(48.0, abs=2.0)
        # rates: what this machine's threads achieved; the counts are the guarantee
        assert float(kv["rx_rate_hz"]) > 0 and float(kv["tx_rate_hz"]) > 0
        assert kv["dropped_frames"] == "0" and kv["unknown_frames"] == "0"
        s = rig.wait_status(DiagnosticStatus.ERROR, "feedback lost")
        assert s.message.startswith("M8 board:")
        n = len(rig.joints)
        harness.spin_for(0.2)
        assert len(rig.joints) == n                                   # nothing new to publish
    finally:
        board.stop()
        board_bus.shutdown()


def test_foreign_and_malformed_frames_are_counted_never_fatal(harness, channel, observer):
    rig = Rig(harness, channel, observer)
    junk = can.Bus(interface="virtual", channel=channel)
    codec = M8Codec(DBC, MAPPING)
    try:
        good = codec.encode_feedback("left", 0.1, 1.0, 0, 0)
        frames = [can.Message(arbitration_id=0x123, data=b"\x01\x02"),           # unknown id
                  can.Message(arbitration_id=good.arbitration_id, data=good.data[:5], is_extended_id=False),
                  can.Message(arbitration_id=good.arbitration_id, is_extended_id=False,
                              data=bytes(good.data[:7]) + bytes([good.data[7] ^ 0xFF])),   # checksum
                  can.Message(arbitration_id=0x7FF, is_remote_frame=True)]
        for f in frames * 5:
            junk.send(f)
        assert harness.spin_until(lambda: rig.node.core.counters.unknown >= 10
                                  and rig.node.core.counters.dropped_total() >= 10, 5.0)
        c = rig.node.core.counters
        assert c.dropped["wrong_dlc"] == 5 and c.dropped["bad_checksum"] == 5
        t0 = time.monotonic()
        rig.send()
        assert harness.spin_until(lambda: observer.live(t0), 1.0)    # still forwarding
    finally:
        junk.shutdown()


def test_bus_faults_error_then_recovery_with_zero_until_fresh(harness, channel, observer):
    adapter = Adapter(channel)
    rig = Rig(harness, channel, observer, open_bus=adapter, cmd_timeout=0.6)
    rig.feed(0.2)
    for fault in ("fail_send", "bus_off"):
        unplug = fault == "fail_send"         # the adapter also vanishes while it reopens
        adapter.unplugged = unplug
        rig.send()
        mark = len(rig.diag)
        setattr(adapter.buses[-1], fault, True)
        t_fault = time.monotonic()
        text = "send failed" if fault == "fail_send" else "bus-off"
        s = next_status(rig, mark, DiagnosticStatus.ERROR, text)   # published when it happened
        assert s.message.startswith("CAN bus:") and values(s)["bus_state"].startswith("down")
        if unplug:
            rig.wait_status(DiagnosticStatus.ERROR, "No such device", 2.0)
            assert adapter.attempts >= 2
            adapter.unplugged = False
        assert harness.spin_until(lambda: rig.node.core.bus_ok, 5.0)
        t_up = time.monotonic()
        assert harness.spin_until(lambda: len(observer.since(t_up)) >= 2, 5.0)
        held = observer.since(t_up)
        assert len(held) >= 2 and all(is_zero(f) for f in held), fault
        # zero because the command from before the fault is not fresh, however long the
        # reconnect took on this machine (that rule comes before the watchdog's)
        assert rig.node.core.zero_reason == "waiting for a fresh track_cmd", rig.node.core.zero_reason
        s = rig.wait_status(DiagnosticStatus.STALE)      # bus fine again; no board on this bus
        assert not s.message.startswith("CAN bus") and values(s)["bus_state"] == "up"
        t_fresh = time.monotonic()
        rig.feed(0.2)
        assert len(observer.live(t_fresh)) >= 5, fault
    c = rig.node.core.counters
    assert c.bus_faults == 2 and c.reconnects == 2 and c.tx_failed >= 1


def test_an_absent_interface_is_error_and_retried_without_restarting(harness, channel, observer):
    rig = Rig(harness, "crawlertest0", observer, interface="socketcan")   # no such adapter here
    s = rig.wait_status(DiagnosticStatus.ERROR, "cannot open socketcan bus on channel 'crawlertest0'")
    assert values(s)["supervisor"] == "waiting"
    harness.spin_for(0.3)
    assert rig.node.supervisor.backoff.failures >= 2                   # kept trying
    assert not observer.frames
    # the same, then the adapter appears (a wrapper that refuses to open until plugged in)
    harness.remove(rig.node)
    rig.node.destroy_node()
    adapter = Adapter(channel, unplugged=True)
    rig = Rig(harness, channel, observer, open_bus=adapter)
    rig.wait_status(DiagnosticStatus.ERROR, "No such device")
    adapter.unplugged = False
    rig.wait_status(DiagnosticStatus.STALE, "no feedback from the board yet")
    t0 = time.monotonic()
    rig.feed(0.1)
    assert observer.live(t0)


def test_a_bus_that_cannot_be_opened_is_an_error_on_the_console_throttled(harness, channel, observer,
                                                                         capfd):
    rig = Rig(harness, "crawlertest0", observer, interface="socketcan")   # no such adapter here
    rig.wait_status(DiagnosticStatus.ERROR, "cannot open socketcan bus on channel 'crawlertest0'")
    assert harness.spin_until(lambda: rig.node.supervisor.backoff.failures >= 3, 5.0)
    harness.spin_for(0.3)
    errors = [line for line in capfd.readouterr().err.splitlines() if line.startswith("[ERROR]")]
    assert len(errors) == 1, errors                  # once, then throttled, while it retries
    assert "crawlertest0" in errors[0] and "retrying" in errors[0]


def test_without_a_params_file_the_bridge_clamps_at_the_controllers_limit(harness, channel):
    from crawler_sm_adrc.core.smadrc import ControllerConfig
    node = harness.add(CanBridgeNode(context=harness.context, parameter_overrides=[
        Parameter("interface", value="virtual"), Parameter("channel", value=channel)]))
    assert node.p.max_voltage == ControllerConfig().u_max == 24.0
    assert node.p.max_speed == ControllerConfig().speed_max


def test_params_yaml_documents_every_parameter_with_the_real_defaults(harness):
    node = harness.add(CanBridgeNode(context=harness.context, parameter_overrides=[
        Parameter("interface", value="virtual"), Parameter("channel", value=uuid.uuid4().hex)]))
    assert undocumented_parameters(node) == []


def test_the_default_params_file_configures_the_robot(harness):
    node = harness.add(CanBridgeNode(context=harness.context, cli_args=[
        "--ros-args", "--params-file", str(ROOT / "config" / "params.yaml"),
        "-p", "channel:=crawlertest0"]))       # socketcan: absent here, so it keeps retrying
    p = node.p
    assert (p.interface, p.bitrate, p.output_mode, p.tx_rate_hz, p.cmd_timeout, p.max_voltage) == \
        ("socketcan", 500000, "voltage", 50.0, 0.2, 24.0)
    assert node.node_p.odom_frame == "odom" and not node.node_p.sim_board


def test_parameters_live_read_only_and_refused(harness, channel, observer):
    rig = Rig(harness, channel, observer)
    node = rig.node
    ok = node.set_parameters([Parameter("max_voltage", value=2.5)])[0]
    assert ok.successful
    assert harness.spin_until(lambda: node.core.params.max_voltage == 2.5)
    t0 = time.monotonic()
    rig.feed(0.1)
    assert observer.live(t0, value=(2.5, 2.5)) and node.core.counters.cmd_clamped > 0
    short = node.set_parameters([Parameter("cmd_timeout", value=0.01)])[0]
    assert not short.successful and "shorter than one TX period" in short.reason
    ro = node.set_parameters([Parameter("channel", value="other")])[0]
    assert not ro.successful


def test_a_mapping_naming_a_signal_missing_from_the_dbc_is_refused_at_start(tmp_path, capfd):
    doc = yaml.safe_load(MAPPING.read_text())
    doc["command"]["left"] = "CMD_LeftVolts"
    bad = tmp_path / "mapping.yaml"
    bad.write_text(yaml.safe_dump(doc))
    code = M.main(["can_bridge_node", "--ros-args", "-p", "interface:=virtual",
                   "-p", f"mapping_file:={bad}"])
    err = capfd.readouterr().err
    assert code == 1
    assert "cannot start" in err and "command.left: signal 'CMD_LeftVolts' is not in message 'M8_Command'" in err


def test_shutdown_sends_zero_frames_last(harness, channel, observer):
    rig = Rig(harness, channel, observer)
    stop = threading.Event()

    def spam():                          # track_cmd keeps coming while the node shuts down
        while not stop.is_set():
            rig.node.core.on_track_cmd([3.0, 4.0])
            rig.node._wake.set()
            time.sleep(0.002)
    t = threading.Thread(target=spam)
    t.start()
    try:
        time.sleep(0.2)
        assert rig.node.close() == 3
    finally:
        stop.set()
        t.join()
    time.sleep(0.1)
    frames = [f for _, f in observer.frames]
    assert any(f.enable for f in frames) and all(is_zero(f) for f in frames[-3:])
    assert frames[-4].enable              # the live stream ended only with the shutdown zeros


def test_fold_diagnostics_levels():
    from crawler_sm_adrc.canbus.bridge import DiagnosticData, Level
    ok = DiagnosticData("CAN bus", Level.OK, "sending", {"tx_rate_hz": "50.0"})
    board = DiagnosticData("M8 board", Level.OK, "fresh", {"battery_voltage": "47.5"})
    assert M.fold_diagnostics([ok, board])[:2] == (0, "CAN bus up, board feedback fresh")
    assert M.fold_diagnostics([ok, board])[2] == {"tx_rate_hz": 50.0, "battery_voltage": 47.5}
    stale = DiagnosticData("M8 board", Level.STALE, "no feedback", {})
    down = DiagnosticData("CAN bus", Level.ERROR, "bus-off", {"bus_state": "down: bus-off"})
    warn = DiagnosticData("CAN bus", Level.WARN, "estop latched", {})
    assert M.fold_diagnostics([ok, stale])[:2] == (3, "M8 board: no feedback")
    assert M.fold_diagnostics([down, stale])[:2] == (2, "CAN bus: bus-off; M8 board: no feedback")
    assert M.fold_diagnostics([warn, board])[:2] == (1, "CAN bus: estop latched")
