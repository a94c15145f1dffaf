"""Codec: every signal round-trips across its range on a virtual bus; out-of-range is clamped,
never sent raw; checksum, DLC and alive counter are verified; no frame makes decode raise."""

import math

import can
import cantools
import pytest
from hypothesis import given, settings, strategies as st

from can_support import DBC, MAPPING, mapping_variant
from crawler_sm_adrc.canbus import checksum
from crawler_sm_adrc.canbus.codec import (CommandFrame, FeedbackFrame, M8Codec, Reason, Rejection,
                                          StatusFrame)

DB = cantools.database.load_file(str(DBC))   # an independent reader of what is on the bus


def over_the_bus(pair, msg):
    """Send ``msg`` from one participant and return what the other receives."""
    tx, rx = pair
    tx.send(msg)
    got = rx.recv(timeout=1.0)
    assert got is not None, "frame not delivered"
    return got


def raw_signals(msg):
    return DB.decode_message(msg.arbitration_id, bytes(msg.data), decode_choices=False)


def signal_range(message, signal):
    s = DB.get_message_by_name(message).get_signal_by_name(signal)
    return s.minimum, s.maximum, s.scale


LEFT_LO, LEFT_HI, SETPOINT_LSB = signal_range("M8_Command", "CMD_Left")
RPM_LO, RPM_HI, _ = signal_range("M8_FeedbackLeft", "FBL_MotorSpeed")
AMP_LO, AMP_HI, AMP_LSB = signal_range("M8_FeedbackLeft", "FBL_Current")
BAT_LO, BAT_HI, BAT_LSB = signal_range("M8_Status", "ST_BatteryVoltage")

setpoints = st.floats(LEFT_LO, LEFT_HI)


@pytest.fixture(scope="module")
def pair():
    a = can.Bus(interface="virtual", channel="codec-roundtrip")
    b = can.Bus(interface="virtual", channel="codec-roundtrip")
    yield a, b
    a.shutdown()
    b.shutdown()


@pytest.fixture(scope="module")
def board():
    """The receiving side's codec (its own counter state)."""
    return M8Codec(DBC, MAPPING)


@pytest.fixture(scope="module")
def shared():
    return M8Codec(DBC, MAPPING)


def fresh(codec):
    """``codec`` with its clamp counts and counter memory cleared (cheaper than a new one)."""
    codec.clamped = 0
    codec.clamped_by_signal.clear()
    codec.reset_counters()
    return codec


@settings(max_examples=300, deadline=None)
@given(setpoints, setpoints, st.sampled_from(["voltage", "speed"]), st.booleans(), st.integers(0, 10**6))
def test_command_round_trip_across_the_range(pair, board, shared, left, right, mode, enable, counter):
    bridge = fresh(shared)
    got = over_the_bus(pair, bridge.encode_command(left, right, mode, enable, counter))
    board.reset_counters()
    ev = board.decode(got)
    assert isinstance(ev, CommandFrame)
    assert ev.left == pytest.approx(left, abs=SETPOINT_LSB / 2 + 1e-9)
    assert ev.right == pytest.approx(right, abs=SETPOINT_LSB / 2 + 1e-9)
    assert (ev.mode, ev.enable, ev.counter) == (mode, enable, counter % 16)
    assert bridge.clamped == 0


@pytest.mark.parametrize("value", [LEFT_LO, LEFT_HI, -SETPOINT_LSB, SETPOINT_LSB, 0.0, -1.0, -47.5])
def test_command_limits_and_negatives_exactly(pair, value):
    bridge, board = M8Codec(DBC, MAPPING), M8Codec(DBC, MAPPING)
    got = over_the_bus(pair, bridge.encode_command(value, -value, "voltage", True, 3))
    raw = raw_signals(got)
    assert raw["CMD_Left"] == pytest.approx(value, abs=1e-9)
    assert raw["CMD_Right"] == pytest.approx(-value, abs=1e-9)
    ev = board.decode(got)
    assert (ev.left, ev.right) == (pytest.approx(value, abs=1e-9), pytest.approx(-value, abs=1e-9))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["left", "right"]), st.floats(RPM_LO, RPM_HI), st.floats(AMP_LO, AMP_HI),
       st.integers(0, 255), st.integers(0, 15))
