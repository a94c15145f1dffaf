"""crawler_record: record the package's topics into a crash-safe rosbag2 bag (MCAP or sqlite3).

A node (``crawler_record``) that subscribes RAW (serialized CDR, no deserialization) to the
preset topics of ``config/record_topics.yaml`` plus any extras, with QoS matched to the
publishers, and writes each message as received into a :class:`bagwrite.BagWriter`. It records
for the process lifetime (``autostart``) and/or between ``~/record`` (std_srvs/SetBool) true and
false; each start opens a new bag. The latched topics (transient_local: the path) are kept in a
cache and written at the start of every bag, so a bag started after the path was published
still holds it. See docs/record_report.md.

Nothing is lost silently: per topic the recorder counts what its subscriptions delivered, what
it wrote, and what never reached it (gaps in the publisher's sequence numbers, and the DDS
"message lost" event). The counts are in the diagnostics, in a line at close, and in
``recorder_stats.yaml`` beside ``metadata.yaml`` (crawler_report shows them). A QoS change
keeps the old subscription until the new one is seen to deliver everything the old one does:
a subscription matched on its own side may not be matched yet on the publisher's, which is
what once cost a 100 Hz recording 26 messages mid-run.

Options are ROS parameters (``--ros-args -p storage:=sqlite3`` or ``--params-file``) and, for
the command line, flags that set the same parameters (``crawler_record -o run1 --topics /imu``).
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import collections
import dataclasses
import datetime
import importlib
import re
import sys
import time
from pathlib import Path as FilePath
from typing import Any

cli.require("crawler_record", "rclpy", "rosbags")   # one line naming what is missing
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_srvs.srv import SetBool

from crawler_sm_adrc.core import params as P
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc import interfaces
from crawler_sm_adrc.nodes.base import CrawlerNode, run_node
from crawler_sm_adrc.nodes.diagnostics import Diagnostics
from crawler_sm_adrc.tools.bagwrite import STORAGES, BagWriter
from crawler_sm_adrc.tools.bagwrite import qos as bag_qos

NAME = "crawler_record"
_DEDUP_WINDOW = 2000   # samples per topic remembered to drop a sample seen twice
_SETTLE_S = 0.2        # a sample recorded this long ago must have reached a new subscription too
STATS_FILE = "recorder_stats.yaml"
PRESET = "config/record_topics.yaml"


@dataclasses.dataclass(frozen=True)
class RecordParams:
    """crawler_record's parameters (all read-only: set at start)."""

    output: str = spec("", doc="bag directory of the first recording ('' = crawler_<date-time> in "
                       "the current directory); later ones (service restarts) get _2, _3, ...")
    storage: str = spec("mcap", choices=STORAGES, doc="storage plugin: mcap or sqlite3")
    preset: str = spec(PRESET, doc="topic preset YAML (relative: the package's share); '' = none")
    extra_topics: str = spec("", doc="more topics, separated by spaces or commas; types are "
                             "resolved from the graph, QoS matched to the publishers")
    split_duration: float = spec(0.0, unit="s", lo=0.0, doc="start a new file after this long (0: never)")
    split_size: float = spec(0.0, unit="MiB", lo=0.0, doc="start a new file at this size (0: never)")
    flush_period: float = positive(0.5, unit="s", hi=10.0, doc="close and flush the current chunk "
                                   "this often: at most this much is lost on kill -9 or power loss")
    metadata_period: float = positive(1.0, unit="s", hi=60.0, doc="rewrite metadata.yaml this often")
    fsync: bool = spec(False, doc="also fsync at every flush (survives power loss; slower on SD cards)")
    compression: bool = spec(False, doc="zstd-compress MCAP chunks")
    autostart: bool = spec(True, doc="record from start to exit; false: wait for ~/record true")
    graph_period: float = positive(0.2, unit="s", hi=60.0, doc="look for new publishers (and their "
                                   "QoS) this often")


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    name: str
    type: str | None          # None: from the graph
    reliability: str = "auto"
    durability: str = "auto"
    depth: int = 100


