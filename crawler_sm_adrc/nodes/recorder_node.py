"""The recorder node (``crawler_record``): the package's topics into a crash-safe rosbag2 bag.

It subscribes RAW (serialized CDR, no deserialization) to the preset topics of
``config/record_topics.yaml`` plus any extras, with QoS matched to the publishers, and writes
each message as received into a :class:`~crawler_sm_adrc.trials.bagwrite.BagWriter`. It records
for the process lifetime (``autostart``) and/or between ``~/record`` (std_srvs/SetBool) true and
false; each start opens a new bag. The latched topics (transient_local: the path) are kept in a
cache and written at the start of every bag, so a bag started after the path was published
still holds it. Every bag also holds what each running node runs with: for every node in the
graph the recorder asks its parameters (rclpy's list/get_parameters services) and writes them as
one ``/parameter_events`` message (the node's declaration event, which a bag started after the
node would otherwise lack), once per bag. See docs/record_report.md.

Nothing is lost silently: per topic the recorder counts what its subscriptions delivered, what
it wrote, and what never reached it (gaps in the publisher's sequence numbers, and the DDS
"message lost" event; :class:`~crawler_sm_adrc.trials.recording.TopicStats`). The counts are in
the diagnostics, in a line at close, and in ``recorder_stats.yaml`` beside ``metadata.yaml``
(crawler_report shows them). A QoS change keeps the old subscription until the new one is seen
to deliver everything the old one does: a subscription matched on its own side may not be
matched yet on the publisher's, which is what once cost a 100 Hz recording 26 messages mid-run.

Throughput: each wake-up of a subscription takes its whole backlog (up to ``_BURST`` samples), not
one sample, so the executor's wait (the costly part of a Python callback) is paid once per burst,
and a busy CPU makes bursts longer instead of overflowing the subscription's queue. On shutdown
(Ctrl-C) the recorder takes what DDS still holds, writes it and closes the bag: what was sent
before the signal ends the drain, what comes after it is written but does not prolong it.
"""

from __future__ import annotations

import collections
import dataclasses
import datetime
import importlib
import re
import sys
import time
import types
from pathlib import Path as FilePath
from typing import Any, Mapping

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.exceptions import InvalidHandle
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from crawler_sm_adrc.core import resources
from crawler_sm_adrc.core.params import positive, spec
from crawler_sm_adrc.nodes.base import CrawlerNode
from crawler_sm_adrc.nodes.diagnostics import Diagnostics
from crawler_sm_adrc.trials.bagwrite import STORAGES, BagWriter
from crawler_sm_adrc.trials.bagwrite import qos as bag_qos
from crawler_sm_adrc.trials.recording import (PARAMETER_EVENTS, PRESET, STATS_FILE, TopicSpec,
                                              TopicStats, load_preset)

NAME = "crawler_record"
_DEDUP_WINDOW = 2000   # samples per topic remembered to drop a sample seen twice
_SETTLE_S = 0.2        # a sample recorded this long ago must have reached a new subscription too
_BURST = 1000          # samples taken per wake-up of a subscription (its whole backlog, bounded)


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


def _parameter_event(typestore, t_ns: int, node: str, names, values) -> bytes:
    """A serialized rcl_interfaces/ParameterEvent declaring ``names`` = ``values`` (rclpy
    ParameterValue messages) of ``node``, stamped ``t_ns`` (serialized by rosbags, as a bag reads it)."""
    import numpy as np

    T = typestore.types
    r = "rcl_interfaces/msg/"
    params = [T[r + "Parameter"](name=n, value=T[r + "ParameterValue"](
        type=v.type, bool_value=bool(v.bool_value), integer_value=int(v.integer_value),
        double_value=float(v.double_value), string_value=v.string_value,
        byte_array_value=np.array([b[0] if isinstance(b, bytes) else b for b in v.byte_array_value], np.uint8),
        bool_array_value=np.array(list(v.bool_array_value), bool),
        integer_array_value=np.array(list(v.integer_array_value), np.int64),
        double_array_value=np.array(list(v.double_array_value), float),
        string_array_value=list(v.string_array_value))) for n, v in zip(names, values)]
    stamp = T["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    msg = T[r + "ParameterEvent"](stamp=stamp, node=node, new_parameters=params, changed_parameters=[],
                                  deleted_parameters=[])
    return bytes(typestore.serialize_cdr(msg, r + "ParameterEvent"))


