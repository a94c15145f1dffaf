"""What a node reports and checks: its ``/diagnostics`` status, input watchdogs, reject counts."""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from crawler_sm_adrc import interfaces as I


def format_value(v: Any) -> str:
    """A value as diagnostics and parameter logs show it (floats to 6 significant digits)."""
    return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


class Diagnostics:
    """One DiagnosticStatus on ``/diagnostics``: at ``period`` (steady clock) and on change.

    ``update(level, message, values)`` publishes at once when the level or message changed;
    keep messages short fixed texts and put numbers in ``values``. ``values_fn`` (optional) adds
    live key values at every publication.
    """

    OK, WARN, ERROR, STALE = 0, 1, 2, 3
    _LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
               3: DiagnosticStatus.STALE}

    def __init__(self, node: Node, *, name: str | None = None, hardware_id: str = "",
                 period: float = 1.0, values_fn: Callable[[], Mapping[str, Any]] | None = None):
        self._node = node
        self.name = name or node.get_fully_qualified_name().lstrip("/")
        self.hardware_id = hardware_id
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
                                values=[KeyValue(key=str(k), value=format_value(v)) for k, v in values.items()])

    def publish(self) -> None:
        try:
            msg = DiagnosticArray(status=[self.status()])
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)
        except Exception as exc:  # a context shut down between timer and publish: nothing to do
            if rclpy.ok(context=self._node.context):
                raise exc


class Watchdog:
    """Age of the last message on the node clock (so ``use_sim_time`` works) vs ``timeout`` [s].

    Receipt time, not the header stamp: a stamp from another machine's clock would shift the age
    by the clock offset. A clock that jumps back (a bag looping) counts as stale until fed.
    """

    def __init__(self, clock: Clock, timeout: float):
        self._clock, self.timeout, self._last = clock, float(timeout), None

    def feed(self) -> None:
        self._last = self._clock.now()

    def reset(self) -> None:
        self._last = None

    def age(self) -> float:
        if self._last is None:
            return math.inf
        age = (self._clock.now() - self._last).nanoseconds * 1e-9
        return age if age >= 0.0 else math.inf

    def stale(self) -> bool:
        return self.age() > self.timeout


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