#: Recorded whatever the preset says: the parameters each node ran with and their live changes.
PARAMETER_EVENTS = TopicSpec("/parameter_events", "rcl_interfaces/msg/ParameterEvent",
                             "reliable", "volatile", 1000)


@dataclasses.dataclass
class TopicStats:
    """One topic's accounting: ``received`` (delivered, duplicates removed), ``written``,
    ``lost`` (never delivered: publisher sequence gaps and DDS message-lost events)."""

    received: int = 0
    written: int = 0
    duplicates: int = 0
    seq_gaps: int = 0
    dds_lost: int = 0
    last_seq: int | None = None

    @property
    def lost(self) -> int:
        return max(self.seq_gaps, self.dds_lost) + (self.received - self.written)

    def on_sequence(self, seq: int | None, publishers: int) -> None:
        """Count a gap in the publication sequence numbers (only with one publisher: the
        numbers are per publisher and the sample does not say which one sent it)."""
        if seq is None or seq <= 0:
            return
        if publishers == 1 and self.last_seq is not None and seq > self.last_seq + 1:
            self.seq_gaps += seq - self.last_seq - 1
        self.last_seq = seq if publishers == 1 else None

    def as_dict(self) -> dict:
        return {"received": self.received, "written": self.written, "lost": self.lost,
                "sequence_gaps": self.seq_gaps, "dds_lost": self.dds_lost,
                "duplicates": self.duplicates}


class _Switch:
    """A QoS change under way on one topic: the new subscription is promoted only once every
    sample recorded since its first delivery (and older than ``_SETTLE_S``) came through it too."""

    def __init__(self):
        self.delivered: set = set()
        self.recorded: collections.deque = collections.deque(maxlen=_DEDUP_WINDOW)

    def verified(self, now: float) -> bool:
        if not self.delivered:
            return False
        settled = [key for t, key in self.recorded if t <= now - _SETTLE_S]
        if any(key not in self.delivered for key in settled):
            self.delivered.clear()          # the new one missed a sample: verify afresh
            self.recorded.clear()
            return False
        return bool(settled)


_RELIABILITY = ("reliable", "best_effort", "auto")
_DURABILITY = ("volatile", "transient_local", "auto")
_TYPE = re.compile(r"^[A-Za-z_]\w*/msg/[A-Za-z_]\w*$")


def load_preset(file) -> list[TopicSpec]:
    """The topic list of a preset YAML; ValueError naming every bad entry."""
    doc = P.load_yaml(file)
    entries = doc.get("topics") if isinstance(doc, dict) else None
    if not isinstance(entries, list):
        raise ValueError(f"{file}: expected a 'topics' list")
    out, problems = [], []
    for k, e in enumerate(entries):
        where = f"topics[{k}]"
        if not isinstance(e, dict) or not isinstance(e.get("name"), str) or not e["name"]:
            problems.append(f"{where}: needs a 'name'")
            continue
        unknown = set(e) - {"name", "type", "qos"}
        q = e.get("qos") or {}
        unknown |= {f"qos.{x}" for x in (set(q) - {"reliability", "durability", "depth"})}
        if unknown:
            problems.append(f"{where} ({e['name']}): unknown keys {sorted(unknown)}")
        t = e.get("type")
        if t is not None and not (isinstance(t, str) and _TYPE.match(t)):
            problems.append(f"{where} ({e['name']}): type must look like pkg/msg/Name, got {t!r}")
        rel, dur, depth = q.get("reliability", "auto"), q.get("durability", "auto"), q.get("depth", 100)
        if rel not in _RELIABILITY:
            problems.append(f"{where} ({e['name']}): reliability must be one of {_RELIABILITY}")
        if dur not in _DURABILITY:
            problems.append(f"{where} ({e['name']}): durability must be one of {_DURABILITY}")
        if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
            problems.append(f"{where} ({e['name']}): depth must be an integer >= 1")
        out.append(TopicSpec(e["name"], t, rel, dur, depth))
    if problems:
        raise ValueError(f"{file}: " + "; ".join(problems))
    return out


