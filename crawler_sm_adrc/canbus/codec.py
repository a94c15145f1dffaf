"""Encode and decode M8 frames as the DBC and the mapping describe them.

:class:`M8Codec` turns bridge quantities (volts or m/s per track, mode, enable, alive counter)
into a ``can.Message`` and back. cantools packs the bits; the codec adds what a DBC cannot say:
unit conversion through the mapping, clamping to each signal's range (an out-of-range value is
never encoded: it is clamped and counted), the checksum byte, and on receive the checks a
safety-relevant frame needs (DLC, checksum, alive counter). :meth:`M8Codec.decode` never raises
for a bad frame: it returns a :class:`Rejection` whose reason the caller counts.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from pathlib import Path
from typing import NamedTuple, Union

import can

from . import mapping as mapping_mod
from .mapping import MODES, SIDES, FrameSpec


class Reason(str, enum.Enum):
    """Why a received frame was not used."""

    UNKNOWN_ID = "unknown_id"
    WRONG_DLC = "wrong_dlc"
    BAD_CHECKSUM = "bad_checksum"
    STALE_COUNTER = "stale_counter"
    DECODE_ERROR = "decode_error"
    ERROR_FRAME = "error_frame"

    def __str__(self) -> str:
        return self.value


class CommandFrame(NamedTuple):
    """A command frame (what the board receives); setpoints in bridge units (V or m/s)."""

    left: float
    right: float
    mode: str
    enable: bool
    counter: int | None
    timestamp: float


class FeedbackFrame(NamedTuple):
    """One side's motor feedback: track speed in m/s (mapping sign applied), motor rpm, current."""

    side: str
    speed: float
    rpm: float
    current: float        # A; NaN when the mapping names no current signal
    faults: int
    counter: int | None
    timestamp: float


class StatusFrame(NamedTuple):
    battery: float        # V; NaN when the mapping names no battery signal
    faults: int
    heartbeat: int | None
    timestamp: float


class Rejection(NamedTuple):
    reason: Reason
    arbitration_id: int
    detail: str


Decoded = Union[CommandFrame, FeedbackFrame, StatusFrame, Rejection]


