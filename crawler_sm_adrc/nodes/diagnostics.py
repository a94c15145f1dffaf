"""What a node reports and checks: its ``/diagnostics`` status, input watchdogs, reject counts."""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from crawler_sm_adrc import interfaces as I


def format_value(v: Any) -> str:
    """A value as parameter logs show it (floats to 6 significant digits, strings quoted)."""
    return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


def diagnostic_value(v: Any) -> str:
    """A value as a diagnostics KeyValue carries it: plain text a monitor or rqt shows as is
    (strings unquoted, booleans as ROS parameters write them, floats to 6 significant digits)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:.6g}" if isinstance(v, float) else str(v)


class Diagnostics:
    """One DiagnosticStatus on ``/diagnostics``: at ``period`` (steady clock) and on change.

    ``update(level, message, values)`` publishes at once when the level or message changed;
    keep messages short fixed texts and put numbers in ``values``. ``values_fn`` (optional) adds
    live key values at every publication. ``hardware_id`` is the node's fully qualified name
    unless the node names its hardware (the bridge: its CAN channel).
    ``stop()`` (the node's shutdown) publishes the last status, STALE "stopped".
    """

    OK, WARN, ERROR, STALE = 0, 1, 2, 3
    _LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
               3: DiagnosticStatus.STALE}

    def __init__(self, node: Node, *, name: str | None = None, hardware_id: str = "",
                 period: float = 1.0, values_fn: Callable[[], Mapping[str, Any]] | None = None):
        self._node = node
        self.name = name or node.get_fully_qualified_name().lstrip("/")
        self.hardware_id = hardware_id or node.get_fully_qualified_name()
        self.values_fn = values_fn
        self.level, self.message, self.values = self.STALE, "starting", {}
        self._pub = node.create_publisher(DiagnosticArray, I.DIAGNOSTICS, 10)
        # A steady clock: diagnostics keep coming when sim time is paused or absent.
        self._timer = node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def update(self, level: int, message: str, values: Mapping[str, Any] | None = None) -> None:
        changed = (level, message) != (self.level, self.message)
        self.level, self.message = int(level), str(message)
        if values is not None:
            self.values = dict(values)
        if changed:
            self.publish()

    def status(self) -> DiagnosticStatus:
        values = dict(self.values)
        if self.values_fn is not None:
            values.update(self.values_fn())
        return DiagnosticStatus(level=self._LEVELS[self.level], name=self.name,
                                message=self.message, hardware_id=self.hardware_id,
                                values=[KeyValue(key=str(k), value=diagnostic_value(v))
                                        for k, v in values.items()])

    def stop(self, timeout: float = 0.3) -> None:
        """The last status, STALE "stopped", waited for (up to ``timeout``) until reliable
        subscribers have it: a monitor then knows the node went away, not that it hangs."""
        self._timer.cancel()
        self.update(self.STALE, "stopped")
        self._pub.wait_for_all_acked(Duration(seconds=timeout))

    def publish(self) -> None:
        try:
            msg = DiagnosticArray(status=[self.status()])
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)
        except Exception as exc:  # a context shut down between timer and publish: nothing to do
            if rclpy.ok(context=self._node.context):
                raise exc


class ClockSources:
    """Warns when a node on sim time sees more than one publisher on its clock topic.

    Two ``/clock`` streams (two SIL robots sharing the global clock) make every node's time
    jump between them: timers fire at random and watchdogs read stale. The check follows the
    topic the node's time source really subscribes to (``/clock`` after its remaps) and runs
    every ``period`` s on the steady clock while ``use_sim_time`` is true; while there are
    several publishers it warns, naming them, at once and then every ``repeat`` s.
    """

    def __init__(self, node: Node, period: float = 1.0, repeat: float = 30.0):
        self._node, self._repeat = node, repeat
        self.topic = node.resolve_topic_name(I.CLOCK)
        self.publishers: list[str] = []
        self._timer = node.create_timer(period, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> list[str]:
        """The publishers on the clock topic when there are several (and the node is on sim
        time), else []."""
        node = self._node
        if not node.get_parameter("use_sim_time").value:
            self.publishers = []
            return self.publishers
        infos = node.get_publishers_info_by_topic(self.topic)
        names = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos)
        self.publishers = names if len(names) > 1 else []
        if self.publishers:
            node.get_logger().warning(
                f"{len(names)} clock sources on '{self.topic}' ({', '.join(names)}): this node's "
                "sim time jumps between them; give each robot its own clock (remap /clock) or "
                "run one clock publisher", throttle_duration_sec=self._repeat)
        return self.publishers


class Watchdog:
    """Age of the last message on the node clock (so ``use_sim_time`` works) vs ``timeout`` [s].

    Receipt time, not the header stamp: a stamp from another machine's clock would shift the age
    by the clock offset. A clock that jumps back (a bag looping) counts as stale until fed.
    Times are kept in integer nanoseconds; a caller that read the clock already in this
    callback passes ``now`` (a Time or ns) instead of a second read.
    """

    def __init__(self, clock: Clock, timeout: float):
        self._clock, self.timeout, self._last = clock, float(timeout), None

    def _ns(self, now) -> int:
        if now is None:
            return self._clock.now().nanoseconds
        return now if isinstance(now, int) else now.nanoseconds

    def feed(self, now=None) -> None:
        """A message received now (``now``: the clock's Time or ns, when the caller read it)."""
        self._last = self._ns(now)

    def reset(self) -> None:
        self._last = None

    def age(self, now=None) -> float:
        if self._last is None:
            return math.inf
        age = (self._ns(now) - self._last) * 1e-9
        return age if age >= 0.0 else math.inf

    def stale(self, now=None) -> bool:
        return self.age(now) > self.timeout


def finite(*values: Any) -> bool:
    """True if every number (or every element of every sequence) given is finite."""
    for v in values:
        if isinstance(v, (int, float)):
            if not math.isfinite(v):
                return False
        elif not all(math.isfinite(x) for x in v):
            return False
    return True


class RejectCounter:
    """Counts ignored input messages per topic and logs them, throttled to one line a second."""

    def __init__(self, logger, throttle_sec: float = 1.0):
        self._logger, self._throttle = logger, throttle_sec
        self.counts: dict[str, int] = {}

    def reject(self, topic: str, reason: str) -> None:
        n = self.counts[topic] = self.counts.get(topic, 0) + 1
        self._logger.warning(f"{topic}: message ignored ({reason}); {n} ignored so far",
                             throttle_duration_sec=self._throttle)

    @property
    def total(self) -> int:
        return sum(self.counts.values())