class BagRecorderNode(CrawlerNode):
    """The recording node; see the module doc."""

    NAME = NAME

    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        self.p: RecordParams = self.declare_group(RecordParams, read_only=True)
        self.check_unknown_parameters()
        specs = []
        if self.p.preset:
            preset = resources.resolve_parameter_file(self.p.preset)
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
        self._parameter_clients: dict[str, tuple[Any, Any]] = {}   # node -> (list, get) clients
        self._snapshots: set[str] = set()       # nodes whose parameters this bag holds or asked
        self.writer: BagWriter | None = None
        self.last_bag: FilePath | None = None
        self.failed = ""
        self.received = 0
        self._drain_from_ns: int | None = None   # drain(): the instant it started
        self._drain_older = 0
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

        self._snapshot_parameters()

    # -- what the running nodes run with
    def _snapshot_parameters(self) -> None:
        """Ask every node of the graph not yet in this bag for its parameters (list, then get);
        :meth:`_on_parameters` writes them into the bag."""
        topic = self.resolve_topic_name(PARAMETER_EVENTS.name)
        if self.writer is None or topic not in self._types:
            return
        me = self.get_fully_qualified_name()
        for name, ns in self.get_node_names_and_namespaces():
            node = f"{ns.rstrip('/')}/{name}"
            if node == me or node in self._snapshots:
                continue
            clients = self._parameter_clients.get(node)
            if clients is None:
                clients = self._parameter_clients[node] = (
                    self.create_client(ListParameters, f"{node}/list_parameters"),
                    self.create_client(GetParameters, f"{node}/get_parameters"))
            if not (clients[0].service_is_ready() and clients[1].service_is_ready()):
                continue            # not discovered yet: the next refresh asks again
            self._snapshots.add(node)
            listed = clients[0].call_async(ListParameters.Request())
            listed.add_done_callback(lambda f, n=node, c=clients[1]: self._on_listed(n, c, f))

    def _on_listed(self, node: str, client, future) -> None:
        result = future.result()
        if result is None or self.writer is None:
            return
        names = list(result.result.names)
        got = client.call_async(GetParameters.Request(names=names))
        got.add_done_callback(lambda f, n=node, k=names: self._on_parameters(n, k, f))

    def _on_parameters(self, node: str, names: list, future) -> None:
        result = future.result()
        if result is None or self.writer is None:
            return
        t = self.get_clock().now().nanoseconds
        self._write(self.resolve_topic_name(PARAMETER_EVENTS.name), t,
                    _parameter_event(self.typestore, t, node, names, result.values),
                    received=False)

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
        held: list = []

        def on_raw(raw, info, n=name, p=pending):
            self._on_message(n, raw, info, p)
            self._take_backlog(held[0], n, p)

        sub = self.create_subscription(cls, name, on_raw, q, raw=True, event_callbacks=events)
        held.append(sub)
        self._types[name] = msgtype
        if pending:
            self._pending[name] = (sub, q)
            self._switch[name] = _Switch()
        else:
            self._subs[name] = (sub, q)
            self._seen[name] = (set(), collections.deque(maxlen=_DEDUP_WINDOW))
        return True

    def _take_backlog(self, sub, name: str, pending: bool) -> None:
        """The samples behind the one just delivered, taken in this callback (rclpy's own take,
        as its executor does): one executor wait per burst instead of one per sample."""
        for _ in range(_BURST):
            try:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
            except InvalidHandle:            # destroyed meanwhile (a QoS switch)
                return
            if got is None:
                return
            self._on_message(name, got[0], got[1], pending)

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
        if self._drain_from_ns is not None and (key[0] is None or key[0] <= self._drain_from_ns):
            self._drain_older += 1
        if self.writer is not None:
            st = self._topic_stats(name)
            st.received += 1
            st.on_sequence(key[1], self._publisher_counts.get(name, 0))
        if self._subs[name][1].durability == DurabilityPolicy.TRANSIENT_LOCAL or \
                (name in self._pending and self._pending[name][1].durability == DurabilityPolicy.TRANSIENT_LOCAL):
            self._latched[name] = (t, raw)
        if self.writer is not None:
            self._write(name, t, raw)

    def _write(self, name: str, t: int, raw: bytes, received: bool = True) -> None:
        """Write one message; ``received`` False: the recorder's own, not in the topic's counts."""
        try:
            conn = self._conns.get(name)
            if conn is None:
                pubs = self.get_publishers_info_by_topic(name)
                offered = [_offered(p.qos_profile) for p in pubs] or [_offered(self._subs[name][1])]
                conn = self._conns[name] = self.writer.add_topic(name, self._types[name], offered)
            self.writer.write(conn, t, raw)
            # the recorder's own (its parameter question's answers, a latched copy for a new
            # bag) is in the bag but never delivered: counted, it would read as a negative loss
            if received and name in self.stats:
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
        self._snapshots = set()
        self.failed = ""
        for name, (t, raw) in sorted(self._latched.items()):
            self._write(name, t, raw, received=False)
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

    @property
    def recording_topics(self) -> Mapping[str, tuple[Any, QoSProfile]]:
        """The topics subscribed for recording, read-only: resolved name -> (subscription, its
        QoS). On a QoS switch the new subscription shows here once it has taken over."""
        return types.MappingProxyType(self._subs)

    @property
    def parameter_snapshots(self) -> frozenset[str]:
        """The nodes whose parameters this bag holds or has asked for."""
        return frozenset(self._snapshots)

    @property
    def qos_switches(self) -> frozenset[str]:
        """The topics whose subscription is being replaced by one of the publishers' QoS."""
        return frozenset(self._pending)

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
        has stopped, DDS has not) until nothing sent before the call came for ``quiet`` s
        (what publishers still send is written meanwhile, but does not prolong the drain);
        at most ``limit`` s. The number taken."""
        if self.writer is None or not self.context.ok():
            return 0
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=self.context)
        first = self.received
        self._drain_from_ns = time.time_ns()     # source timestamps are the publishers' wall clock
        self._drain_older = 0
        try:
            ex.add_node(self)
            end = idle_since = time.monotonic()
            end += limit
            older = 0
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if self._drain_older != older:
                    older, idle_since = self._drain_older, now
                elif now - idle_since > quiet:
                    break
        finally:
            self._drain_from_ns = None
            ex.remove_node(self)
            ex.shutdown()
        taken = self.received - first
        if taken:
            self.get_logger().info(f"{taken} messages still queued at shutdown: written "
                                   f"({self._drain_older} sent before it)")
        return taken
