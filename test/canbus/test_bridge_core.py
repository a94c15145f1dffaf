"""BridgeCore with an injected clock. Command behaviour is observed on a virtual bus by a second
participant decoding with its own codec (as the board would), not inside the core."""

import math

import can
import pytest
from hypothesis import given, settings, strategies as st

from can_support import DBC, MAPPING, FakeClock
from crawler_sm_adrc.canbus import errorframe
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams, Level, RateSchedule, SendGrid
from crawler_sm_adrc.canbus.codec import CommandFrame, M8Codec
from crawler_sm_adrc.core.params import ParameterError, validate


class Rig:
    """A core whose frames go over a virtual bus to an observer with a board-side codec."""

    def __init__(self, bus_pair, **params):
        self.clock = FakeClock()
        self.params = validate(BridgeParams, {"tx_rate_hz": 100.0, **params})
        self.core = BridgeCore(M8Codec(DBC, MAPPING), self.params, self.clock)
        self.tx, self.rx = bus_pair
        self.board = M8Codec(DBC, MAPPING)
        self.sender = M8Codec(DBC, MAPPING)   # the board's encoder for feedback
        self.fb_counter = 0
        self.core.bus_up()

    def frame(self, dt: float = 0.01) -> CommandFrame:
        """Advance the clock by ``dt``, send the core's frame, return what the observer decodes."""
        self.clock.advance(dt)
        self.tx.send(self.core.next_command())
        got = self.rx.recv(timeout=1.0)
        ev = self.board.decode(got)
        assert isinstance(ev, CommandFrame), ev
        return ev

    def frames(self, seconds: float, dt: float = 0.01) -> list[CommandFrame]:
        return [self.frame(dt) for _ in range(round(seconds / dt))]

    def feedback(self, v_left: float, v_right: float, current=(1.0, 2.0), faults=(0, 0)):
        for side, v, i, f in zip(("left", "right"), (v_left, v_right), current, faults):
            self.core.on_frame(self.sender.encode_feedback(side, v, i, f, self.fb_counter))
        self.fb_counter += 1


@pytest.fixture
def rig(bus_pair):
    return Rig(bus_pair)


def setpoints(ev):
    return (round(ev.left, 3), round(ev.right, 3), ev.enable)


def test_forwards_a_fresh_track_cmd(rig):
    assert setpoints(rig.frame()) == (0.0, 0.0, False)        # nothing received yet
    rig.core.on_track_cmd([2.0, -3.5])
    assert setpoints(rig.frame()) == (2.0, -3.5, True)
    assert rig.core.counters.tx == 0  # tx counted by whoever sends (the supervisor), not here


def test_watchdog_zeroes_after_cmd_timeout_and_resumes_on_a_new_command(rig):
    rig.core.on_track_cmd([4.0, 4.0])
    frames = rig.frames(0.5)   # 10 ms apart, cmd_timeout 0.2 s
    live = [f for f in frames if f.enable]
    assert len(live) in (19, 20, 21)
    assert all(setpoints(f) == (4.0, 4.0, True) for f in live)
    assert all(setpoints(f) == (0.0, 0.0, False) for f in frames[len(live):])
    assert "watchdog" in rig.core.zero_reason
    rig.core.on_track_cmd([1.0, 1.0])
    assert setpoints(rig.frame()) == (1.0, 1.0, True)


def test_estop_latches_zero_and_release_needs_a_fresh_command(rig):
    rig.core.on_track_cmd([3.0, 3.0])
    assert rig.frame().enable
    assert "latched" in rig.core.set_estop(True)
    for _ in range(20):   # commands keep arriving: still zero
        rig.core.on_track_cmd([3.0, 3.0])
        assert setpoints(rig.frame()) == (0.0, 0.0, False)
    assert rig.core.set_estop(True) == "estop already latched"
    assert "fresh" in rig.core.set_estop(False)
    # the last track_cmd is 10 ms old, well within cmd_timeout, but older than the release
    assert setpoints(rig.frame()) == (0.0, 0.0, False)
    rig.core.on_track_cmd([3.0, 3.0])
    assert setpoints(rig.frame()) == (3.0, 3.0, True)
    assert rig.core.set_estop(False) == "estop was not latched"


