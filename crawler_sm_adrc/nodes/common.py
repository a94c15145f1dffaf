"""What every node of the package shares: parameters, diagnostics, watchdogs, QoS, entry point.

Parameters: a node declares its ROS parameters from a core parameter dataclass
(:meth:`CrawlerNode.declare_group`), so the dataclass default, unit, range and doc are the ROS
default and descriptor. Changes go through two steps, in the style of ros2/demos
``demo_nodes_py/parameters/set_parameters_callback.py``:

* validate (``add_on_set_parameters_callback``): the whole candidate set is checked with the
  core's own :func:`params.validate`; one bad value refuses the set and the reason names it;
* apply (``add_post_set_parameters_callback`` stages; the node calls
  :meth:`ParameterGate.take_pending` at the top of its control step), so new values take effect
  between two control steps, never in the middle of one.

The SetParameters service (``ros2 param set``, ``ros2 param load``) sets a request's parameters one
at a time; :class:`WholeSetParameterService` checks the request as a whole first, so a request with
one invalid value is refused whole, not half applied.
"""

from __future__ import annotations

import dataclasses
import io
import math
import signal
import sys
import threading
from typing import Any, Callable, Iterable, Mapping, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterNotDeclaredException)
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from crawler_sm_adrc.core import params as P
from crawler_sm_adrc import interfaces

# --------------------------------------------------------------------------------------------
# QoS (docs/nodes.md explains each choice)

#: ``path``: reliable + transient_local, depth 1 ("latched"): a node started after the planner
#: still gets the last path; only the newest path matters.
PATH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscribing to ``odom``: best effort matches both best-effort (sensor-data) and reliable
#: publishers; a late pose is worth less than the next one, so nothing is retransmitted.
ODOM_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
#: Publishing state (``odom``, ``wheel_odom``, ``joint_states``, ``ground_truth``): reliable
#: matches every subscriber (rviz, ros2 bag, best-effort controllers alike).
STATE_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: Commands (``cmd_vel``, ``track_cmd``): reliable, keep only the newest (depth 1): a queued old
#: command is never better than the current one.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: Monitoring outputs (tracking error, disturbance estimates): reliable, small queue so a
#: recorder sees every sample.
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

# --------------------------------------------------------------------------------------------
# Parameter declaration from core dataclasses

_ROS_TYPES = {"float": Parameter.Type.DOUBLE, "int": Parameter.Type.INTEGER,
              "bool": Parameter.Type.BOOL, "str": Parameter.Type.STRING}
_INT64 = 2 ** 63 - 1


def _range_text(row: Mapping[str, Any]) -> str:
    parts = []
    if row.get("lo") is not None:
        parts.append(f"{'>' if row.get('lo_open') else '>='} {row['lo']}")
    if row.get("hi") is not None:
        parts.append(f"{'<' if row.get('hi_open') else '<='} {row['hi']}")
    if row.get("choices") is not None:
        parts.append("one of " + ", ".join(str(c) for c in row["choices"]))
    return "; ".join(parts)