def ros_bag_record_command(specs: list[TopicSpec], output: str = "run1",
                           qos_file: str = "record_qos.yaml") -> str:
    """The equivalent ``ros2 bag record`` command line (for the robot) for a preset: MCAP,
    every message written at once (no cache, no chunking), the latched topics' QoS from
    ``qos_file`` (see :func:`ros_bag_qos_overrides`)."""
    names = " ".join(s.name for s in specs)
    qos_arg = f" --qos-profile-overrides-path {qos_file}" if ros_bag_qos_overrides(specs) else ""
    return (f"ros2 bag record -s mcap -o {output} --max-cache-size 0 "
            f"--storage-preset-profile fastwrite{qos_arg} {names}")


def ros_bag_qos_overrides(specs: list[TopicSpec]) -> str:
    """``--qos-profile-overrides-path`` YAML for the transient_local topics ('' if none)."""
    lines = []
    for s in specs:
        if s.durability == "transient_local":
            name = s.name if s.name.startswith("/") else "/" + s.name
            rel = "reliable" if s.reliability == "auto" else s.reliability
            lines += [f"{name}:", "  history: keep_last", f"  depth: {s.depth}",
                      f"  reliability: {rel}", "  durability: transient_local"]
    return "\n".join(lines) + "\n" if lines else ""


def _message_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _ensure_type(typestore, msgtype: str, seen=None) -> None:
    """Register ``msgtype`` (and what it nests) from the installed .msg files if unknown."""
    from rosbags.typesys import get_types_from_msg

    if msgtype in typestore.fielddefs:
        return
    seen = set() if seen is None else seen
    if msgtype in seen:
        return
    seen.add(msgtype)
    pkg, kind, name = msgtype.split("/")
    shares = [FilePath(sys.prefix) / "share" / pkg]
    try:  # the ament index (a sourced ROS or AMENT_PREFIX_PATH) first
        from ament_index_python.packages import get_package_share_directory
        shares.insert(0, FilePath(get_package_share_directory(pkg)))
    except Exception:
        pass
    files = [d / kind / f"{name}.msg" for d in shares if (d / kind / f"{name}.msg").is_file()]
    if not files:
        raise ValueError(f"no definition {kind}/{name}.msg of package {pkg} installed")
    text = files[0].read_text()
    types = get_types_from_msg(text, msgtype)
    for nested in set(re.findall(r"[A-Za-z_]\w*/msg/[A-Za-z_]\w*", repr(types))) - {msgtype}:
        _ensure_type(typestore, nested, seen)
    typestore.register(types)


def _offered(profile) -> Any:
    """rclpy QoSProfile -> rosbags Qos (as ``ros2 bag`` stores the publishers' offered QoS)."""
    from rosbags.interfaces import QosTime

    def t(d):
        ns = d.nanoseconds
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    q = bag_qos(profile.reliability.name.lower(), profile.durability.name.lower(),
                int(profile.depth), profile.history.name.lower())
    return q._replace(deadline=t(profile.deadline), lifespan=t(profile.lifespan),
                      liveliness_lease_duration=t(profile.liveliness_lease_duration),
                      avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(spec_: TopicSpec, publishers) -> tuple[QoSProfile, str]:
    """The QoS to subscribe with, matched to the publishers (a preference no publisher can
    meet is relaxed, as ``ros2 bag record`` does), and a note when it was relaxed."""
    rel, dur, note = spec_.reliability, spec_.durability, ""
    offered = [p.qos_profile for p in publishers]
    all_rel = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    all_tl = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    if rel == "auto":
        rel = "reliable" if all_rel else "best_effort"
    elif rel == "reliable" and offered and not all_rel:
        rel, note = "best_effort", "a publisher is best-effort: subscribing best-effort"
    if dur == "auto":
        dur = "transient_local" if all_tl else "volatile"
    elif dur == "transient_local" and offered and not all_tl:
        dur, note = "volatile", ("a publisher is volatile: subscribing volatile (what it sent "
                                 "before the recorder started is not recorded)")
    q = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec_.depth,
                   reliability=ReliabilityPolicy[rel.upper()],
                   durability=DurabilityPolicy[dur.upper()])
    return q, note