def test_a_command_from_before_a_backward_clock_jump_is_stale(rig):
    # sim time, a bag looping or a restarted simulation: the clock goes back 60 s
    rig.core.on_track_cmd([5.0, 5.0])
    assert setpoints(rig.frame()) == (5.0, 5.0, True)
    rig.clock.t -= 60.0
    assert setpoints(rig.frame()) == (0.0, 0.0, False)   # the old command is not held
    rig.core.on_track_cmd([3.0, 3.0])                     # a command after the jump is used
    assert setpoints(rig.frame()) == (3.0, 3.0, True)


def test_a_command_stamped_a_moment_after_the_tx_clock_read_is_fresh(rig):
    # The TX thread reads the clock before it takes the core's lock; a track_cmd arriving in
    # between is stamped a little later than the 'now' of the frame it goes into.
    rig.core.on_track_cmd([2.0, 2.0], now=rig.clock.t + 0.001)
    assert setpoints(rig.frame(dt=0.0)) == (2.0, 2.0, True)


@pytest.mark.parametrize("bad", [[math.nan, 1.0], [1.0, math.inf], [-math.inf, 0.0], [1.0], [1, 2, 3],
                                 None, ["a", "b"], 5.0])
def test_non_finite_or_malformed_track_cmd_is_ignored_and_counted(rig, bad):
    rig.core.on_track_cmd([1.5, 1.5])
    assert rig.core.on_track_cmd(bad) is False
    assert rig.core.counters.cmd_ignored == 1
    assert setpoints(rig.frame()) == (1.5, 1.5, True)   # the previous command stands


def test_setpoints_are_clamped_to_max_voltage_and_counted(bus_pair):
    rig = Rig(bus_pair, max_voltage=12.0)
    rig.core.on_track_cmd([30.0, -100.0])
    assert setpoints(rig.frame()) == (12.0, -12.0, True)
    assert rig.core.counters.cmd_clamped == 2


def test_speed_mode_clamps_to_max_speed(bus_pair):
    rig = Rig(bus_pair, output_mode="speed", max_speed=1.0)
    rig.core.on_track_cmd([1.4, 0.5])
    ev = rig.frame()
    assert ev.mode == "speed" and setpoints(ev) == (1.0, 0.5, True)


def test_slew_limit_ramps_setpoints(bus_pair):
    rig = Rig(bus_pair, slew_rate=10.0)   # 10 V/s, frames 10 ms apart: 0.1 V per frame
    rig.core.on_track_cmd([5.0, -1.0])
    got = []
    for _ in range(60):
        rig.core.on_track_cmd([5.0, -1.0])
        got.append(rig.frame())
    lefts = [f.left for f in got]
    steps = [b - a for a, b in zip([0.0] + lefts, lefts)]
    assert max(steps) == pytest.approx(0.1, abs=2e-3)
    assert lefts[49:] == pytest.approx([5.0] * 11, abs=2e-3)
    assert got[9].right == pytest.approx(-1.0, abs=2e-3)
    # a zero reason (estop) is immediate, not slewed; afterwards the ramp starts from zero
    rig.core.set_estop(True)
    assert setpoints(rig.frame()) == (0.0, 0.0, False)
    rig.core.set_estop(False)
    rig.core.on_track_cmd([5.0, -1.0])
    assert rig.frame().left == pytest.approx(0.1, abs=2e-3)


def test_bus_recovery_commands_zero_until_a_fresh_track_cmd(rig):
    rig.core.on_track_cmd([2.0, 2.0])
    assert rig.frame().enable
    rig.core.bus_down("send failed: injected")
    assert rig.core.next_command() is not None and rig.core.zero_reason == "bus down"
    rig.clock.advance(0.05)
    rig.core.bus_up()
    assert rig.core.counters.reconnects == 1 and rig.core.counters.bus_faults == 1
    assert setpoints(rig.frame()) == (0.0, 0.0, False)  # the old command is not fresh
    rig.core.on_track_cmd([2.0, 2.0])
    assert setpoints(rig.frame()) == (2.0, 2.0, True)


def test_alive_counter_advances_by_one_per_frame(rig):
    rig.core.on_track_cmd([1.0, 1.0])
    counters = [rig.frame().counter for _ in range(40)]   # the observer rejects repeats: none here
    assert counters == [k % 16 for k in range(40)]
    assert rig.core.zero_command().data[6] & 0x0F == 40 % 16


def test_zero_command_for_shutdown(rig):
    rig.core.on_track_cmd([5.0, 5.0])
    rig.frame()
    rig.tx.send(rig.core.zero_command())
    ev = rig.board.decode(rig.rx.recv(1.0))
    assert setpoints(ev) == (0.0, 0.0, False)


