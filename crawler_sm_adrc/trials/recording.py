"""What crawler_record records, without ROS: the topic preset, each topic's accounting of what
it received, wrote and lost, and the equivalent ``ros2 bag record`` command for the robot.

The preset is ``config/record_topics.yaml``: a ``topics`` list of ``name``, optional ``type``
(``pkg/msg/Name``; from the graph when absent) and ``qos`` (``reliability``, ``durability``:
``auto`` matches the publishers; ``depth``). The counts are written beside the bag's
``metadata.yaml`` as ``recorder_stats.yaml``, which crawler_report reads.
"""

from __future__ import annotations

import dataclasses
import re

from crawler_sm_adrc.core import params as param_specs

STATS_FILE = "recorder_stats.yaml"
PRESET = "config/record_topics.yaml"


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    name: str
    type: str | None          # None: from the graph
    reliability: str = "auto"
    durability: str = "auto"
    depth: int = 1000     # 10 s of a 100 Hz topic (config/record_topics.yaml)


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
    shared: bool = False      # more than one publisher seen: gaps are not countable

    @property
    def lost(self) -> int:
        return max(self.seq_gaps, self.dds_lost) + (self.received - self.written)

    def on_sequence(self, seq: int | None, publishers: int) -> None:
        """Count a gap in the publication sequence numbers, only on a topic that has had one
        publisher all along: the numbers are per publisher and a sample does not say which one
        sent it, and the graph's count lags (a topic of several publishers, /diagnostics, can
        read as one while they come and go)."""
        if seq is None or seq <= 0 or self.shared:
            return
        if publishers != 1:
            self.shared, self.last_seq = True, None
            return
        if self.last_seq is not None and seq > self.last_seq + 1:
            self.seq_gaps += seq - self.last_seq - 1
        self.last_seq = seq

    def as_dict(self) -> dict:
        return {"received": self.received, "written": self.written, "lost": self.lost,
                "sequence_gaps": self.seq_gaps, "dds_lost": self.dds_lost,
                "duplicates": self.duplicates}


_RELIABILITY = ("reliable", "best_effort", "auto")
_DURABILITY = ("volatile", "transient_local", "auto")
_TYPE = re.compile(r"^[A-Za-z_]\w*/msg/[A-Za-z_]\w*$")


def load_preset(file) -> list[TopicSpec]:
    """The topic list of a preset YAML; ValueError naming every bad entry."""
    doc = param_specs.load_yaml(file)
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
        rel, dur, depth = q.get("reliability", "auto"), q.get("durability", "auto"), q.get("depth", TopicSpec.depth)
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