class Recorder(CrawlerNode):
    """The recording node; see the module doc."""

    NAME = NAME

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.p: RecordParams = self.declare_group(RecordParams, read_only=True)
        self.check_unknown_parameters()
        specs = []
        if self.p.preset:
            preset = interfaces.resolve_parameter_file(self.p.preset)
            if not preset.is_file():
                raise ValueError(f"topic preset '{self.p.preset}' not found ({preset})")
            specs = load_preset(preset)
        for name in re.split(r"[\s,]+", self.p.extra_topics.strip()):
            if name and not any(s.name == name for s in specs):
                specs.append(TopicSpec(name, None))
        if specs and not any(s.name == PARAMETER_EVENTS.name for s in specs):
            specs.append(PARAMETER_EVENTS)     # what every node ran with: in every bag
        if not specs:
            raise ValueError("nothing to record: no preset and no extra_topics")
        self.specs = specs
        base = FilePath(self.p.output or datetime.datetime.now().strftime("crawler_%Y_%m_%d-%H_%M_%S"))
        if self.p.autostart and base.exists():
            raise ValueError(f"output '{base}' exists already; a bag is never overwritten")
        self._base, self._session = base, 0
        self._subs: dict[str, tuple[Any, QoSProfile]] = {}   # resolved name -> (sub, qos)
        self._pending: dict[str, tuple[Any, QoSProfile]] = {}  # a QoS change under way
        self._switch: dict[str, _Switch] = {}
        self._publisher_counts: dict[str, int] = {}
        self.stats: dict[str, TopicStats] = {}
        self._stats_written = 0.0
        self._seen: dict[str, tuple[set, collections.deque]] = {}
        self._types: dict[str, str] = {}
        self._latched: dict[str, tuple[int, bytes]] = {}
        self._conns: dict[str, Any] = {}
        self._notes: dict[str, str] = {}
        self.writer: BagWriter | None = None
        self.last_bag: FilePath | None = None
        self.failed = ""
        self.received = 0
        from rosbags.typesys import Stores, get_typestore
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.create_service(SetBool, "~/record", self._on_record)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._tick, clock=steady)
        self.create_timer(self.p.graph_period, self._refresh_graph, clock=steady)
        self.diagnostics.values_fn = self._diagnostic_values
        self._refresh_graph()
        if self.p.autostart:
            self.start()
        else:
            self.diagnostics.update(Diagnostics.WARN, "waiting for ~/record")

    # -- subscriptions
    def _refresh_graph(self) -> None:
        graph = None
        for s in self.specs:
            name = self.resolve_topic_name(s.name)
            self._promote(name)
            msgtype = s.type
            if msgtype is None:
                if graph is None:
                    graph = dict(self.get_topic_names_and_types())
                found = graph.get(name)
                if not found:
                    continue
                msgtype = found[0]
            publishers = self.get_publishers_info_by_topic(name)
            self._publisher_counts[name] = len(publishers)
            q, note = subscription_qos(s, publishers)
            current = self._pending.get(name) or self._subs.get(name)
            if current is not None and current[1] == q:
                continue
            if not self._subscribe(name, msgtype, q):
                continue
            if note and self._notes.get(name) != note:
                self.get_logger().warning(f"{name}: {note}")
            self._notes[name] = note

    def _subscribe(self, name: str, msgtype: str, q: QoSProfile) -> bool:
        """Subscribe; a QoS change makes a second subscription that replaces the first once
        it has matched every publisher (no gap; the overlap is de-duplicated)."""
        try:
            cls = _message_class(msgtype)
            _ensure_type(self.typestore, msgtype)
        except Exception as exc:
            if self._notes.get(name) != "type":
                self.get_logger().error(f"{name}: cannot record type {msgtype} ({exc})")
                self._notes[name] = "type"
            return False
        if name in self._pending:
            self.destroy_subscription(self._pending.pop(name)[0])
        pending = name in self._subs
        events = SubscriptionEventCallbacks(message_lost=lambda info, n=name: self._on_lost(n, info))
        sub = self.create_subscription(
            cls, name, lambda raw, info, n=name, p=pending: self._on_message(n, raw, info, p),
            q, raw=True, event_callbacks=events)
        self._types[name] = msgtype
        if pending:
            self._pending[name] = (sub, q)
            self._switch[name] = _Switch()
        else:
            self._subs[name] = (sub, q)
            self._seen[name] = (set(), collections.deque(maxlen=_DEDUP_WINDOW))
        return True

    def _promote(self, name: str) -> None:
        pending = self._pending.get(name)
        if pending is None or pending[0].get_publisher_count() < len(self.get_publishers_info_by_topic(name)):
            return
        if not self._switch[name].verified(time.monotonic()):
            return                    # matched here, maybe not yet at the publisher: keep both
        del self._switch[name]
        old = self._subs[name]
        self._subs[name] = self._pending.pop(name)
        self.destroy_subscription(old[0])
        q = pending[1]
        self.get_logger().info(f"{name}: now subscribed {q.reliability.name.lower()}, "
                               f"{q.durability.name.lower()}, to match its publishers")

    def _topic_stats(self, name: str) -> TopicStats:
        st = self.stats.get(name)
        if st is None:
            st = self.stats[name] = TopicStats()
        return st

    def _on_lost(self, name: str, info) -> None:
        if self.writer is not None:
            self._topic_stats(name).dds_lost += int(info.total_count_change)

    def _on_message(self, name: str, raw: bytes, info, from_pending: bool = False) -> None:
        # The same sample through two subscriptions (during a QoS change): keep it once.
        key = (info.get("source_timestamp"), info.get("publication_sequence_number"))
        switch = self._switch.get(name)
        if switch is not None and from_pending:
            if len(switch.delivered) > 4 * _DEDUP_WINDOW:
                switch.delivered.clear()
                switch.recorded.clear()
            switch.delivered.add(key)
        if key[0] is not None and key[1] is not None:
            seen, order = self._seen[name]
            if key in seen:
                if self.writer is not None:
                    self._topic_stats(name).duplicates += 1
                return
            if len(order) == order.maxlen:
                seen.discard(order[0])
            order.append(key)
            seen.add(key)
            if switch is not None:
                switch.recorded.append((time.monotonic(), key))
        t = self.get_clock().now().nanoseconds
        self.received += 1
        if self.writer is not None:
            st = self._topic_stats(name)
            st.received += 1
            st.on_sequence(key[1], self._publisher_counts.get(name, 0))
        if self._subs[name][1].durability == DurabilityPolicy.TRANSIENT_LOCAL or \
                (name in self._pending and self._pending[name][1].durability == DurabilityPolicy.TRANSIENT_LOCAL):
            self._latched[name] = (t, raw)
        if self.writer is not None:
            self._write(name, t, raw)

    def _write(self, name: str, t: int, raw: bytes) -> None:
        try:
            conn = self._conns.get(name)
            if conn is None:
                pubs = self.get_publishers_info_by_topic(name)
                offered = [_offered(p.qos_profile) for p in pubs] or [_offered(self._subs[name][1])]
                conn = self._conns[name] = self.writer.add_topic(name, self._types[name], offered)
            self.writer.write(conn, t, raw)
            if name in self.stats:
                self.stats[name].written += 1
        except OSError as exc:            # disk full, media removed: stop, say so, keep running
            self.failed = f"write failed: {exc}"
            self.get_logger().error(f"{self.failed}; recording stopped")
            self._abandon()

    def _abandon(self) -> None:
        w, self.writer = self.writer, None
        try:
            w.close()
        except Exception:
            pass
        self.diagnostics.update(Diagnostics.ERROR, self.failed)

    # -- recording sessions
    def _next_path(self) -> FilePath:
        while True:
            self._session += 1
            p = self._base if self._session == 1 else \
                self._base.with_name(f"{self._base.name}_{self._session}")
            if not p.exists():
                return p

    def start(self) -> FilePath:
        """Open a new bag and start writing (latched messages first)."""
        if self.writer is not None:
            return self.writer.path
        p = self.p
        self.writer = BagWriter(
            self._next_path(), p.storage, split_duration=p.split_duration or None,
            split_size=int(p.split_size * 2 ** 20) or None, flush_period=p.flush_period,
            metadata_period=p.metadata_period, fsync=p.fsync, compression=p.compression,
            typestore=self.typestore)
        self._conns = {}
        self.stats = {}
        self.failed = ""
        for name, (t, raw) in sorted(self._latched.items()):
            self._write(name, t, raw)
        self.get_logger().info(f"recording {len(self.specs)} topics to {self.writer.path}")
        self.diagnostics.update(Diagnostics.OK, "recording")
        return self.writer.path

    def stop(self) -> str:
        """Close the current bag; a one-line summary of it."""
        w, self.writer = self.writer, None
        if w is None:
            return "not recording"
        w.close()
        self.last_bag = w.path
        self.write_stats(w.path)
        counts = ", ".join(f"{t} {n}" for t, n in w.counts.items())
        text = f"closed {w.path}: {sum(w.counts.values())} messages ({counts or 'none'}); {self.loss_line()}"
        self.get_logger().info(text)
        self.diagnostics.update(Diagnostics.WARN, "not recording")
        return text

    def _on_record(self, request, response):
        try:
            if request.data:
                already = self.writer is not None
                path = self.start()
                response.message = f"{'already recording' if already else 'recording'} to {path}"
            else:
                response.message = self.stop()
            response.success = True
        except (ValueError, OSError) as exc:
            response.success, response.message = False, f"refused: {exc}"
            self.get_logger().error(response.message)
        return response

    def _tick(self) -> None:
        if self.writer is not None:
            try:
                self.writer.poll()
                now = time.monotonic()
                if now - self._stats_written >= self.p.metadata_period:
                    self._stats_written = now
                    self.write_stats(self.writer.path)
                if self.lost() and self.diagnostics.level == Diagnostics.OK:
                    self.diagnostics.update(Diagnostics.WARN, "recording, messages lost")
            except OSError as exc:
                self.failed = f"write failed: {exc}"
                self._abandon()

    def lost(self) -> int:
        return sum(st.lost for st in self.stats.values())

    def loss_line(self) -> str:
        """'lost 0 of N received', or the losses per topic."""
        received = sum(st.received for st in self.stats.values())
        lost = {n: st.lost for n, st in self.stats.items() if st.lost}
        detail = "".join(f", {n} {k}" for n, k in sorted(lost.items()))
        return f"lost {sum(lost.values())} of {received + sum(lost.values())} messages received or due{detail}"

    def write_stats(self, bag: FilePath) -> None:
        """``recorder_stats.yaml`` in the bag directory, atomically (tmp + rename)."""
        import yaml

        doc = {"lost": self.lost(), "topics": {n: st.as_dict() for n, st in sorted(self.stats.items())}}
        tmp = FilePath(bag) / (STATS_FILE + ".tmp")
        tmp.write_text(yaml.safe_dump(doc, sort_keys=False))
        tmp.replace(FilePath(bag) / STATS_FILE)

    def _diagnostic_values(self) -> dict:
        w = self.writer
        v = {"bag": str(w.path) if w else "", "messages": sum(w.counts.values()) if w else 0,
             "subscribed": len(self._subs), "received": self.received, "lost": self.lost()}
        for n, st in self.stats.items():
            if st.lost:
                v[f"lost {n}"] = st.lost
        silent = [n for n in self._subs if w is not None and not w.counts.get(n)]
        if silent:
            v["no messages yet"] = " ".join(silent)
        return v

    def on_shutdown(self) -> None:
        self.drain()
        self.stop()

    def drain(self, quiet: float = 0.3, limit: float = 10.0) -> int:
        """Take what the subscriptions still hold (a backlog behind a busy CPU: the executor
        has stopped, DDS has not) until nothing came for ``quiet`` s; the number taken."""
        if self.writer is None or not self.context.ok():
            return 0
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=self.context)
        first = last = self.received
        try:
            ex.add_node(self)
            end = idle_since = time.monotonic()
            end += limit
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if self.received != last:
                    last, idle_since = self.received, now
                elif now - idle_since > quiet:
                    break
        finally:
            ex.remove_node(self)
            ex.shutdown()
        if last > first:
            self.get_logger().info(f"{last - first} messages still queued at shutdown: written")
        return last - first