def test_socketcan_bus_off_and_restart_error_frames(rig):
    rig.core.on_track_cmd([1.0, 1.0])
    busoff = can.Message(arbitration_id=errorframe.CAN_ERR_BUSOFF, is_error_frame=True, data=bytes(8))
    rig.core.on_frame(busoff)
    assert not rig.core.bus_ok and "bus-off" in rig.core.bus_error
    assert rig.core.diagnostics()[0].level is Level.ERROR
    restarted = can.Message(arbitration_id=errorframe.CAN_ERR_RESTARTED, is_error_frame=True, data=bytes(8))
    rig.core.on_frame(restarted)
    assert rig.core.bus_ok and rig.core.counters.error_frames == 2
    assert setpoints(rig.frame()) == (0.0, 0.0, False)


def test_rejections_are_counted_by_reason(rig):
    good = rig.sender.encode_feedback("left", 0.1, counter=1)
    bad_sum = rig.sender.encode_feedback("left", 0.1, counter=2)
    bad_sum.data[7] ^= 1
    frames = [good, good,                                              # second: stale counter
              bad_sum,
              can.Message(arbitration_id=0x281, data=bytes(3), is_extended_id=False),        # wrong dlc
              can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False),        # unknown
              can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False),
              rig.sender.encode_command(1.0, 1.0)]                     # another commander
    for f in frames:
        rig.core.on_frame(f)
    c = rig.core.counters
    assert c.rx == 1 and c.unknown == 2 and c.foreign_commands == 1
    assert dict(c.dropped) == {"stale_counter": 1, "bad_checksum": 1, "wrong_dlc": 1}


JUNK_FRAMES = st.one_of(
    st.none(), st.integers(), st.text(), st.binary(),
    st.builds(lambda aid, d: can.Message(arbitration_id=aid, data=d, check=False),
              st.integers(-5, 0x2000_0000), st.binary(max_size=64)))


def _accounted(c) -> int:
    return c.rx + c.unknown + c.error_frames + c.foreign_commands + c.dropped_total()


@settings(max_examples=300, deadline=None)
@given(JUNK_FRAMES)
def test_any_frame_is_decoded_or_counted_never_raised(junk):
    """Whatever arrives, on_frame returns and counts it exactly once: accepted (rx), unknown, an
    error frame, a foreign command, or dropped by reason. Nothing vanishes uncounted."""
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(), FakeClock())
    before = _accounted(core.counters)
    event = core.on_frame(junk)
    assert _accounted(core.counters) == before + 1
    assert event is not None
    if not isinstance(junk, can.Message):       # not a frame at all: a decode error, counted
        assert core.counters.dropped["decode_error"] == 1


def test_the_send_grid_catches_up_two_periods_then_skips_ahead_on_its_points_counted():
    """Frames sent + periods given up = grid points passed, and the grid keeps its points (no
    drift from a late wake-up); a wake-up sends at once and restarts the grid a period on."""
    grid = SendGrid(50.0)
    assert not grid.due(1.0) and grid.next_time == pytest.approx(1.02)   # starts a period on
    assert not grid.due(1.01) and grid.due(1.02) and grid.next_time == pytest.approx(1.04)
    assert grid.due(1.065) and grid.due(1.066) and not grid.due(1.067)  # 1.04, 1.06: caught up
    assert grid.next_time == pytest.approx(1.08) and grid.skipped == 0
    assert grid.due(1.201)                  # a stall over 1.08 ... 1.20: one frame, six given up
    assert grid.skipped == 6 and grid.next_time == pytest.approx(1.22)
    assert not grid.due(1.21) and grid.due(1.2201) and grid.next_time == pytest.approx(1.24)
    assert grid.due(1.23, wake=True) and grid.next_time == pytest.approx(1.25)  # a track_cmd
    assert grid.skipped == 6                # the restart keeps what was given up
    assert not grid.due(1.0)                # a clock jump back: the grid restarts from there
    assert grid.next_time == pytest.approx(1.02)


def test_the_send_grid_waits_for_sim_time_to_start():
    grid = SendGrid(100.0, sim_time=True)
    assert not grid.due(0.0, wake=True) and grid.next_time is None   # /clock not yet received
    assert grid.wait_time(0.0, poll=0.05) == 0.05
    assert grid.due(0.5, wake=True) and grid.next_time == pytest.approx(0.51)
    assert grid.wait_time(0.505, poll=0.05) == pytest.approx(0.005)


