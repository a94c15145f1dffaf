"""The bridge's quantities named in the DBC: load ``m8_mapping.yaml`` and check it against the DBC.

Nothing about the M8 frame layout lives in code. The DBC says where the bits are (cantools packs
them); the mapping says which DBC message and signal carries each quantity the bridge knows
(command left/right, mode, enable, alive counter, checksum; per-side feedback speed, current and
fault bits; board battery, faults and heartbeat), which checksum algorithm and counter width
the board uses, and how motor rpm becomes track m/s. :func:`load` refuses, at start, a mapping
that names anything the DBC lacks, with a :class:`ParameterError` naming each such name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import cantools

from ..core import resources
from ..core.params import ParameterError, load_yaml, positive, spec, validate
from ..interfaces import TRACK_LABELS
from . import checksum as checksum_mod

#: The board's two sides: the tracks, in the order of the ROS interface.
SIDES = TRACK_LABELS
MODES = ("voltage", "speed")
SPEED_UNITS = ("m/s", "rpm")

# Per section: quantities that must name a signal, quantities that may be null/absent (the
# board's frame lacks them), and the section's options (not signal names).
_SECTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    "command": (("left", "right"), ("mode", "enable", "counter", "checksum"),
                ("mode_values", "speed_unit", "counter_width")),
    "feedback_left": (("speed",), ("current", "faults", "counter", "checksum"),
                      ("speed_unit", "counter_width", "fault_bits")),
    "feedback_right": (("speed",), ("current", "faults", "counter", "checksum"),
                       ("speed_unit", "counter_width", "fault_bits")),
    "status": ((), ("battery", "faults", "heartbeat", "checksum"),
               ("counter_width", "fault_bits")),
}
# The quantity that is the alive counter of each section (status calls it heartbeat).
_COUNTER_OF = {"command": "counter", "feedback_left": "counter", "feedback_right": "counter",
               "status": "heartbeat"}
_TOP_LEVEL = ("track", "integrity", *_SECTIONS)


@dataclass(frozen=True)
class TrackUnits:
    """Motor shaft to track surface: v = sign * rpm * 2*pi/60 * wheel_radius / gear_ratio."""

    gear_ratio: float = positive(30.0, doc="motor revolutions per drive-sprocket revolution")
    wheel_radius: float = positive(0.09, unit="m", doc="drive sprocket radius (0.18 m diameter)")
    left_sign: int = spec(1, choices=(1, -1),
                          doc="-1 if the left motor is mounted mirrored (positive rpm drives it backward)")
    right_sign: int = spec(1, choices=(1, -1),
                           doc="-1 if the right motor is mounted mirrored (positive rpm drives it backward)")

    def sign(self, side: str) -> int:
        return self.left_sign if side == "left" else self.right_sign

    def rpm_to_mps(self, rpm: float) -> float:
        """Motor shaft rpm to track surface speed in m/s (no side sign)."""
        return rpm * (2.0 * math.pi / 60.0) * self.wheel_radius / self.gear_ratio

    def mps_to_rpm(self, v: float) -> float:
        """Track surface speed in m/s to motor shaft rpm (no side sign)."""
        return v * self.gear_ratio / self.wheel_radius * (60.0 / (2.0 * math.pi))


@dataclass(frozen=True)
class Integrity:
    checksum: str = spec("xor8", choices=tuple(checksum_mod.ALGORITHMS),
                         doc="checksum over the frame's other bytes")
    counter_width: int = spec(4, lo=1, hi=32, doc="alive counter bits (wraps at 2**width); "
                                                  "a section may override it")


@dataclass(frozen=True)
class FrameSpec:
    """One mapped DBC message, ready for the codec."""

    section: str                       # command, feedback_left, feedback_right, status
    message: Any                       # cantools Message
    signals: dict[str, str]            # quantity -> signal name (only those present)
    ranges: dict[str, tuple[float, float]]  # signal name -> encodable (lo, hi), on the raw grid
    defaults: dict[str, float]         # every signal of the message -> value when not set
    counter: str | None                # signal name of the alive counter / heartbeat
    counter_modulo: int                # 2**counter_width
    checksum_byte: int | None          # index of the checksum byte in the payload
    checksum_fn: Callable | None
    speed_unit: str | None = None
    mode_values: dict[str, int] = dataclasses.field(default_factory=dict)
    fault_bits: dict[int, str] = dataclasses.field(default_factory=dict)

    @property
    def frame_id(self) -> int:
        return self.message.frame_id

    @property
    def is_extended(self) -> bool:
        return bool(self.message.is_extended_frame)

    @property
    def length(self) -> int:
        return self.message.length


@dataclass(frozen=True)
class M8Mapping:
    dbc_path: Path
    mapping_path: Path
    track: TrackUnits
    integrity: Integrity
    frames: dict[str, FrameSpec]       # by section

    def fault_names(self, section: str, bits: int) -> list[str]:
        """The names of the set bits of a fault field (``bit<N>`` where the mapping names none)."""
        names = self.frames[section].fault_bits
        return [names.get(k, f"bit{k}") for k in range(max(bits.bit_length(), 0)) if bits >> k & 1]


def _signal_range(sig) -> tuple[float, float]:
    """The physical values a signal can carry: DBC [min|max] within the raw range, on the grid."""
    if sig.is_float:
        big = 3.4e38 if sig.length == 32 else 1.7e308
        lo = sig.minimum if sig.minimum is not None else -big
        hi = sig.maximum if sig.maximum is not None else big
        return float(lo), float(hi)
    if sig.is_signed:
        raw_lo, raw_hi = -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    else:
        raw_lo, raw_hi = 0, (1 << sig.length) - 1
    scale, offset = float(sig.scale), float(sig.offset)
    if sig.minimum is not None and sig.maximum is not None and not (sig.minimum == sig.maximum == 0):
        # DBC [min|max] (in physical units) on the raw grid, inward: never a value above max.
        r1, r2 = (sig.minimum - offset) / scale, (sig.maximum - offset) / scale
        r_lo, r_hi = min(r1, r2), max(r1, r2)
        raw_lo = max(raw_lo, math.ceil(r_lo - 1e-9))
        raw_hi = min(raw_hi, math.floor(r_hi + 1e-9))
    p1, p2 = raw_lo * scale + offset, raw_hi * scale + offset
    return min(p1, p2), max(p1, p2)


def _checksum_byte(message, sig) -> int | None:
    """Index of the byte the checksum signal occupies alone, found by encoding (any byte order)."""
    base = {s.name: 0 for s in message.signals}
    lo = message.encode(base, scaling=False, strict=False)
    base[sig.name] = -1 if sig.is_signed else (1 << sig.length) - 1   # all of its bits set
    hi = message.encode(base, scaling=False, strict=False)
    diff = [i for i in range(message.length) if lo[i] != hi[i]]
    if len(diff) == 1 and hi[diff[0]] ^ lo[diff[0]] == 0xFF:
        return diff[0]
    return None


def _load_dbc(path: Path):
    try:
        return cantools.database.load_file(str(path), strict=True)
    except FileNotFoundError:
        raise ParameterError(f"DBC file '{path}' does not exist") from None
    except Exception as exc:  # cantools raises several parse error types
        raise ParameterError(f"DBC file '{path}' cannot be read: {exc}") from exc


def load(dbc_path: str | Path, mapping_path: str | Path) -> M8Mapping:
    """Read the DBC and the mapping (relative paths via ``resources.resolve``) and check them."""
    dbc_path, mapping_path = resources.resolve(dbc_path), resources.resolve(mapping_path)
    db = _load_dbc(dbc_path)
    doc = load_yaml(mapping_path)
    where = f"mapping '{mapping_path}'"
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{where}: expected a mapping of sections {list(_TOP_LEVEL)}")
    problems = [f"unknown section '{k}' (known: {list(_TOP_LEVEL)})" for k in doc if k not in _TOP_LEVEL]
    problems += [f"missing section '{k}'" for k in _SECTIONS if k not in doc]

    track = integrity = None
    try:
        track = validate(TrackUnits, doc.get("track") or {}, where="track")
    except ParameterError as exc:
        problems.append(str(exc))
    try:
        integrity = validate(Integrity, doc.get("integrity") or {}, where="integrity")
    except ParameterError as exc:
        problems.append(str(exc))

    frames: dict[str, FrameSpec] = {}
    for section in _SECTIONS:
        if section in doc:
            frame = _section(db, dbc_path, section, doc[section], integrity, problems)
            if frame is not None:
                frames[section] = frame
    seen: dict[tuple[int, bool], str] = {}
    for section, frame in frames.items():
        key = (frame.frame_id, frame.is_extended)
        if key in seen:
            problems.append(f"'{section}' and '{seen[key]}' both name message '{frame.message.name}'")
        seen[key] = section
    if problems:
        raise ParameterError(f"{where} against DBC '{dbc_path}': " + "; ".join(problems))
    return M8Mapping(dbc_path, mapping_path, track, integrity, frames)


def _section(db, dbc_path, section, body, integrity, problems) -> FrameSpec | None:
    required, optional, options = _SECTIONS[section]
    if not isinstance(body, Mapping):
        problems.append(f"section '{section}' must be a mapping")
        return None
    known = ("message", *required, *optional, *options)
    problems += [f"{section}: unknown key '{k}' (known: {list(known)})" for k in body if k not in known]
    name = body.get("message")
    if not isinstance(name, str):
        problems.append(f"{section}: 'message' must name a DBC message")
        return None
    try:
        message = db.get_message_by_name(name)
    except KeyError:
        problems.append(f"{section}: message '{name}' is not in DBC '{dbc_path}' "
                        f"(it has: {sorted(m.name for m in db.messages)})")
        return None
    by_name = {s.name: s for s in message.signals}
    signals: dict[str, str] = {}
    for q in (*required, *optional):
        value = body.get(q)
        if value is None:
            if q in required:
                problems.append(f"{section}.{q}: required, names the DBC signal carrying it")
            continue
        if not isinstance(value, str):
            problems.append(f"{section}.{q}: must be a signal name, got {value!r}")
        elif value not in by_name:
            problems.append(f"{section}.{q}: signal '{value}' is not in message '{name}' "
                            f"(it has: {sorted(by_name)})")
        elif value in signals.values():
            problems.append(f"{section}.{q}: signal '{value}' is already mapped to another quantity")
        else:
            signals[q] = value

    ranges = {s.name: _signal_range(s) for s in message.signals}
    defaults = {}
    for s in message.signals:
        lo, hi = ranges[s.name]
        start = float(s.initial) if isinstance(s.initial, (int, float)) else 0.0
        defaults[s.name] = min(max(start, lo), hi)

    checksum_byte = checksum_fn = None
    if "checksum" in signals:
        sig = by_name[signals["checksum"]]
        checksum_byte = _checksum_byte(message, sig)
        if checksum_byte is None or sig.is_signed or sig.scale != 1 or sig.offset != 0:
            problems.append(f"{section}.checksum: signal '{sig.name}' must be an unsigned, unscaled "
                            f"8-bit signal filling one byte")
        checksum_fn = checksum_mod.get(integrity.checksum) if integrity else None

    counter, modulo = signals.get(_COUNTER_OF[section]), 1
    width = body.get("counter_width", integrity.counter_width if integrity else 1)
    if isinstance(width, bool) or not isinstance(width, int) or not 1 <= width <= 32:
        problems.append(f"{section}.counter_width: must be an integer in 1..32, got {width!r}")
    elif counter is not None:
        sig = by_name[counter]
        if sig.is_signed or sig.is_float or sig.scale != 1 or sig.offset != 0 or sig.length < width:
            problems.append(f"{section}: counter signal '{counter}' must be unsigned, unscaled and "
                            f"at least counter_width={width} bits (it has {sig.length})")
        modulo = 1 << width

    speed_unit = body.get("speed_unit", "rpm" if section.startswith("feedback") else "m/s")
    if "speed_unit" in options and speed_unit not in SPEED_UNITS:
        problems.append(f"{section}.speed_unit: must be one of {list(SPEED_UNITS)}, got {speed_unit!r}")

    mode_values: dict[str, int] = {}
    if section == "command" and "mode" in signals:
        mv = body.get("mode_values")
        lo, hi = ranges[signals["mode"]]
        if not isinstance(mv, Mapping) or set(mv) != set(MODES):
            problems.append(f"command.mode_values: must map exactly {list(MODES)} to the raw values "
                            f"of '{signals['mode']}', got {mv!r}")
        else:
            for mode, raw in mv.items():
                if isinstance(raw, bool) or not isinstance(raw, int) or not lo <= raw <= hi:
                    problems.append(f"command.mode_values.{mode}: must be an integer in "
                                    f"[{lo:g}, {hi:g}] of '{signals['mode']}', got {raw!r}")
            mode_values = {str(k): int(v) for k, v in mv.items()}

    fault_bits: dict[int, str] = {}
    fb = body.get("fault_bits") or {}
    if not isinstance(fb, Mapping):
        problems.append(f"{section}.fault_bits: must map bit numbers to names")
    else:
        for bit, label in fb.items():
            if isinstance(bit, bool) or not isinstance(bit, int) or bit < 0 or not isinstance(label, str):
                problems.append(f"{section}.fault_bits: entry {bit!r}: {label!r} must be <bit number>: <name>")
            else:
                fault_bits[bit] = label

    return FrameSpec(section=section, message=message, signals=signals, ranges=ranges,
                     defaults=defaults, counter=counter, counter_modulo=modulo,
                     checksum_byte=checksum_byte, checksum_fn=checksum_fn,
                     speed_unit=speed_unit if "speed_unit" in options else None,
                     mode_values=mode_values, fault_bits=fault_bits)