def descriptor_for(row: Mapping[str, Any], *, read_only: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor from one row of :func:`params.describe`.

    The description carries the doc and unit; ``additional_constraints`` the range in words
    (open bounds included, which a FloatingPointRange cannot express); the Floating/Integer range
    the closed hull of the range, so ``ros2 param describe`` and rqt show it.
    """
    unit = f" [{row['unit']}]" if row.get("unit") else ""
    d = ParameterDescriptor(description=f"{row.get('doc', '')}{unit}".strip(),
                            additional_constraints=_range_text(row), read_only=read_only)
    lo, hi = row.get("lo"), row.get("hi")
    if lo is None and hi is None:
        return d
    if row["type"] == "float":
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if lo is None else float(lo),
            to_value=math.inf if hi is None else float(hi), step=0.0)]
    elif row["type"] == "int":
        d.integer_range = [IntegerRange(
            from_value=-_INT64 if lo is None else int(math.ceil(lo)),
            to_value=_INT64 if hi is None else int(math.floor(hi)), step=0)]
    return d


@dataclasses.dataclass
class Changes:
    """What :meth:`ParameterGate.take_pending` hands the node: new instances and a diff."""

    groups: dict[str, Any]                   # group key -> new dataclass instance (changed only)
    diffs: list[tuple[str, Any, Any]]        # (parameter name, old, new)

    def describe(self) -> str:
        return ", ".join(f"{n}: {_fmt(a)} -> {_fmt(b)}" for n, a, b in self.diffs) or "nothing"


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else repr(v) if isinstance(v, str) else str(v)


class ParameterGate:
    """Validate-then-apply for a node's parameter groups (each group one core dataclass).

    A group with prefix ``'linear'`` owns the ROS parameters ``linear.<field>``; prefix ``''``
    owns the bare field names. Groups are known by a key (default: the prefix), so several
    dataclasses can share the bare names. Parameters no group owns (``use_sim_time``) pass.
    """

    def __init__(self, node: Node):
        self._node = node
        self._lock = threading.RLock()
        self._groups: dict[str, type] = {}
        self._owner: dict[str, tuple[str, str]] = {}       # ros name -> (group key, field)
        self._prefix: dict[str, str] = {}                  # group key -> prefix
        self._applied: dict[str, Any] = {}
        self._pending: dict[str, Any] = {}
        self._batch: dict[str, Any] | None = None
        self._checks: list[Callable[[Mapping[str, Any]], None]] = []
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    # -- declaration
    def declare(self, cls: type, prefix: str = "", *, key: str | None = None, base: Any = None,
                read_only: Iterable[str] | bool = (), exclude: Iterable[str] = ()) -> Any:
        """Declare ``cls``'s fields as ROS parameters and return the validated instance.

        Values come from parameter overrides (``--params-file``, ``/**`` included) over ``base``
        (default: the dataclass defaults). An invalid startup value raises ParameterError naming
        it. ``read_only`` fields (``True``: all) cannot change after start; ``exclude`` fields
        are not declared (they keep the ``base``/default value). ``key`` names the group in
        :meth:`applied` and :class:`Changes` (default: ``prefix``).
        """
        node, exclude = self._node, set(exclude)
        key = prefix if key is None else key
        if key in self._groups:
            raise ValueError(f"parameter group '{key}' declared twice")
        rows = [r for r in P.describe(cls) if r["name"] not in exclude]
        read_only = {r["name"] for r in rows} if read_only is True else set(read_only or ())
        fixed = {f.name: getattr(base, f.name) for f in dataclasses.fields(cls)
                 if f.name in exclude} if base is not None else {}
        overrides = getattr(node, "_parameter_overrides", {})
        defaults, given = {}, {}
        for row in rows:
            field = row["name"]
            ros_type = _ROS_TYPES.get(row["type"])
            if ros_type is None:
                raise TypeError(f"{cls.__name__}.{field}: type {row['type']} has no ROS "
                                f"parameter type (exclude it)")
            name = f"{prefix}.{field}" if prefix else field
            default = getattr(base, field) if base is not None else row["default"]
            if ros_type is Parameter.Type.DOUBLE:
                default = float(default)
                _coerce_override(node, name)
            defaults[field] = default
            if name in overrides:
                given[field] = overrides[name].value
        # The core's check first, so a bad startup value gets the same message as a bad set.
        instance = P.validate(cls, {**fixed, **defaults, **given}, where=self._where(prefix))
        for row in rows:
            field = row["name"]
            name = f"{prefix}.{field}" if prefix else field
            try:
                node.declare_parameter(name, defaults[field],
                                       descriptor_for(row, read_only=field in read_only))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise P.ParameterError(f"{node.get_name()}: parameter '{name}': {exc}") from exc
        with self._lock:
            self._groups[key] = cls
            self._prefix[key] = prefix
            self._applied[key] = instance
            for row in rows:
                name = f"{prefix}.{row['name']}" if prefix else row["name"]
                if name in self._owner:
                    raise ValueError(f"parameter '{name}' belongs to two groups")
                self._owner[name] = (key, row["name"])
        return instance

    def add_check(self, check: Callable[[Mapping[str, Any]], None]) -> None:
        """A cross-group check: ``check({key: instance})`` raises ParameterError to refuse."""
        self._checks.append(check)

    # -- state
    def applied(self, key: str = "") -> Any:
        """The instance the node currently runs with for group ``key``."""
        with self._lock:
            return self._applied[key]

    def owns(self, name: str) -> bool:
        return name in self._owner

    def candidate(self, changes: Mapping[str, Any]) -> dict[str, Any]:
        """Every group validated with ``changes`` applied over the current parameter values."""
        out, problems = {}, []
        for key, cls in self._groups.items():
            values = {}
            for name, (k, field) in self._owner.items():
                if k == key:
                    values[field] = changes[name] if name in changes else \
                        self._node.get_parameter(name).value
            base = self._applied[key]
            try:
                out[key] = P.validate(cls, values, where=self._where(self._prefix[key]), base=base)
            except P.ParameterError as exc:
                problems.append(str(exc))
        if not problems:
            for check in self._checks:
                try:
                    check(out)
                except (P.ParameterError, ValueError) as exc:
                    problems.append(str(exc))
        if problems:
            raise P.ParameterError("; ".join(problems))
        return out

    def refuse_reason(self, parameters: Sequence[Parameter]) -> str | None:
        """Why the whole list would be refused (read-only, wrong type, invalid value).

        A name the node does not declare is not a reason: it fails alone, as in rclpy, so that
        ``ros2 param load`` of a file with shared ``/**`` entries still applies the rest.
        """
        problems, changes = [], {}
        for p in parameters:
            try:
                d = self._node.describe_parameter(p.name)
            except ParameterNotDeclaredException:
                continue
            if d.read_only:
                if not self.unchanged(p):
                    problems.append(f"parameter '{p.name}' is read-only (set it at start)")
            elif not d.dynamic_typing and p.type_.value != d.type:
                problems.append(f"parameter '{p.name}' must be {Parameter.Type(d.type).name}, "
                                f"got {p.type_.name}")
            elif self.owns(p.name):
                changes[p.name] = p.value
        if not problems and changes:
            try:
                self.candidate(changes)
            except P.ParameterError as exc:
                problems.append(str(exc))
        return "; ".join(problems) or None

    def unchanged(self, p: Parameter) -> bool:
        """True if ``p`` has the declared parameter's current type and value (a no-op set)."""
        try:
            cur = self._node.get_parameter(p.name)
        except ParameterNotDeclaredException:
            return False
        return cur.type_ == p.type_ and cur.value == p.value

    # -- the three rclpy callbacks
    def _pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        return [self.coerce(p) for p in parameters]

    def coerce(self, p: Parameter) -> Parameter:
        """An integer given for a double parameter (``k1: 120`` in YAML) becomes a double."""
        if p.type_ is Parameter.Type.INTEGER and self.owns(p.name):
            try:
                if self._node.describe_parameter(p.name).type == Parameter.Type.DOUBLE.value:
                    return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            except ParameterNotDeclaredException:
                pass
        return p

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        owned = {p.name: p.value for p in parameters if self.owns(p.name)}
        if not owned:
            return SetParametersResult(successful=True)
        with self._lock:
            changes = {**(self._batch or {}), **owned}
            try:
                self.candidate(changes)
            except P.ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        with self._lock:
            for p in parameters:
                if self.owns(p.name):
                    self._pending[p.name] = p.value

    def batch(self, parameters: Sequence[Parameter]) -> "_Batch":
        """Context in which each one-at-a-time set is validated as part of the whole list."""
        return _Batch(self, {p.name: p.value for p in parameters if self.owns(p.name)})

    def take_pending(self) -> Changes | None:
        """The apply step: new instances for the groups changed since the last call, or None.

        Call it between two control steps; the gate's notion of "applied" moves on at once.
        """
        with self._lock:
            if not self._pending:
                return None
            self._pending.clear()
            try:
                new = self.candidate({})
            except P.ParameterError as exc:  # cannot happen after validation; never half-apply
                self._node.get_logger().error(f"parameter apply refused: {exc}")
                return None
            diffs, groups = [], {}
            for key, inst in new.items():
                old, prefix = self._applied[key], self._prefix[key]
                for f in dataclasses.fields(inst):
                    a, b = getattr(old, f.name), getattr(inst, f.name)
                    if a != b:
                        diffs.append((f"{prefix}.{f.name}" if prefix else f.name, a, b))
                if inst != old:
                    groups[key] = inst
                    self._applied[key] = inst
            return Changes(groups, diffs) if groups else None

    def _where(self, prefix: str) -> str:
        return f"{self._node.get_name()}: {prefix}" if prefix else self._node.get_name()


class _Batch:
    def __init__(self, gate: ParameterGate, changes: dict[str, Any]):
        self._gate, self._changes = gate, changes

    def __enter__(self):
        self._gate._lock.acquire()
        self._gate._batch = self._changes
        return self

    def __exit__(self, *exc):
        self._gate._batch = None
        self._gate._lock.release()
        return False


def _coerce_override(node: Node, name: str) -> None:
    # rclpy refuses an integer override for a double parameter at declaration; YAML written by
    # hand says `k1: 120`. The overrides live in a private dict (stable since Foxy).
    overrides = getattr(node, "_parameter_overrides", None)
    if isinstance(overrides, dict) and name in overrides:
        p = overrides[name]
        if p.type_ is Parameter.Type.INTEGER:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(p.value))


class WholeSetParameterService(ParameterService):
    """rclpy's parameter services, but SetParameters checks its whole request before setting.

    Same service names and types as rclpy's (``ros2 param`` and rqt work unchanged).
    """

    def _set_parameters_callback(self, request, response):
        node = self._get_node()
        gate: ParameterGate = node.parameter_gate
        parameters = [gate.coerce(Parameter.from_parameter_msg(p)) for p in request.parameters]
        reason = gate.refuse_reason(parameters)
        if reason:
            node.get_logger().warning(f"parameter set refused whole: {reason}")
            response.results = [SetParametersResult(successful=False,
                                                    reason=f"refused whole: {reason}")
                                for _ in parameters]
            return response
        with gate.batch(parameters):
            for p in parameters:
                if not node.has_parameter(p.name):   # rclpy's own reason would not name it
                    response.results.append(SetParametersResult(
                        successful=False, reason=f"parameter '{p.name}' is not declared by "
                                                 f"{node.get_name()}"))
                    continue
                if node.describe_parameter(p.name).read_only \
                        and gate.unchanged(p):
                    # `ros2 param load` of the file the node started with: not a change
                    response.results.append(SetParametersResult(
                        successful=True, reason="read-only, value unchanged"))
                    continue
                try:
                    result = node.set_parameters_atomically([p])
                except ParameterNotDeclaredException as exc:
                    result = SetParametersResult(successful=False, reason=str(exc))
                response.results.append(result)
        return response

    def _set_parameters_atomically_callback(self, request, response):
        node = self._get_node()
        gate: ParameterGate = node.parameter_gate
        parameters = [gate.coerce(Parameter.from_parameter_msg(p)) for p in request.parameters]
        reason = gate.refuse_reason(parameters)  # the core's wording, before rclpy's range check
        if reason:
            node.get_logger().warning(f"parameter set refused whole: {reason}")
            response.result = SetParametersResult(successful=False, reason=f"refused whole: {reason}")
            return response
        return super()._set_parameters_atomically_callback(request, response)


# --------------------------------------------------------------------------------------------
# Diagnostics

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
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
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
                                values=[KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()])

    def publish(self) -> None:
        try:
            msg = DiagnosticArray(status=[self.status()])
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)
        except Exception as exc:  # a context shut down between timer and publish: nothing to do
            if rclpy.ok(context=self._node.context):
                raise exc


# --------------------------------------------------------------------------------------------
# Staleness and message checks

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


# --------------------------------------------------------------------------------------------
# Messages

def labelled_array(labels: Sequence[str], values: Sequence[float]) -> Float64MultiArray:
    """A Float64MultiArray with one layout dimension per element, labelled (size 1, stride 1)."""
    labels, data = interfaces.pack_labelled(labels, values)
    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
    return msg


# --------------------------------------------------------------------------------------------
# Base node and entry point

#: Names config/params.yaml sets once in ``/**`` for several nodes; a node that does not use one
#: of them is not warned about it.
SHARED_PARAMETERS = ("odom_frame", "base_frame", "output_mode")


class CrawlerNode(Node):
    """A Node with the package's parameter gate, diagnostics, reject counter and shutdown hook."""

    def __init__(self, node_name: str, **kwargs):
        kwargs["start_parameter_services"] = False
        super().__init__(node_name, **kwargs)
        self.parameter_gate = ParameterGate(self)
        self._parameter_service = WholeSetParameterService(self)
        self.rejects = RejectCounter(self.get_logger())
        self.diagnostics = Diagnostics(self)

    def declare_group(self, cls: type, prefix: str = "", **kwargs) -> Any:
        """See :meth:`ParameterGate.declare`."""
        return self.parameter_gate.declare(cls, prefix, **kwargs)

    def watchdog(self, timeout: float) -> Watchdog:
        return Watchdog(self.get_clock(), timeout)

    def warn_unknown_overrides(self, shared: Iterable[str] = SHARED_PARAMETERS) -> list[str]:
        """Log (and return) override names this node did not declare: likely typos.

        ``shared`` names (set once in ``/**`` of config/params.yaml for several nodes) are not
        reported.
        """
        shared = set(shared)
        unknown = sorted(n for n in getattr(self, "_parameter_overrides", {})
                         if not self.has_parameter(n) and n not in shared
                         and not n.startswith("qos_overrides."))
        if unknown:
            self.get_logger().warning(f"parameters given but not used by this node: {unknown}")
        return unknown

    def on_shutdown(self) -> None:
        """Called once before the node is destroyed, while it can still publish."""


def shutdown_node(node: Node) -> None:
    """Call ``on_shutdown()`` (errors logged, not raised) and destroy the node."""
    hook = getattr(node, "on_shutdown", None)
    if hook is not None:
        try:
            hook()
        except Exception as exc:  # a failing hook must not keep the node alive
            node.get_logger().error(f"on_shutdown failed: {exc!r}")
    node.destroy_node()


def spin_until_signal(nodes: Sequence[Node], executor=None) -> None:
    """Spin ``nodes`` until SIGINT/SIGTERM (or the context shuts down), then shut them down.

    rclpy's own signal handler would shut the context down first, after which no final zero
    command could be sent; so this installs its own handlers (call from the main thread, with
    ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``).
    """
    stop = threading.Event()
    previous = {}

    def handler(signum, _frame):
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, handler)
    executor = executor or SingleThreadedExecutor(context=nodes[0].context)
    for n in nodes:
        executor.add_node(n)
    try:
        while not stop.is_set() and executor.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        for n in reversed(nodes):
            executor.remove_node(n)
            shutdown_node(n)
        executor.shutdown()
        for sig, h in previous.items():
            signal.signal(sig, h)


def make_executor(kind: str, context=None, threads: int | None = None):
    """'multi': MultiThreadedExecutor (crawler_bringup's default); 'single': SingleThreadedExecutor;
    'events': rclpy's EventsExecutor (Jazzy, experimental: a C++ event queue, no wait set
    rebuilt per wake-up; about a third of the CPU per control step, docs/sil.md), falling back
    to 'single' where rclpy has none."""
    if kind == "multi":
        return MultiThreadedExecutor(num_threads=threads, context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor(context=context)
        try:
            return EventsExecutor(context=context)
        except (io.UnsupportedOperation, AttributeError, ValueError):
            # It calls faulthandler.enable(), which needs a real stderr file descriptor; where
            # stderr is redirected in-process (pytest capture, notebooks) fall back.
            return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be 'multi', 'single' or 'events', got {kind!r}")


def run_node(node_cls: Callable[..., Node], args: Sequence[str] | None = None, **node_kwargs) -> int:
    """Entry point body: init, build the node, spin until a signal, shut down. Exit code.

    A node that cannot start (invalid parameter, unreadable file) logs why and returns 1;
    arguments rcl cannot parse give 2.
    """
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's argument parser (a malformed --ros-args): say it, briefly
        print(f"{getattr(node_cls, 'NAME', node_cls.__name__)}: cannot start: {exc}", file=sys.stderr)
        return 2
    try:
        try:
            node = node_cls(**node_kwargs)
        except (P.ParameterError, ValueError, OSError, InvalidParameterValueException) as exc:
            rclpy.logging.get_logger(getattr(node_cls, "NAME", node_cls.__name__)).fatal(
                f"cannot start: {exc}")
            return 1
        spin_until_signal([node])
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def wait_acked(publisher, timeout: float = 0.3) -> bool:
    """Wait until reliable subscribers acknowledged what ``publisher`` sent (final commands)."""
    return publisher.wait_for_all_acked(Duration(seconds=timeout))
