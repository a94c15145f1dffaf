"""Read a rosbag2 bag (MCAP or sqlite3) into Python objects, without ROS, tolerating crashes.

:func:`read_bag` returns every message deserialized (rosbags' typestore, from the definitions
the bag carries), per topic in time order, plus ``notes``: what was wrong with the bag and how
it was read anyway. Messages come from the storage files themselves, not from metadata.yaml, so
a bag whose recorder was killed reads the same with a stale or missing metadata.yaml:

* an MCAP file without summary, or one cut off mid-record, is scanned record by record up to
  its last complete one (``mcap``'s stream reader);
* a file in the directory but not in metadata.yaml (a split after the last refresh) is read;
* exact duplicates (the same bytes on a topic twice: a bag merged or recorded twice) are
  dropped and counted.

Bad input raises :class:`BagError` (a ValueError) with a message naming the problem.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path as FilePath
from typing import Iterable, Iterator

from rosbags.interfaces import Connection
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

STORAGE_SUFFIXES = (".mcap", ".db3")


class BagError(ValueError):
    """The input is not a readable bag (the message says why)."""


@dataclasses.dataclass
class Bag:
    """What :func:`read_bag` found. Times are the bag's receive timestamps in ns."""

    path: FilePath
    storage: str                                   # 'mcap', 'sqlite3' or 'mixed'
    files: list[FilePath]
    types: dict[str, str]                          # topic -> message type
    messages: dict[str, list[tuple[int, object]]]  # topic -> [(t_ns, message)], time order
    notes: list[str]
    listed_counts: dict[str, int] | None           # metadata.yaml's counts (None: no metadata)
    duplicates: dict[str, int]

    def count(self, topic: str) -> int:
        return len(self.messages.get(topic, ()))

    @property
    def total(self) -> int:
        return sum(len(v) for v in self.messages.values())

    def find(self, name: str, namespace: str | None = None) -> list[str]:
        """Topics named ``name`` (relative: 'odom', 'guidance/tracking_error') in any namespace,
        or only in ``namespace``; '/diagnostics' (absolute) matches itself only."""
        if name.startswith("/"):
            return [t for t in self.types if t == name]
        if namespace is not None:
            ns = "/" + namespace.strip("/")
            want = (ns.rstrip("/") + "/" + name) if ns != "/" else "/" + name
            return [t for t in self.types if t == want]
        return sorted(t for t in self.types if t == "/" + name or t.endswith("/" + name))


def storage_files(path: FilePath) -> list[FilePath]:
    """The storage files of a bag directory, in split order (metadata.yaml not consulted)."""
    return sorted((p for p in path.iterdir() if p.is_file() and p.suffix in STORAGE_SUFFIXES),
                  key=lambda p: _split_index(p))


def _split_index(p: FilePath):
    stem = p.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else -1, p.name)


def _listed(path: FilePath, notes: list[str]) -> tuple[list[str], dict[str, int] | None]:
    meta = path / "metadata.yaml"
    if not meta.is_file():
        return [], None
    from ruamel.yaml import YAML

    try:
        doc = YAML(typ="safe").load(meta.read_text(encoding="utf8"))
        info = doc["rosbag2_bagfile_information"]
        files = [FilePath(f).name for f in info.get("relative_file_paths", [])]
        counts = {t["topic_metadata"]["name"]: int(t["message_count"])
                  for t in info.get("topics_with_message_count", [])}
        if info.get("compression_mode", "") == "file":
            raise BagError(f"{path}: file-compressed bags (compression_mode 'file') are not "
                           f"supported; decompress with 'ros2 bag convert' first")
        return files, counts
    except BagError:
        raise
    except Exception as exc:  # unreadable YAML: the storage files still hold the messages
        why = " ".join(str(exc).split())   # YAML errors span lines: one line here
        why = why if len(why) <= 160 else why[:157] + "..."
        notes.append(f"metadata.yaml is unreadable ({type(exc).__name__}: {why}); read the storage "
                     f"files directly")
        return [], None


def _rosbags_reader(file: FilePath):
    reader = (McapReader if file.suffix == ".mcap" else Sqlite3Reader)(file)
    reader.open()
    try:
        for conn, t, raw in reader.messages(reader.connections):
            yield conn.topic, conn.msgtype, conn.msgdef.data, t, raw
    finally:
        reader.close()


def _scan_mcap(file: FilePath, notes: list[str], why: str):
    """Every complete record of an MCAP file, in file order, to the first broken one."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels, n = {}, {}, 0
    size = file.stat().st_size
    with open(file, "rb") as f:
        try:
            for rec in StreamReader(f, record_size_limit=size + 1).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    ch = channels[rec.channel_id]
                    sc = schemas.get(ch.schema_id)
                    n += 1
                    yield (ch.topic, sc.name if sc else "", sc.data.decode() if sc else "",
                           rec.log_time, rec.data)
            notes.append(f"{file.name} was not closed ({why}); all of its {n} messages read by "
                         f"a linear scan")
        except Exception as exc:  # truncated or garbage tail: the bag ends at the last record
            notes.append(f"{file.name} ends in an unfinished record ({type(exc).__name__}) at "
                         f"byte {f.tell()} of {size}: the recorder was killed or the disk is "
                         f"full; read {n} messages up to the last complete chunk")


def raw_records(file: FilePath, notes: list[str]):
    """(topic, type, definition, t, raw) of one storage file, the tolerant way if needed."""
    try:
        return list(_rosbags_reader(file))
    except Exception as exc:
        if file.suffix != ".mcap":
            raise BagError(f"{file}: not a readable sqlite3 bag file ({exc})") from None
        if file.stat().st_size < 8:
            notes.append(f"{file.name} is empty (the recorder stopped before its first write)")
            return []
        with open(file, "rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise BagError(f"{file}: not an MCAP file (bad magic)") from None
        return list(_scan_mcap(file, notes, str(exc).rstrip(".")))


def typestore_for(definitions: Iterable[tuple[str, str]], notes: list[str]):
    """Jazzy's typestore plus the (type, definition) pairs a bag carries that it lacks; a
    definition it cannot parse is said in ``notes`` and its topics skipped."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    extra = {}
    for msgtype, text in definitions:
        if msgtype in ts.fielddefs or not text:
            continue
        try:
            extra.update(get_types_from_msg(text, msgtype))
        except Exception as exc:
            notes.append(f"type {msgtype}: definition not understood ({exc}); its topics are skipped")
    if extra:
        ts.register({k: v for k, v in extra.items() if k not in ts.fielddefs})
    return ts


