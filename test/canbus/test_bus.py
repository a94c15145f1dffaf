"""Bus supervision with real threads: faults injected through a Bus wrapper, observed on the bus by
a second participant; backoff; opening errors; raw capture through python-can's loggers."""

import threading
import time

import can
import pytest

from can_support import DBC, MAPPING, FakeClock, FaultyAdapter
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams, Level
from crawler_sm_adrc.canbus.bus import (Backoff, BusSupervisor, BusUnavailable, CanLog, open_bus,
                                        parse_bus_options, run_tx_loop)
from crawler_sm_adrc.canbus.codec import CommandFrame, M8Codec
from crawler_sm_adrc.core.params import ParameterError, validate
from machine_speed import guard


def wait_until(predicate, timeout=5.0, what="condition"):
    end = time.monotonic() + guard(timeout)
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


class Observer:
    """A second participant on the channel decoding command frames as the board would."""

    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.codec = M8Codec(DBC, MAPPING)
        self.frames: list[CommandFrame] = []
        self.rejected = []
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.05)

    def _on(self, msg):
        ev = self.codec.decode(msg)
        (self.frames if isinstance(ev, CommandFrame) else self.rejected).append(ev)

    def live(self, since=0, value=(3.0, 4.0)):
        return [f for f in self.frames[since:] if f.enable and (round(f.left, 3), round(f.right, 3)) == value]

    def close(self):
        self.notifier.stop()
        self.bus.shutdown()


class Feeder:
    """Publishes track_cmd at 50 Hz while ``on``, like controller_node."""

    def __init__(self, core, value=(3.0, 4.0)):
        self.core, self.value, self.on = core, list(value), True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(0.02):
            if self.on:
                self.core.on_track_cmd(self.value)

    def close(self):
        self._stop.set()
        self._thread.join()


@pytest.fixture
def chain(channel):
    adapter = FaultyAdapter(channel)
    params = validate(BridgeParams, dict(interface="virtual", channel=channel, tx_rate_hz=100.0,
                                         cmd_timeout=0.3))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor(core, adapter, backoff=Backoff(0.05, 0.2), notifier_timeout=0.05)
    observer = Observer(channel)
    feeder = Feeder(core)
    stop = threading.Event()
    result = {}
    tx = threading.Thread(target=lambda: result.setdefault("zeros", run_tx_loop(core, sup, stop)))
    tx.start()
    yield dict(adapter=adapter, core=core, sup=sup, observer=observer, feeder=feeder, stop=stop,
               tx=tx, result=result)
    stop.set()
    tx.join(guard(5))
    feeder.close()
    observer.close()


def bus_diag(core):
    return core.diagnostics()[0]


FAULTS = {
    "send": ("fail_send", "send failed"),
    "recv": ("fail_recv", "receive failed"),
    "bus_off": ("bus_off", "bus-off"),
    "dead_notifier": ("die_in_recv", "Notifier thread died"),
}


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # injected
def test_survives_every_fault_reports_error_recovers_and_resumes(chain):
    core, adapter, obs, feeder = chain["core"], chain["adapter"], chain["observer"], chain["feeder"]
    wait_until(lambda: len(obs.live()) >= 10, what="commands on the bus")
    assert bus_diag(core).level is Level.OK
    for n, (name, (flag, text)) in enumerate(FAULTS.items(), start=1):
        feeder.on = False
        unplug = name == "send"      # the adapter also vanishes for a while: reopening fails
        adapter.unplugged = unplug
        attempts = adapter.attempts
        setattr(adapter.current, flag, True)
        wait_until(lambda: not core.bus_ok, what=f"{name} detected")
        d = bus_diag(core)
        assert d.level is Level.ERROR and text in d.message, (name, d.message)
        if unplug:
            wait_until(lambda: adapter.attempts >= attempts + 3, what="reconnect attempts")
            assert "No such device" in bus_diag(core).message
            assert core.bus_error and not core.bus_ok
            adapter.unplugged = False
        wait_until(lambda: core.bus_ok, what=f"recovery from {name}")
        mark = len(obs.frames)
        time.sleep(0.15)              # no fresh track_cmd yet: the board must see zeros only
        after = obs.frames[mark:]
        assert len(after) >= 5 and all((f.left, f.right, f.enable) == (0.0, 0.0, False) for f in after), name
        feeder.on = True
        wait_until(lambda: len(obs.live(mark)) >= 5, what=f"commands resume after {name}")
        assert core.counters.reconnects == n and core.counters.bus_faults == n
    assert not obs.rejected, obs.rejected[:3]   # every frame the board saw was valid
    # shutdown: the last frames on the bus are zero commands
    chain["stop"].set()
    chain["tx"].join(guard(5))
    assert chain["result"]["zeros"] == core.params.shutdown_zero_frames
    wait_until(lambda: not obs.frames[-1].enable, what="final zero frames")
    assert all((f.left, f.right, f.enable) == (0.0, 0.0, False) for f in obs.frames[-3:])


