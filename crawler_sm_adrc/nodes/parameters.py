"""Node parameters from the core's dataclasses, and the validate/apply gate, on public rclpy API.

A node declares its ROS parameters from a core parameter dataclass
(:meth:`ParameterGate.declare`), so the dataclass default, unit, range and doc are the ROS
default and descriptor. Changes go through two steps, in the style of ros2/demos
``demo_nodes_py/parameters/set_parameters_callback.py``:

* validate (``add_on_set_parameters_callback``): the whole candidate set is checked with the
  core's own :func:`params.validate`; one bad value refuses the set and the reason names it;
* apply (``add_post_set_parameters_callback`` stages; the node calls
  :meth:`ParameterGate.take_pending` at the top of its control step), so new values take effect
  between two control steps, never in the middle of one.

The startup values: the node is created with ``automatically_declare_parameters_from_overrides``,
so every value given (``--params-file``, ``-p``, constructor overrides) is a parameter at first;
:meth:`ParameterGate.declare` takes each given value of a group (an integer for a double becomes
a double), checks the group with the core, and declares it again with its descriptor.
:meth:`ParameterGate.drop_unused` removes (and names) the given values no group took.

Beside it: ``set_services`` (a set request checked as a whole), ``command_line`` (where the
start values came from), ``usage`` (the parameter table of ``--help``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
from typing import Any, Callable, Iterable, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterNotDeclaredException)
from rclpy.node import Node
from rclpy.parameter import Parameter

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.diagnostics import format_value

#: Parameters rclpy's Node declares itself (read from the given values like any other).
_RCLPY_OWN = ("use_sim_time", "start_type_description_service")

#: Names config/params.yaml sets once in ``/**`` for several nodes; a node that does not use one
#: of them is not warned about it, and a set request naming one is not refused for it.
SHARED_PARAMETERS = ("odom_frame", "base_frame", "output_mode")


@dataclasses.dataclass(frozen=True)
class StartupParams:
    """What every node of the package does with the parameters it was given at start."""

    unknown_parameters: str = param_specs.spec(
        "error", choices=("error", "warn"),
        doc="a parameter the node does not have, given to it alone (its own section of a params "
            "file, '-p node:name:=', a plain '-p' of its executable), a typo such as "
            "'cmd_timout': 'error' refuses to start naming the nearest name, 'warn' starts on "
            "the defaults and logs it (read-only)")


_ROS_TYPES = {"float": Parameter.Type.DOUBLE, "int": Parameter.Type.INTEGER,
              "bool": Parameter.Type.BOOL, "str": Parameter.Type.STRING}
_INT64 = 2 ** 63 - 1


def range_text(row: Mapping[str, Any]) -> str:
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
                            additional_constraints=range_text(row), read_only=read_only)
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
        return ", ".join(f"{n}: {format_value(a)} -> {format_value(b)}" for n, a, b in self.diffs) or "nothing"


class ParameterGate:
    """Validate-then-apply for a node's parameter groups (each group one core dataclass).

    A group with prefix ``'linear'`` owns the ROS parameters ``linear.<field>``; prefix ``''``
    owns the bare field names. Groups are known by a key (default: the prefix), so several
    dataclasses can share the bare names. Parameters no group owns (``use_sim_time``) pass.
    """

    def __init__(self, node: Node):
        self._node = node
        # What was given at startup: the node declared it all from its overrides.
        self._given = {n for n in node.get_parameters_by_prefix("")
                       if n not in _RCLPY_OWN and not node.describe_parameter(n).read_only}
        #: every value the node started with, by name (rclpy's own included)
        self.started_with = {n: p.value for n, p in node.get_parameters_by_prefix("").items()}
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
        rows = [r for r in param_specs.describe(cls) if r["name"] not in exclude]
        read_only = {r["name"] for r in rows} if read_only is True else set(read_only or ())
        fixed = {f.name: getattr(base, f.name) for f in dataclasses.fields(cls)
                 if f.name in exclude} if base is not None else {}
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
            defaults[field] = default
            value = self._take_given(name)
            if value is not None:
                # YAML written by hand says `k1: 120` for a double parameter.
                given[field] = float(value) if ros_type is Parameter.Type.DOUBLE \
                    and isinstance(value, int) and not isinstance(value, bool) else value
        # The core's check first, so a bad startup value gets the same message as a bad set.
        instance = param_specs.validate(cls, {**fixed, **defaults, **given}, where=self._where(prefix))
        for row in rows:
            field = row["name"]
            name = f"{prefix}.{field}" if prefix else field
            try:
                node.declare_parameter(name, given.get(field, defaults[field]),
                                       descriptor_for(row, read_only=field in read_only),
                                       ignore_override=True)
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise param_specs.ParameterError(f"{node.get_name()}: parameter '{name}': {exc}") from exc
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

    def _take_given(self, name: str) -> Any:
        """The value given at startup for ``name`` (None if none), its first declaration undone."""
        if name not in self._given or not self._node.has_parameter(name):
            return None
        self._given.discard(name)
        value = self._node.get_parameter(name).value
        self._node.undeclare_parameter(name)
        return value

    def drop_unused(self, shared: Iterable[str] = ()) -> list[str]:
        """Undeclare the given values no group took; return their names, but for ``shared``
        ones (set once for several nodes) and ``qos_overrides.*`` (rclpy's own)."""
        unused, self._given = sorted(n for n in self._given if self._node.has_parameter(n)), set()
        for name in unused:
            self._node.undeclare_parameter(name)
        shared = set(shared)
        return [n for n in unused if n not in shared and not n.startswith("qos_overrides.")]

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

    def names(self) -> list[str]:
        """Every parameter name the declared groups own."""
        return sorted(self._owner)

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
                out[key] = param_specs.validate(cls, values, where=self._where(self._prefix[key]), base=base)
            except param_specs.ParameterError as exc:
                problems.append(str(exc))
        if not problems:
            for check in self._checks:
                try:
                    check(out)
                except (param_specs.ParameterError, ValueError) as exc:
                    problems.append(str(exc))
        if problems:
            raise param_specs.ParameterError("; ".join(problems))
        return out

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
            except param_specs.ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        with self._lock:
            for p in parameters:
                if self.owns(p.name):
                    self._pending[p.name] = p.value

    @contextlib.contextmanager
    def batch(self, parameters: Sequence[Parameter]):
        """Context in which each one-at-a-time set is validated as part of the whole list."""
        with self._lock:
            self._batch = {p.name: p.value for p in parameters if self.owns(p.name)}
            try:
                yield self
            finally:
                self._batch = None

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
            except param_specs.ParameterError as exc:  # cannot happen after validation; never half-apply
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