def test_feedback_round_trip_across_the_range(pair, board, shared, side, rpm, amps, faults, counter):
    sender = fresh(shared)
    speed = sender.track.rpm_to_mps(rpm)
    got = over_the_bus(pair, sender.encode_feedback(side, speed, amps, faults, counter))
    board.reset_counters()
    ev = board.decode(got)
    assert isinstance(ev, FeedbackFrame) and ev.side == side
    assert ev.rpm == pytest.approx(rpm, abs=0.5 + 1e-6)
    assert ev.speed == pytest.approx(sender.track.rpm_to_mps(round(rpm)), abs=1e-12)
    assert ev.current == pytest.approx(amps, abs=AMP_LSB / 2 + 1e-9)
    assert (ev.faults, ev.counter) == (faults, counter)
    if abs(rpm) < RPM_HI - 1e-6:  # at the limit, rpm -> m/s -> rpm may land 1e-12 outside: clamped
        assert sender.clamped == 0


@settings(max_examples=200, deadline=None)
@given(st.floats(BAT_LO, BAT_HI), st.integers(0, 255), st.integers(0, 255))
def test_status_round_trip_across_the_range(pair, board, shared, battery, faults, heartbeat):
    got = over_the_bus(pair, fresh(shared).encode_status(battery, faults, heartbeat))
    board.reset_counters()
    ev = board.decode(got)
    assert isinstance(ev, StatusFrame)
    assert ev.battery == pytest.approx(battery, abs=BAT_LSB / 2 + 1e-9)
    assert (ev.faults, ev.heartbeat) == (faults, heartbeat)


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.floats(LEFT_HI, 1e300, exclude_min=True), st.floats(-1e300, LEFT_LO, exclude_max=True)),
       st.floats(LEFT_LO, LEFT_HI))
def test_out_of_range_command_is_clamped_never_sent_raw(pair, shared, wild, tame):
    bridge = fresh(shared)
    got = over_the_bus(pair, bridge.encode_command(wild, tame, "voltage", True, 0))
    raw = raw_signals(got)
    assert raw["CMD_Left"] == (LEFT_HI if wild > 0 else LEFT_LO)
    assert LEFT_LO <= raw["CMD_Right"] <= LEFT_HI
    assert bridge.clamped == 1 and bridge.clamped_by_signal == {"CMD_Left": 1}


def test_out_of_range_feedback_and_status_are_clamped(pair):
    c = M8Codec(DBC, MAPPING)
    raw = raw_signals(over_the_bus(pair, c.encode_feedback("left", 100.0, -1e4, 0, 0)))
    assert (raw["FBL_MotorSpeed"], raw["FBL_Current"]) == (RPM_HI, AMP_LO)
    raw = raw_signals(over_the_bus(pair, c.encode_status(-5.0, 0, 0)))
    assert raw["ST_BatteryVoltage"] == BAT_LO
    assert c.clamped == 3


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1.0x", None])
def test_non_finite_setpoints_raise_instead_of_encoding(bad):
    with pytest.raises(ValueError, match="left setpoint"):
        M8Codec(DBC, MAPPING).encode_command(bad, 0.0)


def test_bad_integer_fields_raise():
    c = M8Codec(DBC, MAPPING)
    with pytest.raises(ValueError, match="faults"):
        c.encode_feedback("left", 0.0, 0.0, 256)
    with pytest.raises(ValueError, match="mode"):
        c.encode_command(0.0, 0.0, "torque")
    with pytest.raises(ValueError, match="side"):
        c.encode_feedback("middle", 0.0)