def test_interface_absent_at_start_keeps_trying(channel):
    adapter = FaultyAdapter(channel)
    adapter.unplugged = True
    clock = FakeClock()
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(), clock)
    sup = BusSupervisor(core, adapter, backoff=Backoff(0.1, 0.4))
    delays = []
    for _ in range(200):                     # 2 s of polling every 10 ms
        before = adapter.attempts
        sup.poll()
        if adapter.attempts > before:
            delays.append(clock.t)
        clock.advance(0.01)
    gaps = [b - a for a, b in zip(delays, delays[1:])]
    assert gaps[:5] == pytest.approx([0.1, 0.2, 0.4, 0.4, 0.4], abs=0.011)  # doubling, capped
    d = bus_diag(core)
    assert d.level is Level.ERROR and "No such device" in d.message and sup.state == "waiting"
    adapter.unplugged = False
    clock.advance(0.4)
    assert sup.poll() == "connected" and core.bus_ok
    sup.close()


def test_open_bus_errors_name_the_bus():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]       # nothing listens here once closed
    url = f"ws://127.0.0.1:{port}/"
    with pytest.raises(BusUnavailable) as err:
        open_bus("remote", url, 500000)
    assert url in str(err.value) and "500000" in str(err.value) and "remote" in str(err.value)
    params = validate(BridgeParams, dict(interface="remote", channel=url))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor.from_params(core)
    assert sup.poll() == "waiting" and url in core.bus_error
    bus = open_bus("virtual", "open-bus-ok", 0, receive_own_messages=True)
    bus.send(can.Message(arbitration_id=1, data=b"x", is_extended_id=False))
    assert bus.recv(1.0).data == b"x"
    bus.shutdown()


def test_backoff_doubles_to_the_cap_and_resets():
    b = Backoff(0.1, 1.0)
    assert [b.next_delay() for _ in range(6)] == pytest.approx([0.1, 0.2, 0.4, 0.8, 1.0, 1.0])
    assert b.failures == 6
    b.reset()
    assert b.next_delay() == 0.1
    with pytest.raises(ValueError):
        Backoff(1.0, 0.5)


def test_parse_bus_options():
    assert parse_bus_options("") == {}
    assert parse_bus_options("{receive_own_messages: true, fd: false}") == {
        "receive_own_messages": True, "fd": False}
    for bad, needle in [("[1, 2]", "mapping"), ("{a: [", "YAML"), ("{channel: can1}", "own parameters")]:
        with pytest.raises(ParameterError, match=needle):
            parse_bus_options(bad)


def frames(n, start=0):
    return [can.Message(arbitration_id=0x281, data=bytes([k % 256] * 8), is_extended_id=False,
                        timestamp=1000.0 + k * 0.01) for k in range(start, start + n)]


@pytest.mark.parametrize("suffix", [".asc", ".log", ".blf"])
def test_capture_is_on_disk_within_a_second(tmp_path, suffix):
    clock = FakeClock()
    path = tmp_path / f"trial{suffix}"
    log = CanLog(path, clock=clock)
    for m in frames(20):
        log.on_message_received(m)
    clock.advance(1.0)
    log.on_message_received(frames(1, 20)[0])      # a second later: this write flushes
    # read it back while the writer is still open, as after a crash
    got = list(can.LogReader(str(path)))
    assert len(got) == 21 and got[5].data == bytes([5] * 8)
    log.stop()
    assert len(list(can.LogReader(str(path)))) == 21


