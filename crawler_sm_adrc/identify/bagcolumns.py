"""A bag's long topics as numpy columns: the fields identification reads, decoded all at once.

Deserialising a 10-minute bag message by message (rosbags, ~240 000 messages) costs minutes;
the topics identification reads are long runs of one fixed layout (an odometry, joint states or
a labelled command array of the same sizes every period), so each field sits at one byte offset
in every message of the run. :func:`read_columns` groups a topic's messages by layout (same
length, same bytes where the message holds no number: sizes, strings, labels, joint names),
finds each field's offset once per group (it changes the field in one deserialised message,
serialises it again and sees which bytes moved), reads the field of every message of the group
at once, and checks it against messages decoded one by one (the first, the last and a spread
between); a mismatch, or a message it cannot probe, and that group is decoded one by one. The bag itself is read by :mod:`crawler_sm_adrc.trials.bagread`
(its tolerant record reader, ``raw_records``); short topics come back as messages, as ``read_bag`` gives them.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path as FilePath
from typing import Callable, Mapping, Sequence

import numpy as np

from ..trials import bagread
from ..trials.bagread import Bag, BagError

#: A field: its path in the message (attribute names and sequence indices) and its numpy type.
Field = tuple[tuple, str]
#: A layout: a deserialised message -> {column: Field} that message holds (or None: none).
Layout = Callable[[object], "dict[str, Field] | None"]
CHECKS = 16            # messages decoded one by one to check the columns of one layout


@dataclasses.dataclass
class Columns:
    """One topic: receive times (ns) and each asked field, one value per message, time order."""

    t: np.ndarray
    fields: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.t)


def _get(msg, path):
    for p in path:
        msg = msg[p] if isinstance(p, int) else getattr(msg, p)
    return msg


def _set(msg, path, value):
    for p in path[:-1]:
        msg = msg[p] if isinstance(p, int) else getattr(msg, p)
    last = path[-1]
    if isinstance(last, int):
        msg[last] = value
    else:
        setattr(msg, last, value)


def _flip(msg, wide: bool):
    """Change every number of a message in place (each byte of a float or an array element;
    an integer within its likely width), leaving strings and sizes alone."""
    for name in msg.__dataclass_fields__:
        if name.startswith("__"):
            continue
        value = getattr(msg, name)
        if isinstance(value, bool) or isinstance(value, str):
            continue
        if isinstance(value, float):
            setattr(msg, name, float(np.frombuffer(bytes(b ^ 0x5A for b in np.float64(value).tobytes()), "<f8")[0]))
        elif isinstance(value, int):
            setattr(msg, name, value ^ (0x15A5A5A5 if wide else 0x5A))
        elif isinstance(value, np.ndarray):
            if value.dtype.kind in "fiu" and value.size:
                value.view(np.uint8)[...] ^= 0x5A
        elif isinstance(value, list):
            for item in value:
                if hasattr(item, "__dataclass_fields__"):
                    _flip(item, wide)
        elif hasattr(value, "__dataclass_fields__"):
            _flip(value, wide)


def _structure(ts, raw: bytes, msgtype: str) -> np.ndarray | None:
    """The bytes of a message that are not numbers (sizes, strings, padding): a bool mask.

    Two messages of one length whose such bytes agree have one layout: every field at the same
    offset. None if the message cannot be probed (then its topic is decoded one by one)."""
    import copy

    raw_u8 = np.frombuffer(raw, np.uint8)
    for wide in (True, False):
        probe = copy.deepcopy(ts.deserialize_cdr(raw, msgtype))
        try:
            _flip(probe, wide)
            new = np.frombuffer(ts.serialize_cdr(probe, msgtype), np.uint8)
        except Exception:      # noqa: BLE001 - an integer too narrow for the wide pattern
            continue
        if len(new) == len(raw_u8):
            return new == raw_u8
    return None


def _offsets(ts, raw: bytes, msgtype: str, fields: Mapping[str, Field]):
    """Byte offset of each field in messages of this layout, or None (a field not there)."""
    import copy

    msg = ts.deserialize_cdr(raw, msgtype)
    out = {}
    for name, (path, dtype) in fields.items():
        try:
            old = _get(msg, path)
            probe = copy.deepcopy(msg)
            size = np.dtype(dtype).itemsize
            # a value whose bytes all differ from the field's own
            new = np.frombuffer(bytes(b ^ 0x5A for b in np.array(old, dtype).tobytes()), dtype)[0]
            _set(probe, path, new.item())
            moved = np.flatnonzero(np.frombuffer(ts.serialize_cdr(probe, msgtype), np.uint8)
                                   != np.frombuffer(raw, np.uint8))
        except (AttributeError, IndexError, TypeError, ValueError):
            return None
        if len(moved) != size or moved[-1] - moved[0] != size - 1:
            return None
        out[name] = int(moved[0])
    return out


def _decode(ts, msgtype: str, raws: Sequence[bytes], names: Sequence[str], layout: Layout) -> dict[str, np.ndarray]:
    """Every field of every message: by offsets per layout (one length), checked; else one by one."""
    n = len(raws)
    out = {name: np.full(n, np.nan) for name in names}
    lengths = np.fromiter((len(r) for r in raws), np.int64, n)

    def one(i):
        m = ts.deserialize_cdr(raws[i], msgtype)
        fields = layout(m) or {}
        for name, (path, _) in fields.items():
            out[name][i] = float(_get(m, path))

    groups = []
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        structure = _structure(ts, raws[idx[0]], msgtype)
        if structure is None:
            groups.append((idx, False))
            continue
        # split by the non-number bytes: one layout per group (a label, a joint name or its
        # order may change without changing the length)
        block = np.frombuffer(b"".join(raws[i] for i in idx), np.uint8).reshape(len(idx), length)
        _, first, which = np.unique(block[:, structure], axis=0, return_index=True, return_inverse=True)
        for g in np.argsort(first):
            groups.append((idx[which.ravel() == g], True))
    for idx, probed in groups:
        length = lengths[idx[0]]
        fields = layout(ts.deserialize_cdr(raws[idx[0]], msgtype)) if probed else None
        offsets = _offsets(ts, raws[idx[0]], msgtype, fields) if fields else None
        if offsets is not None:
            block = np.frombuffer(b"".join(raws[i] for i in idx), np.uint8).reshape(len(idx), length)
            for name, (_, dtype) in fields.items():
                o, size = offsets[name], np.dtype(dtype).itemsize
                out[name][idx] = np.ascontiguousarray(block[:, o:o + size]).view(dtype)[:, 0]
            for k in np.unique(np.linspace(0, len(idx) - 1, min(CHECKS, len(idx))).astype(int)):
                m = ts.deserialize_cdr(raws[idx[k]], msgtype)
                if layout(m) != fields or any(not _same(float(_get(m, p)), out[nm][idx[k]])
                                              for nm, (p, _) in fields.items()):
                    offsets = None      # not one layout after all: these one by one
                    break
        if offsets is None:
            for i in idx:
                one(i)
    return out


def _same(a: float, b: float) -> bool:
    return a == b or (a != a and b != b)


def read_columns(path, select: Callable[[str, str], object]) -> tuple[Bag, dict[str, Columns]]:
    """Read ``path`` once. ``select(topic, msgtype)`` says what to do with a topic: None (skip
    it), ``"messages"`` (deserialise each: the returned Bag's ``messages``) or ``(column
    names, layout)`` (a :class:`Columns`; NaN where a message's layout does not hold a column).
    The Bag's ``types`` has every topic read.

    Exact duplicates (the same bytes twice on a topic with a header) are dropped and counted
    in the notes, as read_bag does.
    """
    path = FilePath(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    notes: list[str] = []
    files = [path] if path.is_file() else bagread.storage_files(path)
    if not files:
        raise BagError(f"{path}: not a rosbag2 bag (no .mcap/.db3 file)")
    choice: dict[tuple[str, str], object] = {}
    rows = []
    for f in files:
        for r in bagread.raw_records(f, notes):
            key = (r[0], r[1])
            if key not in choice:
                choice[key] = select(*key)
            if choice[key] is not None:
                rows.append(r)
    types: dict[str, str] = {}
    for topic, msgtype, _, _, _ in rows:
        types.setdefault(topic, msgtype)
    ts = bagread.typestore_for({(r[1], r[2]) for r in rows}, notes)
    by_topic: dict[str, list] = {t: [] for t in types}
    for r in sorted(rows, key=lambda r: r[3]):
        if r[1] == types[r[0]] and r[1] in ts.fielddefs:
            by_topic[r[0]].append((r[3], bytes(r[4])))
    dropped = {}
    for topic, items in by_topic.items():
        # a message with a header is the same message when the same bytes come twice; one
        # without, only when also received at the same instant (a constant value repeats)
        stamped = any(f[0] == "header" for f in ts.fielddefs[types[topic]][1])
        seen, keep = set(), []
        for t, raw in items:
            key = hashlib.blake2b(raw, digest_size=16).digest()
            key = key if stamped else (t, key)
            if key in seen:
                dropped[topic] = dropped.get(topic, 0) + 1
                continue
            seen.add(key)
            keep.append((t, raw))
        by_topic[topic] = keep
    if dropped:
        notes.append("duplicate messages dropped: " + ", ".join(f"{t} {n}" for t, n in sorted(dropped.items())))
    cols, msgs = {}, {}
    for topic, items in by_topic.items():
        what = choice[(topic, types[topic])]
        if what != "messages":
            names, layout = what
            t = np.array([i[0] for i in items], np.int64)
            cols[topic] = Columns(t, _decode(ts, types[topic], [i[1] for i in items], names, layout))
        else:
            msgs[topic] = [(t, ts.deserialize_cdr(raw, types[topic])) for t, raw in items]
    bag = Bag(path=path, storage="", files=files, types=types, messages=msgs, notes=notes,
              listed_counts=None, duplicates=dropped)
    return bag, cols