def test_the_send_grid_takes_a_new_rate_from_its_next_point():
    grid = SendGrid(100.0)
    grid.due(0.0, wake=True)
    grid.rate_hz = 50.0
    assert grid.due(0.01) and grid.next_time == pytest.approx(0.03)


def test_dead_reckoning_straight_turn_and_arc(rig):
    # straight at 0.5 m/s for 2 s (feedback every 10 ms)
    for _ in range(201):
        rig.feedback(0.5, 0.5)
        rig.clock.advance(0.01)
    o = rig.core.odometry()
    assert o.valid and o.x == pytest.approx(1.0, abs=2e-3) and abs(o.y) < 1e-9
    assert (o.v, o.omega) == (pytest.approx(0.5, abs=1e-3), pytest.approx(0.0, abs=1e-3))
    # turn in place: omega = (v_r - v_l)/b = 0.25/0.5 = 0.5 rad/s. Each feedback frame's speed
    # holds until the next one, so the new speeds start counting one frame after they arrive.
    rig.feedback(-0.125, 0.125)
    rig.clock.advance(0.01)
    rig.core.reset_odometry()
    n = round(math.pi / 2 / 0.01)
    for _ in range(n):
        rig.feedback(-0.125, 0.125)
        rig.clock.advance(0.01)
    o = rig.core.odometry()
    v_turn = rig.sender.track.rpm_to_mps(round(rig.sender.track.mps_to_rpm(0.125)))
    assert o.theta == pytest.approx(2 * v_turn / 0.5 * n * 0.01, abs=1e-9)
    assert math.hypot(o.x, o.y) < 1e-9
    # arc: v = 0.4, omega = 0.4 -> radius 1 m; a quarter circle ends at (1, 1)
    rig.core.reset_odometry()
    vl, vr = 0.4 - 0.4 * 0.25, 0.4 + 0.4 * 0.25
    rig.feedback(vl, vr)
    rig.clock.advance(0.01)
    rig.core.reset_odometry()
    n = round(math.pi / 2 / 0.4 / 0.01)
    for _ in range(n):
        rig.feedback(vl, vr)
        rig.clock.advance(0.01)
    o = rig.core.odometry()
    assert (o.x, o.y) == (pytest.approx(1.0, abs=0.01), pytest.approx(1.0, abs=0.01))


def test_odometry_pauses_while_feedback_is_stale(rig):
    for _ in range(11):
        rig.feedback(1.0, 1.0)
        rig.clock.advance(0.01)
    x = rig.core.odometry().x
    rig.clock.advance(0.5)                    # silence longer than feedback_timeout
    o = rig.core.odometry()
    assert not o.valid and (o.v, o.omega) == (0.0, 0.0)
    rig.feedback(1.0, 1.0)                    # the gap is not integrated
    assert rig.core.odometry().x == pytest.approx(x, abs=1e-12)


def test_a_burst_decoded_late_integrates_over_its_receive_stamps():
    """A receive thread starved past feedback_timeout decodes the frames queued meanwhile in one
    burst: they are judged fresh and integrated by their own stamps (10 ms apart), so the pose
    is the one decoded on time, and nothing is counted as a pause."""
    def run(stall: float):
        clock = FakeClock()
        core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(), clock, frame_time=True)
        sender = M8Codec(DBC, MAPPING)
        for k in range(60):
            if k == 20:
                clock.advance(stall)              # the thread wakes late, behind a queue
            for side, v in (("left", 0.4), ("right", 0.6)):
                msg = sender.encode_feedback(side, v, 1.0, 0, k)
                msg.timestamp = 500.0 + 0.01 * k  # received on time, 10 ms apart
                core.on_frame(msg)
            if k < 20 or k == 59:
                clock.advance(0.01)
        return core.odometry(), core.odom_paused

    (on_time, paused0), (late, paused1) = run(0.0), run(0.5)
    assert paused0 == paused1 == 0.0
    assert on_time.x > 0.2 and on_time.theta > 0.2
    assert (late.x, late.y, late.theta) == pytest.approx((on_time.x, on_time.y, on_time.theta), abs=1e-12)


def test_joint_state(rig):
    assert rig.core.joint_state() is None
    for _ in range(101):
        rig.feedback(0.3, -0.2, current=(4.5, -3.0))
        rig.clock.advance(0.01)
    js = rig.core.joint_state()
    assert js.name == ("left_track", "right_track")
    assert js.velocity == (pytest.approx(0.3, abs=2e-4), pytest.approx(-0.2, abs=2e-4))
    assert js.effort == (pytest.approx(4.5), pytest.approx(-3.0))
    assert js.position == (pytest.approx(0.3, abs=1e-3), pytest.approx(-0.2, abs=1e-3))