def test_idle_capture_is_flushed_by_polling(tmp_path):
    clock = FakeClock()
    log = CanLog(tmp_path / "idle.log", clock=clock)
    for m in frames(5):
        log.on_message_received(m)
    log.flush_if_due()
    assert len(list(can.LogReader(str(tmp_path / "idle.log")))) == 0   # still buffered
    clock.advance(1.0)
    log.flush_if_due()
    assert len(list(can.LogReader(str(tmp_path / "idle.log")))) == 5
    log.stop()


def test_capture_rotates_by_size(tmp_path):
    log = CanLog(tmp_path / "rot.log", max_bytes=4000)
    for m in frames(600):
        log.on_message_received(m)
    log.stop()
    files = sorted(tmp_path.glob("rot*.log"))
    assert log.rollover_count >= 3 and len(files) == log.rollover_count + 1
    assert sum(len(list(can.LogReader(str(f)))) for f in files) == 600
    assert all(f.stat().st_size < 4000 + 200 for f in files)


def test_capture_suffix_is_checked(tmp_path):
    with pytest.raises(ParameterError, match="suffix"):
        CanLog(tmp_path / "x.mp4")


def test_supervisor_captures_tx_and_rx(channel, tmp_path):
    path = tmp_path / "bridge.asc"
    params = validate(BridgeParams, dict(interface="virtual", channel=channel, can_log_file=str(path),
                                         tx_rate_hz=100.0))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor.from_params(core)
    board = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    tx = threading.Thread(target=run_tx_loop, args=(core, sup, stop))
    tx.start()
    wait_until(lambda: core.counters.tx >= 10, what="frames sent")
    board.send(M8Codec(DBC, MAPPING).encode_feedback("left", 0.2))
    wait_until(lambda: core.counters.rx >= 1, what="feedback received")
    stop.set()
    tx.join(guard(5))
    board.shutdown()
    got = list(can.LogReader(str(path)))
    ids = [m.arbitration_id for m in got]
    assert ids.count(0x281) == 1 and ids.count(0x200) == core.counters.tx
    rx = [m for m in got if m.arbitration_id == 0x281]
    sent = [m for m in got if m.arbitration_id == 0x200]
    assert rx[0].is_rx and not any(m.is_rx for m in sent)   # the capture keeps the direction


def test_the_documented_can_filters_pass_the_boards_frames_and_drop_foreign_ones():
    """docs/realtime.md's ``bus_options`` (the setting against a flood on a shared bus): through
    parse_bus_options and open_bus as the bridge opens its bus, the board's feedback and status
    and another commander's frames pass; foreign ids do not reach the bridge at all."""
    import re
    import textwrap
    from pathlib import Path

    import yaml
    doc = (Path(__file__).resolve().parents[2] / "docs" / "realtime.md").read_text()
    block = re.search(r"```yaml\n(\s*bus_options: .*?)```", doc, re.S).group(1)
    options = parse_bus_options(yaml.safe_load(textwrap.dedent(block))["bus_options"])
    channel = f"filters-{time.monotonic_ns()}"
    bridge = open_bus("virtual", channel, **options)
    board = can.Bus(interface="virtual", channel=channel)
    codec = M8Codec(DBC, MAPPING)
    try:
        wanted = [codec.encode_feedback("left", 0.1, 1.0, 0, 0), codec.encode_feedback("right", 0.1, 1.0, 0, 0),
                  codec.encode_status(48.0, 0, 0), codec.encode_command(1.0, 1.0, "voltage", True, 0)]
        foreign = [can.Message(arbitration_id=i, data=b"\x00" * 8, is_extended_id=False)
                   for i in (0x100, 0x280, 0x283, 0x291, 0x7FF)]
        foreign.append(can.Message(arbitration_id=0x281, data=b"\x00" * 8, is_extended_id=True))
        for m in foreign[:3] + wanted[:2] + foreign[3:] + wanted[2:]:
            board.send(m)
        got = []
        while (m := bridge.recv(timeout=0.2)) is not None:
            got.append(m)
        assert [(m.arbitration_id, m.is_extended_id) for m in got] == \
            [(m.arbitration_id, False) for m in wanted]
    finally:
        bridge.shutdown()
        board.shutdown()
