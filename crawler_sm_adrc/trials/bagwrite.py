"""A rosbag2 directory writer that survives ``kill -9``: small flushed chunks, live metadata.yaml.

Built on the ``rosbags`` storage writers (the rosbag2 MCAP and sqlite3 formats, message
definitions and RIHS01 type hashes from its typestore); no rclpy, so tests and laptop tools can
write bags too. What it adds to ``rosbags.rosbag2.Writer``:

* **Flushes.** Every ``flush_period`` seconds the pending MCAP chunk is closed and written and
  the file flushed to the kernel (sqlite3: the transaction committed). After each flush the MCAP
  file ends in a Data End + Footer without a summary section (``summary_start = 0``, valid per
  the MCAP spec): any MCAP reader opens it by a linear scan. The next flush writes over that
  tail, so during a flush (a few ms) the file is briefly unfinished; :mod:`.bagread` reads such a
  file up to its last complete chunk.
* **Metadata early.** ``metadata.yaml`` is written at the first topic, refreshed at every new
  topic and every ``metadata_period``, atomically (tmp + rename), and finally at close: after a
  crash it is at most ``metadata_period`` old (message counts a little low; every topic listed).
* **Splits** by duration and/or size into ``<bag>_0.mcap``, ``<bag>_1.mcap`` ... as
  ``ros2 bag record`` names them; each finished part is closed with its full summary.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path as FilePath
from typing import Callable, Sequence

from rosbags.interfaces import (Connection, ConnectionExtRosbag2, MessageDefinition,
                                MessageDefinitionFormat, Qos, QosDurability, QosHistory,
                                QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
import yaml

STORAGES = ("mcap", "sqlite3")
_EXT = {"mcap": ".mcap", "sqlite3": ".db3"}
# MCAP Data End (op 0x0F, crc 0) + Footer (op 0x02, no summary, crc 0) + closing magic.
_MCAP_TAIL = (b"\x0f" + (4).to_bytes(8, "little") + bytes(4)
              + b"\x02" + (20).to_bytes(8, "little") + bytes(20) + b"\x89MCAP0\r\n")
_ZERO = QosTime(0, 0)
_INFINITE = QosTime(2147483647, 4294967295)  # rmw's "infinite" as ros2 bag writes it


def qos(reliability: str = "reliable", durability: str = "volatile", depth: int = 10,
        history: str = "keep_last") -> Qos:
    """A rosbags Qos (offered_qos_profiles entry) from policy names as in ``ros2 topic info -v``."""
    def pick(enum, name):
        try:
            return enum[str(name).upper()]
        except KeyError:
            raise ValueError(f"QoS {enum.__name__[3:].lower()} must be one of "
                             f"{[e.name.lower() for e in enum]}, got {name!r}") from None
    if not (isinstance(depth, int) and depth >= 0):
        raise ValueError(f"QoS depth must be an integer >= 0, got {depth!r}")
    return Qos(pick(QosHistory, history), depth, pick(QosReliability, reliability),
               pick(QosDurability, durability), _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC,
               _INFINITE, False)


@dataclasses.dataclass
class _Part:
    """One storage file of the bag and its statistics (the metadata 'files' entry)."""

    storage: object
    file: FilePath
    count: int = 0
    start: int = 2 ** 63 - 1
    end: int = 0
    tail: int = 0                 # MCAP: file offset where the interim tail starts


class BagWriter:
    """Write serialized (CDR) messages into a rosbag2 directory; see the module doc.

    ``split_duration`` [s] and ``split_size`` [bytes] start a new file once the current one
    spans that long / grew that big (None: never). ``clock`` gives the wall time that paces
    flushes (monotonic by default). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path, storage: str = "mcap", *, split_duration: float | None = None,
                 split_size: int | None = None, flush_period: float = 0.5,
                 metadata_period: float = 1.0, fsync: bool = False, version: int = 9,
                 compression: bool = False, typestore=None,
                 clock: Callable[[], float] = time.monotonic):
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        if version not in (8, 9):
            raise ValueError(f"rosbag2 metadata version must be 8 or 9, got {version!r}")
        for name, v in (("split_duration", split_duration), ("split_size", split_size)):
            if v is not None and not v > 0:
                raise ValueError(f"{name} must be > 0 (or None: no split), got {v!r}")
        for name, v in (("flush_period", flush_period), ("metadata_period", metadata_period)):
            if not v > 0:
                raise ValueError(f"{name} must be > 0 s, got {v!r}")
        if compression and storage != "mcap":
            raise ValueError("compression (zstd chunks) needs storage 'mcap'")
        self.path = FilePath(path)
        if self.path.exists():
            raise ValueError(f"{self.path} exists already; a bag is never overwritten")
        self.storage_id, self.version = storage, version
        self.split_duration_ns = None if split_duration is None else int(split_duration * 1e9)
        self.split_size = split_size
        self.flush_period, self.metadata_period, self.fsync = flush_period, metadata_period, fsync
        self._compression = CompressionMode.STORAGE if compression else CompressionMode.NONE
        self.typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._clock = clock
        self.connections: list[Connection] = []
        self.counts: dict[str, int] = {}
        self._qos_text: dict[int, str] = {}
        self.parts: list[_Part] = []
        self.path.mkdir(parents=True)
        self._part = self._open_part()
        self._last_flush = self._last_meta = self._clock()
        self.closed = False

    # -- files
    def _open_part(self) -> _Part:
        k = len(self.parts)
        file = self.path / f"{self.path.name}_{k}{_EXT[self.storage_id]}"
        if self.storage_id == "mcap":
            # rosbags names its one file after the directory; a split bag needs <bag>_<k>.mcap.
            # An open file renamed keeps its handle (POSIX), and MCAP has no side files.
            storage = McapWriter(self.path, self._compression)
            os.replace(storage.path, file)
            storage.path = file
        else:
            storage = _Sqlite3Part(file)
        part = _Part(storage, file)
        if self.storage_id == "mcap":
            part.tail = storage.bio.tell()
        self.parts.append(part)
        types = set()
        for c in self.connections:
            if c.msgtype not in types:
                storage.add_msgtype(c)
                types.add(c.msgtype)
            storage.add_connection(c, self._qos_text[c.id])
        return part

    def _close_part(self) -> None:
        p = self._part
        # (MCAP: the file position is at the interim tail, so the summary replaces it.)
        p.storage.close(self.version, self._yaml(self._metadata()["rosbag2_bagfile_information"]))

    # -- topics and messages
    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = (), *,
                  msgdef: str | None = None, rihs01: str | None = None) -> Connection:
        """Register a topic (once per topic and type); returns the handle for :meth:`write`.

        The message definition and type hash come from the typestore unless given.
        """
        if self.closed:
            raise ValueError("bag is closed")
        if any(c.topic == topic and c.msgtype == msgtype for c in self.connections):
            raise ValueError(f"topic {topic} ({msgtype}) is registered already")
        if msgdef is None or rihs01 is None:
            if msgtype not in self.typestore.fielddefs:
                raise ValueError(f"message type {msgtype} is unknown to the typestore; register "
                                 f"it or give msgdef and rihs01")
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            rihs01 = self.typestore.hash_rihs01(msgtype)
        fmt = MessageDefinitionFormat.IDL if msgdef.startswith("=" * 80 + "\nIDL: ") \
            else MessageDefinitionFormat.MSG
        c = Connection(id=len(self.connections) + 1, topic=topic, msgtype=msgtype,
                       msgdef=MessageDefinition(fmt, msgdef), digest=rihs01, msgcount=0,
                       ext=ConnectionExtRosbag2("cdr", list(offered_qos)), owner=self)
        self._qos_text[c.id] = self._qos_string(list(offered_qos))
        if not any(x.msgtype == msgtype for x in self.connections):
            self._part.storage.add_msgtype(c)
        self._part.storage.add_connection(c, self._qos_text[c.id])
        self.connections.append(c)
        self.counts[topic] = self.counts.get(topic, 0)
        self.write_metadata()
        return c

    def write(self, connection: Connection, timestamp: int, data: bytes) -> None:
        """Append one serialized message received at ``timestamp`` [ns]."""
        if self.closed:
            raise ValueError("bag is closed")
        p = self._part
        if p.count and ((self.split_duration_ns is not None
                         and timestamp - p.start >= self.split_duration_ns)
                        or (self.split_size is not None and self._size() >= self.split_size)):
            self._close_part()
            self._part = p = self._open_part()
            self.write_metadata()
        p.storage.write(connection, timestamp, data)
        p.count += 1
        p.start, p.end = min(p.start, timestamp), max(p.end, timestamp)
        self.counts[connection.topic] += 1
        self.poll()

    def _size(self) -> int:
        p = self._part
        if self.storage_id == "mcap":
            return p.storage.bio.tell() + p.storage.chunk.bio.tell()
        return p.file.stat().st_size

    # -- durability
    def poll(self) -> None:
        """Flush and refresh metadata.yaml when their periods have passed (call it often)."""
        now = self._clock()
        if now - self._last_flush >= self.flush_period:
            self.flush()
        if now - self._last_meta >= self.metadata_period:
            self.write_metadata()

    def flush(self) -> None:
        """Everything written so far onto the file (the kernel's; also the disk with fsync)."""
        if self.closed:
            return
        p = self._part
        s = p.storage
        if self.storage_id == "mcap":
            # rosbags writes at the file position, which always stays at the tail's start:
            # a chunk it closes by itself (1 MiB) and the final summary replace the tail.
            if s.chunk.bio.tell():
                s.close_chunk()
            p.tail = s.bio.tell()
            s.bio.write(_MCAP_TAIL)
            s.bio.flush()
            if self.fsync:
                os.fsync(s.bio.fileno())
            s.bio.seek(p.tail)
        else:
            s.conn.commit()
        self._last_flush = self._clock()

    def write_metadata(self) -> None:
        """metadata.yaml as it would be at close, written atomically."""
        if self.closed:
            return
        text = self._yaml(self._metadata())
        tmp = self.path / "metadata.yaml.tmp"
        with open(tmp, "w", encoding="utf8") as f:
            f.write(text)
            if self.fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, self.path / "metadata.yaml")
        self._last_meta = self._clock()

    def close(self) -> None:
        """Finish the last file (full MCAP summary / commit) and write the final metadata."""
        if self.closed:
            return
        self.flush()
        self._close_part()
        self.write_metadata()
        self.closed = True

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # -- metadata
    def _qos_string(self, profiles: list[Qos]) -> str:
        dumped = (dump_qos_v9 if self.version >= 9 else dump_qos_v8)(profiles)
        return dumped if isinstance(dumped, str) else self._yaml(dumped).strip()

    @staticmethod
    def _yaml(doc) -> str:
        # libyaml's emitter where PyYAML has it: metadata.yaml is rewritten every second while
        # recording, and a pure-Python emitter costs the recorder its messages on a busy CPU
        dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
        return yaml.dump(doc, Dumper=dumper, default_flow_style=False, sort_keys=False)

    def _metadata(self) -> dict:
        parts = [p for p in self.parts if p.count or p is self._part]
        start = min((p.start for p in parts if p.count), default=0)
        end = max((p.end for p in parts if p.count), default=0)
        dump = dump_qos_v9 if self.version >= 9 else dump_qos_v8
        total = sum(p.count for p in parts)
        return {"rosbag2_bagfile_information": {
            "version": self.version,
            "storage_identifier": self.storage_id,
            "relative_file_paths": [p.file.name for p in parts],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": dump(c.ext.offered_qos_profiles),
                                    "type_description_hash": c.digest},
                 "message_count": self.counts[c.topic]} for c in self.connections],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": p.file.name,
                       "starting_time": {"nanoseconds_since_epoch": p.start if p.count else 0},
                       "duration": {"nanoseconds": max(0, p.end - p.start) if p.count else 0},
                       "message_count": p.count} for p in parts],
            "custom_data": None,
            "ros_distro": "jazzy",
        }}


class _Sqlite3Part(Sqlite3Writer):
    """rosbags' sqlite3 storage with the file name a split bag needs (``<bag>_<k>.db3``).

    (Renaming an open database would orphan its journal, so the name is set before opening.)
    """

    def __init__(self, file: FilePath):  # noqa: D107 - the base derives the name from the dir
        import sqlite3

        self.path = file
        self.conn = sqlite3.connect(f"file:{file}", uri=True)
        self.conn.executescript(self.SQLITE_SCHEMA)
        self.cursor = self.conn.cursor()