class M8Codec:
    """Frames of the M8 board from ``dbc_path`` and ``mapping_path`` (relative: package share)."""

    def __init__(self, dbc_path: str | Path, mapping_path: str | Path):
        self.mapping = mapping_mod.load(dbc_path, mapping_path)
        self.track = self.mapping.track
        self._frames = self.mapping.frames
        self._by_id = {(f.frame_id, f.is_extended): f for f in self._frames.values()}
        self._last_counter: dict[str, int] = {}
        #: clamps performed by the encoders, total and per DBC signal name
        self.clamped = 0
        self.clamped_by_signal: Counter[str] = Counter()

    # ---------------------------------------------------------------- encode
    def encode_command(self, left: float, right: float, mode: str = "voltage",
                       enable: bool = True, counter: int = 0) -> can.Message:
        """The command frame for setpoints ``left``/``right`` (V in voltage mode, m/s in speed mode).

        Each setpoint is clamped to its DBC signal's range (counted in :attr:`clamped`);
        ``counter`` is taken modulo 2**counter_width; the checksum byte is filled.
        """
        if mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
        f = self._frames["command"]
        values = dict(f.defaults)
        for side, value in (("left", left), ("right", right)):
            self._put(f, values, side, self._setpoint_to_signal(f, side, mode, value))
        if "mode" in f.signals:
            values[f.signals["mode"]] = f.mode_values[mode]
        if "enable" in f.signals:
            values[f.signals["enable"]] = 1 if enable else 0
        return self._finish(f, values, counter)

    def encode_feedback(self, side: str, speed: float, current: float = 0.0, faults: int = 0,
                        counter: int = 0) -> can.Message:
        """One side's feedback frame (what the board sends); ``speed`` is track m/s."""
        if side not in SIDES:
            raise ValueError(f"side must be one of {list(SIDES)}, got {side!r}")
        f = self._frames["feedback_" + side]
        _finite("speed", speed)
        sig = self.track.sign(side) * (self.track.mps_to_rpm(speed) if f.speed_unit == "rpm" else speed)
        values = dict(f.defaults)
        self._put(f, values, "speed", sig)
        if "current" in f.signals:
            self._put(f, values, "current", _finite("current", current))
        self._put_bits(f, values, "faults", faults)
        return self._finish(f, values, counter)

    def encode_status(self, battery: float, faults: int = 0, heartbeat: int = 0) -> can.Message:
        """The board status frame (what the board sends)."""
        f = self._frames["status"]
        values = dict(f.defaults)
        if "battery" in f.signals:
            self._put(f, values, "battery", _finite("battery", battery))
        self._put_bits(f, values, "faults", faults)
        return self._finish(f, values, heartbeat)

    def _setpoint_to_signal(self, f: FrameSpec, side: str, mode: str, value: float) -> float:
        _finite(f"{side} setpoint", value)
        if mode == "speed" and f.speed_unit == "rpm":
            value = self.track.mps_to_rpm(value)
        return self.track.sign(side) * value

    def _put(self, f: FrameSpec, values: dict, quantity: str, value: float) -> None:
        name = f.signals[quantity]
        lo, hi = f.ranges[name]
        if value < lo or value > hi:
            value = lo if value < lo else hi
            self.clamped += 1
            self.clamped_by_signal[name] += 1
        values[name] = value

    @staticmethod
    def _put_bits(f: FrameSpec, values: dict, quantity: str, bits: int) -> None:
        if quantity not in f.signals:
            return
        name = f.signals[quantity]
        lo, hi = f.ranges[name]
        if isinstance(bits, bool) or not isinstance(bits, int) or not lo <= bits <= hi:
            raise ValueError(f"{quantity} must be an integer in [{lo:g}, {hi:g}] for '{name}', got {bits!r}")
        values[name] = bits

    @staticmethod
    def _finish(f: FrameSpec, values: dict, counter: int) -> can.Message:
        if f.counter is not None:
            values[f.counter] = int(counter) % f.counter_modulo
        data = bytearray(f.message.encode(values, scaling=True, strict=False))
        i = f.checksum_byte
        if i is not None:
            data[i] = f.checksum_fn(data[:i] + data[i + 1:])
        return can.Message(arbitration_id=f.frame_id, is_extended_id=f.is_extended,
                           data=data, dlc=len(data))

    # ---------------------------------------------------------------- decode
    def decode(self, msg: can.Message) -> Decoded:
        """The typed content of ``msg``, or a :class:`Rejection` saying why it is not usable."""
        aid = msg.arbitration_id
        if msg.is_error_frame:
            return Rejection(Reason.ERROR_FRAME, aid, "error frame")
        f = self._by_id.get((aid, bool(msg.is_extended_id)))
        if f is None:
            return Rejection(Reason.UNKNOWN_ID, aid, f"id 0x{aid:X} is not in the mapping")
        if msg.is_remote_frame:
            return Rejection(Reason.WRONG_DLC, aid, "remote frame carries no data")
        data = msg.data
        if msg.dlc != f.length or data is None or len(data) != f.length:
            return Rejection(Reason.WRONG_DLC, aid, f"{f.message.name}: dlc {msg.dlc} "
                                                    f"({0 if data is None else len(data)} bytes), expected {f.length}")
        i = f.checksum_byte
        if i is not None:
            expected = f.checksum_fn(data[:i] + data[i + 1:])
            if data[i] != expected:
                return Rejection(Reason.BAD_CHECKSUM, aid, f"{f.message.name}: checksum 0x{data[i]:02X}, "
                                                           f"expected 0x{expected:02X}")
        try:
            values = f.message.decode(bytes(data), decode_choices=False, scaling=True)
            event = self._event(f, values, msg.timestamp)
        except Exception as exc:  # any malformed content is a rejection, never a crash
            return Rejection(Reason.DECODE_ERROR, aid, f"{f.message.name}: {exc}")
        if f.counter is not None:
            c = int(values[f.counter]) % f.counter_modulo
            last = self._last_counter.get(f.section)
            self._last_counter[f.section] = c
            if last is not None:
                step = (c - last) % f.counter_modulo
                # A repeated value is a frozen sender; a step back (more than half the window)
                # is an old frame. Steps forward within half the window are lost frames: accepted.
                if step == 0 or step > f.counter_modulo // 2:
                    return Rejection(Reason.STALE_COUNTER, aid, f"{f.message.name}: counter {c} after {last}")
        return event

    def reset_counters(self) -> None:
        """Forget the last alive counter seen per frame (a new bus session, a rebooted board)."""
        self._last_counter.clear()

    def _value(self, f: FrameSpec, values: dict, quantity: str) -> float:
        name = f.signals[quantity]
        v = values[name]
        lo, hi = f.ranges[name]
        if not lo <= v <= hi:  # also refuses NaN from a float signal
            raise ValueError(f"{name}={v} outside its range [{lo:g}, {hi:g}]")
        return v

    def _event(self, f: FrameSpec, values: dict, timestamp: float) -> Decoded:
        counter = int(values[f.counter]) % f.counter_modulo if f.counter is not None else None
        faults = int(values[f.signals["faults"]]) if "faults" in f.signals else 0
        if f.section == "command":
            mode = "voltage"
            if "mode" in f.signals:
                raw = int(values[f.signals["mode"]])
                names = [m for m, r in f.mode_values.items() if r == raw]
                if not names:
                    raise ValueError(f"mode value {raw} is not in mode_values {f.mode_values}")
                mode = names[0]
            sides = []
            for side in SIDES:
                v = self.track.sign(side) * self._value(f, values, side)
                if mode == "speed" and f.speed_unit == "rpm":
                    v = self.track.rpm_to_mps(v)
                sides.append(float(v))
            enable = bool(values[f.signals["enable"]]) if "enable" in f.signals else True
            return CommandFrame(sides[0], sides[1], mode, enable, counter, timestamp)
        if f.section == "status":
            battery = float(self._value(f, values, "battery")) if "battery" in f.signals else math.nan
            return StatusFrame(battery, faults, counter, timestamp)
        side = f.section[len("feedback_"):]
        raw = self.track.sign(side) * float(self._value(f, values, "speed"))
        if f.speed_unit == "rpm":
            rpm, speed = raw, self.track.rpm_to_mps(raw)
        else:
            rpm, speed = self.track.mps_to_rpm(raw), raw
        current = float(self._value(f, values, "current")) if "current" in f.signals else math.nan
        return FeedbackFrame(side, speed, rpm, current, faults, counter, timestamp)


def _finite(what: str, value: float) -> float:
    """``value`` as a float; ValueError naming ``what`` if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not math.isfinite(v):
        raise ValueError(f"{what} must be a finite number, got {value!r}")
    return v