def by_name(core, now=None):
    return {d.name: d for d in core.diagnostics(now)}


def test_diagnostics_levels(rig):
    fresh = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(), FakeClock())
    d = by_name(fresh)
    assert d["CAN bus"].level is Level.ERROR and "not opened" in d["CAN bus"].message
    assert d["M8 board"].level is Level.STALE

    rig.feedback(0.1, 0.1)
    rig.core.on_frame(rig.sender.encode_status(47.5, 0, 1))
    d = by_name(rig.core)
    assert d["M8 board"].level is Level.OK, d["M8 board"].message
    assert d["M8 board"].values["battery_voltage"] == "47.50"
    assert d["CAN bus"].level is Level.OK

    rig.feedback(0.1, 0.1, faults=(0b1, 0))
    d = by_name(rig.core)["M8 board"]
    assert d.level is Level.ERROR and "left driver fault: overcurrent" in d.message

    rig.feedback(0.1, 0.1)
    rig.core.on_frame(rig.sender.encode_status(47.5, 0b10, 2))
    d = by_name(rig.core)["M8 board"]
    assert d.level is Level.ERROR and "command_timeout" in d.message

    rig.core.on_frame(rig.sender.encode_status(47.5, 0, 3))
    rig.clock.advance(0.6)
    d = by_name(rig.core)["M8 board"]
    assert d.level is Level.ERROR and d.message == "feedback lost: left, right"

    rig.feedback(0.1, 0.1)
    rig.clock.advance(0.01)
    d = by_name(rig.core)["M8 board"]
    assert d.level is Level.WARN and "status stale" in d.message

    rig.core.set_estop(True)
    d = by_name(rig.core)["CAN bus"]
    assert d.level is Level.WARN and "estop" in d.message and d.values["estop"] == "true"


def test_diagnostic_rates_and_drop_warnings(rig):
    rig.core.diagnostics()
    rig.core.on_track_cmd([1.0, 1.0])
    for _ in range(50):
        rig.core.next_command()
        rig.core.count_tx(True)
        rig.feedback(0.2, 0.2)
        rig.clock.advance(0.02)
    bus = by_name(rig.core)["CAN bus"]
    assert float(bus.values["tx_rate_hz"]) == pytest.approx(50.0, abs=0.1)
    assert float(bus.values["rx_rate_hz"]) == pytest.approx(100.0, abs=0.1)
    assert bus.level is Level.OK
    rig.core.on_frame(can.Message(arbitration_id=0x281, data=bytes(2), is_extended_id=False))
    bus = by_name(rig.core)["CAN bus"]
    assert bus.level is Level.WARN and bus.message == "malformed frames dropped"
    assert bus.values["dropped_wrong_dlc"] == "1"
    rig.clock.advance(1.0)
    assert by_name(rig.core)["CAN bus"].level is Level.OK   # warnings are about the last period


def test_rate_schedule_is_steady_catches_up_briefly_and_never_bursts():
    s = RateSchedule(50.0, start=0.0)
    ticks = [t / 1000 for t in range(0, 1000) if s.due(t / 1000)]
    assert len(ticks) == 50 and ticks[:3] == [0.0, 0.02, 0.04]
    # a 30 ms stall: the missed tick comes at once, then the grid continues
    assert s.due(1.03) and s.due(1.03) and not s.due(1.035) and s.due(1.045)
    assert s.skipped == 0                       # caught up: nothing given up
    assert s.due(5.0) and not s.due(5.0)        # 4 s late: one tick, not 200
    assert 50 + 2 + 1 + 1 + s.skipped == round(5.0 / 0.02) + 1   # taken + given up = periods
    assert s.wait_time(5.0) == pytest.approx(0.02)


def test_bridge_params_are_validated():
    with pytest.raises(ParameterError, match="reconnect_max"):
        validate(BridgeParams, {"reconnect_min": 2.0, "reconnect_max": 1.0})
    with pytest.raises(ParameterError, match="interface"):
        validate(BridgeParams, {"interface": "nonsense"})
    with pytest.raises(ParameterError, match="cmd_timeout"):
        validate(BridgeParams, {"cmd_timeout": 0.0})