def _stamped(msg) -> bool:
    return hasattr(msg, "header") and hasattr(msg.header, "stamp")


def read_bag(path, topics: Iterable[str] | None = None) -> Bag:
    """Read a bag directory (or one .mcap/.db3 file). ``topics``: only these names."""
    path = FilePath(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    notes: list[str] = []
    if path.is_file():
        if path.suffix not in STORAGE_SUFFIXES:
            raise BagError(f"{path}: not a bag (expected a rosbag2 directory, .mcap or .db3)")
        files, listed, counts = [path], [], None
    else:
        listed, counts = _listed(path, notes)
        files = storage_files(path)
        if not files:
            unreadable = next((n for n in notes if n.startswith("metadata.yaml is unreadable")), None)
            what = ("metadata.yaml but no .mcap/.db3 file" if counts is not None else
                    unreadable.split("; ")[0] + " and there is no .mcap/.db3 file" if unreadable
                    else "no metadata.yaml and no .mcap/.db3 file")
            raise BagError(f"{path}: not a rosbag2 bag ({what})")
        if counts is None and not any(n.startswith("metadata.yaml is unreadable") for n in notes):
            notes.append("no metadata.yaml (recorder killed before writing it?); read the "
                         "storage files directly")
        missing = [n for n in listed if not (path / n).is_file()]
        if missing:
            notes.append(f"metadata.yaml lists files that are missing: {missing}")
        unlisted = [f.name for f in files if listed and f.name not in listed]
        if unlisted:
            notes.append(f"files not in metadata.yaml (written after its last refresh): {unlisted}")
    wanted = None if topics is None else set(topics)
    rows = []
    for f in files:
        rows.extend(r for r in raw_records(f, notes) if wanted is None or r[0] in wanted)
    suffixes = {f.suffix for f in files}
    storage = "mixed" if len(suffixes) > 1 else {".mcap": "mcap", ".db3": "sqlite3"}[suffixes.pop()]
    types: dict[str, str] = {}
    for topic, msgtype, _, _, _ in rows:
        if types.setdefault(topic, msgtype) != msgtype:
            notes.append(f"topic {topic} has two types ({types[topic]}, {msgtype}); "
                         f"only {types[topic]} is read")
    ts = typestore_for({(r[1], r[2]) for r in rows}, notes)
    messages: dict[str, list[tuple[int, object]]] = {t: [] for t in types}
    seen: dict[str, set] = {t: set() for t in types}
    duplicates: dict[str, int] = {}
    bad: dict[str, int] = {}
    for topic, msgtype, _, t, raw in sorted(rows, key=lambda r: r[3]):
        if msgtype != types[topic] or msgtype not in ts.fielddefs:
            continue
        try:
            msg = ts.deserialize_cdr(bytes(raw), msgtype)
        except Exception:
            bad[topic] = bad.get(topic, 0) + 1
            continue
        # Stamped messages: the same bytes twice are the same message. Unstamped: only if
        # also received at the same instant (a constant value repeats legitimately).
        key = hashlib.blake2b(bytes(raw), digest_size=16).digest()
        key = key if _stamped(msg) else (t, key)
        if key in seen[topic]:
            duplicates[topic] = duplicates.get(topic, 0) + 1
            continue
        seen[topic].add(key)
        messages[topic].append((t, msg))
    for topic, n in bad.items():
        notes.append(f"{topic}: {n} messages could not be deserialized and were skipped")
    if duplicates:
        notes.append("duplicate messages dropped: " +
                     ", ".join(f"{t} {n}" for t, n in sorted(duplicates.items())))
    if counts is not None:
        short = {t: (n, len(messages.get(t, ()))) for t, n in counts.items()
                 if (wanted is None or t in wanted) and len(messages.get(t, ())) + duplicates.get(t, 0) < n}
        if short:
            notes.append("fewer messages than metadata.yaml lists (cut short?): " +
                         ", ".join(f"{t} {got}/{n}" for t, (n, got) in sorted(short.items())))
    return Bag(path=path, storage=storage, files=files, types=types, messages=messages,
               notes=notes, listed_counts=counts, duplicates=duplicates)


def iter_connections(path) -> Iterator[Connection]:
    """The connections (topic, type, QoS) of each storage file of a closed bag (for tests)."""
    for f in storage_files(FilePath(path)):
        reader = (McapReader if f.suffix == ".mcap" else Sqlite3Reader)(f)
        reader.open()
        try:
            yield from reader.connections
        finally:
            reader.close()