@settings(max_examples=100, deadline=None)
@given(setpoints, setpoints, st.integers(0, 15))
def test_checksum_on_the_bus_is_xor_of_the_other_bytes(pair, shared, left, right, counter):
    got = over_the_bus(pair, shared.encode_command(left, right, "speed", True, counter))
    assert got.data[7] == checksum.xor8(got.data[:7])


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 63), st.integers(0, 15))
def test_any_single_bit_error_is_rejected_as_bad_checksum(shared, bit, counter):
    c = fresh(shared)
    msg = c.encode_feedback("right", 0.3, 5.0, 0, counter)
    msg.data[bit // 8] ^= 1 << (bit % 8)
    ev = c.decode(msg)
    assert isinstance(ev, Rejection) and ev.reason is Reason.BAD_CHECKSUM


def test_alive_counter_repeated_or_old_is_stale_lost_frames_are_not():
    tx, rx = M8Codec(DBC, MAPPING), M8Codec(DBC, MAPPING)
    seq = [(14, True), (15, True), (0, True), (0, False), (1, True), (3, True), (2, False), (3, True),
           (11, True), (11, False), (4, False)]
    # 14 -> 15 -> wrap to 0 ok; 0 again stale; 1 ok; skip to 3 (a lost frame) ok; back to 2 stale;
    # 3 after 2 is a step of one: ok; 11 is 8 ahead: ok (half window); 11 again stale; 4 behind stale
    for counter, ok in seq:
        ev = rx.decode(tx.encode_command(1.0, 1.0, counter=counter))
        if ok:
            assert isinstance(ev, CommandFrame) and ev.counter == counter, (counter, ev)
        else:
            assert isinstance(ev, Rejection) and ev.reason is Reason.STALE_COUNTER, (counter, ev)
    rx.reset_counters()
    assert isinstance(rx.decode(tx.encode_command(1.0, 1.0, counter=11)), CommandFrame)


def test_heartbeat_is_checked_like_a_counter():
    tx, rx = M8Codec(DBC, MAPPING), M8Codec(DBC, MAPPING)
    assert isinstance(rx.decode(tx.encode_status(48.0, 0, 255)), StatusFrame)
    assert isinstance(rx.decode(tx.encode_status(48.0, 0, 0)), StatusFrame)
    assert rx.decode(tx.encode_status(48.0, 0, 0)).reason is Reason.STALE_COUNTER


def test_frames_per_id_have_their_own_counters(codec):
    tx = M8Codec(DBC, MAPPING)
    assert isinstance(codec.decode(tx.encode_feedback("left", 0.1, counter=5)), FeedbackFrame)
    assert isinstance(codec.decode(tx.encode_feedback("right", 0.1, counter=5)), FeedbackFrame)


def _frame(aid, data, **kw):
    return can.Message(arbitration_id=aid, data=data, is_extended_id=kw.pop("ext", False), **kw)


def test_rejection_reasons(codec):
    good = M8Codec(DBC, MAPPING).encode_feedback("left", 0.2)
    cases = [
        (_frame(0x123, [0] * 8), Reason.UNKNOWN_ID),
        (_frame(0x281, list(good.data), ext=True), Reason.UNKNOWN_ID),   # same number, 29-bit
        (_frame(0x281, list(good.data[:6])), Reason.WRONG_DLC),
        (_frame(0x281, list(good.data) + [0] * 4, is_fd=True), Reason.WRONG_DLC),
        (_frame(0x281, list(good.data[:7]), dlc=8), Reason.WRONG_DLC),    # dlc says 8, 7 bytes
        (_frame(0x281, None, is_remote_frame=True, dlc=8), Reason.WRONG_DLC),
        (_frame(0x040, [0, 0, 0, 0, 0, 0, 0, 0], is_error_frame=True), Reason.ERROR_FRAME),
    ]
    for msg, reason in cases:
        ev = codec.decode(msg)
        assert isinstance(ev, Rejection) and ev.reason is reason, (msg, ev)
        assert ev.detail


def test_values_outside_the_dbc_range_are_decode_errors(codec):
    # A frame that passes the checksum but carries 7000 rpm (DBC range +-6000): not believed.
    data = bytearray((7000).to_bytes(2, "little", signed=True) + bytes(6))
    data[7] = checksum.xor8(data[:7])
    ev = codec.decode(_frame(0x281, data))
    assert isinstance(ev, Rejection) and ev.reason is Reason.DECODE_ERROR and "FBL_MotorSpeed" in ev.detail


def test_unknown_mode_value_is_a_decode_error(codec):
    data = bytearray(8)
    data[4] = 0b11            # CMD_Mode = 3: not in mode_values
    data[7] = checksum.xor8(data[:7])
    assert codec.decode(_frame(0x200, data)).reason is Reason.DECODE_ERROR


@settings(max_examples=500, deadline=None)
@given(st.sampled_from([0x200, 0x281, 0x282, 0x290, 0x7FF, 0x0]) | st.integers(0, 0x1FFFFFFF),
       st.binary(max_size=8), st.integers(0, 15), st.booleans(), st.booleans(), st.booleans())
def test_no_frame_makes_decode_raise(shared, aid, data, dlc, ext, remote, error):
    if not ext:
        aid &= 0x7FF
    msg = can.Message(arbitration_id=aid, data=data, dlc=dlc, is_extended_id=ext,
                      is_remote_frame=remote, is_error_frame=error, check=False)
    ev = fresh(shared).decode(msg)
    assert isinstance(ev, (CommandFrame, FeedbackFrame, StatusFrame, Rejection))


def test_checksum_algorithm_is_chosen_by_name(tmp_path):
    path = mapping_variant(tmp_path, lambda d: d["integrity"].__setitem__("checksum", "sum8"))
    c = M8Codec(DBC, path)
    msg = c.encode_command(1.234, -0.5, "voltage", True, 7)
    assert msg.data[7] == sum(msg.data[:7]) % 256
    xor_side = M8Codec(DBC, MAPPING)
    assert xor_side.decode(msg).reason is Reason.BAD_CHECKSUM
    assert isinstance(M8Codec(DBC, path).decode(msg), CommandFrame)


def test_mirrored_motor_sign_applies_to_setpoints_and_feedback(tmp_path, pair):
    path = mapping_variant(tmp_path, lambda d: d["track"].__setitem__("right_sign", -1))
    c, other = M8Codec(DBC, path), M8Codec(DBC, path)
    raw = raw_signals(over_the_bus(pair, c.encode_command(2.0, 2.0, "voltage", True, 0)))
    assert (raw["CMD_Left"], raw["CMD_Right"]) == (2.0, -2.0)
    ev = other.decode(c.encode_command(2.0, 2.0, "voltage", True, 1))
    assert (ev.left, ev.right) == (2.0, 2.0)
    fb = c.encode_feedback("right", 0.5, 1.0, 0, 0)
    assert raw_signals(fb)["FBR_MotorSpeed"] < 0
    assert other.decode(fb).speed == pytest.approx(0.5, abs=2e-4)


def test_speed_setpoints_in_motor_rpm(tmp_path):
    path = mapping_variant(tmp_path, lambda d: d["command"].__setitem__("speed_unit", "rpm"))
    c = M8Codec(DBC, path)
    v = 0.015   # m/s -> 50 rpm, inside the default +-60 range of CMD_Left
    msg = c.encode_command(v, -v, "speed", True, 0)
    raw = raw_signals(msg)
    assert raw["CMD_Left"] == pytest.approx(c.track.mps_to_rpm(v), abs=SETPOINT_LSB)
    ev = M8Codec(DBC, path).decode(msg)
    assert (ev.left, ev.right) == (pytest.approx(v, abs=1e-5), pytest.approx(-v, abs=1e-5))
    # in voltage mode the same signal carries volts, unconverted
    assert raw_signals(c.encode_command(v, -v, "voltage", True, 1))["CMD_Left"] == pytest.approx(v, abs=SETPOINT_LSB)


def test_frames_of_a_layout_without_optional_fields(tmp_path):
    def edit(d):
        for key in ("mode", "enable", "counter", "checksum", "mode_values"):
            d["command"].pop(key)
    c = M8Codec(DBC, mapping_variant(tmp_path, edit))
    a, b = c.encode_command(1.0, 2.0, "voltage", True, 1), c.encode_command(1.0, 2.0, "voltage", True, 2)
    assert a.data == b.data    # no counter, no checksum: the unmapped signals stay at their defaults
    ev = c.decode(a)
    assert isinstance(ev, CommandFrame) and ev.counter is None and c.decode(b).counter is None