def _parser() -> argparse.ArgumentParser:
    ap = cli.parser(
        NAME, "Record the crawler's topics into a crash-safe rosbag2 bag. Every "
        "flag sets the ROS parameter of the same name (--ros-args -p ... works too).")
    ap.add_argument("-o", "--output", help="bag directory (must not exist)")
    ap.add_argument("-s", "--storage", choices=STORAGES)
    ap.add_argument("--preset", help=f"topic preset YAML (default {PRESET})")
    ap.add_argument("--no-preset", action="store_true", help="record only --topics")
    ap.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="extra topics")
    ap.add_argument("--split-duration", type=float, metavar="S")
    ap.add_argument("--split-size", type=float, metavar="MIB")
    ap.add_argument("--flush-period", type=float, metavar="S")
    ap.add_argument("--fsync", action="store_true", default=None)
    ap.add_argument("--compression", action="store_true", default=None, help="zstd chunks (MCAP)")
    ap.add_argument("--no-autostart", action="store_true", help="wait for ~/record true")
    ap.add_argument("--print-ros2-command", action="store_true",
                    help="print the equivalent `ros2 bag record` command and exit")
    return ap


def main(args=None) -> int:
    return cli.run(NAME, lambda: _main(args))


def _main(args) -> int:
    argv = list(sys.argv if args is None else args)
    opts = _parser().parse_args(remove_ros_args(argv)[1:])
    overrides = {}
    for key in ("output", "storage", "preset", "split_duration", "split_size", "flush_period",
                "fsync", "compression"):
        value = getattr(opts, key)
        if value is not None:
            overrides[key] = value
    if opts.no_preset:
        overrides["preset"] = ""
    if opts.topics:
        overrides["extra_topics"] = " ".join(opts.topics)
    if opts.no_autostart:
        overrides["autostart"] = False
    if opts.print_ros2_command:
        try:
            specs = load_preset(interfaces.resolve_parameter_file(overrides.get("preset", PRESET))) \
                if overrides.get("preset", PRESET) else []
        except (ValueError, OSError) as exc:
            print(f"{NAME}: {exc}", file=sys.stderr)
            return 1
        specs += [TopicSpec(t, None) for t in opts.topics]
        print(ros_bag_record_command(specs, overrides.get("output", "run1")))
        overrides_yaml = ros_bag_qos_overrides(specs)
        if overrides_yaml:
            print("# record_qos.yaml:\n" + "".join(f"#   {line}\n" for line in overrides_yaml.splitlines()),
                  end="")
        return 0
    params = [Parameter(k, value=float(v) if isinstance(v, int) and not isinstance(v, bool)
                        and k in ("split_duration", "split_size", "flush_period") else v)
              for k, v in overrides.items()]
    return run_node(Recorder, argv, parameter_overrides=params)


if __name__ == "__main__":
    sys.exit(main())
