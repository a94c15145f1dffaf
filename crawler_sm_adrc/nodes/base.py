"""The package's node base and entry point: CrawlerNode, run_node, spin until a signal, shutdown.

CrawlerNode gives every node the parameter gate (nodes/parameters.py, nodes/set_services.py,
nodes/command_line.py), its diagnostics status and
reject counter (nodes/diagnostics.py) and an ``on_shutdown`` hook that still may publish (a
final zero command); :func:`run_node` is each executable's ``main``.
"""

from __future__ import annotations

import array
import io
import signal
import sys
import threading
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from geometry_msgs.msg import Vector3Stamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from crawler_sm_adrc import interfaces
from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.diagnostics import ClockSources, Diagnostics, RejectCounter, Watchdog
from crawler_sm_adrc.nodes.command_line import (StartupArguments, context_arguments,
                                                init_context, unknown_parameter_message)
from crawler_sm_adrc.nodes.parameters import SHARED_PARAMETERS, ParameterGate, StartupParams
from crawler_sm_adrc.nodes.set_services import WholeSetParameterServices
from crawler_sm_adrc.nodes.usage import usage_text

__all__ = ["CrawlerNode", "LabelledArray", "StampedTrackCmd", "init_context", "labelled_array",
           "make_executor", "node_main", "run_node", "shutdown_node", "spin_until_signal",
           "usage_text", "wait_acked"]


def labelled_array(labels: Sequence[str], values: Sequence[float]) -> Float64MultiArray:
    """A Float64MultiArray with one layout dimension per element, labelled (size 1, stride 1)."""
    labels, data = interfaces.pack_labelled(labels, values)
    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
    return msg


def stamped_track_cmd(stamp, left: float, right: float) -> Vector3Stamped:
    """``track_cmd_stamped``: the track command (x = left, y = right) stamped with the time it
    was computed (a builtin_interfaces/Time on the node's clock)."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp
    msg.vector.x, msg.vector.y = float(left), float(right)
    return msg


class LabelledArray:
    """One labelled Float64MultiArray, built once and refilled per publication: a control
    period then builds no message and no layout (a message is serialised when published, so
    refilling the same one afterwards changes nothing sent)."""

    def __init__(self, labels: Sequence[str]):
        self.msg = labelled_array(labels, [0.0] * len(labels))
        self._n = len(labels)

    def __call__(self, values: Sequence[float]) -> Float64MultiArray:
        if len(values) != self._n:
            raise ValueError(f"{len(values)} values for {self._n} labels "
                             f"{[d.label for d in self.msg.layout.dim]}")
        self.msg.data = array.array("d", values)   # typed: the setter checks no element
        return self.msg


class StampedTrackCmd:
    """``track_cmd_stamped`` as :func:`stamped_track_cmd` builds it, one message refilled."""

    def __init__(self):
        self.msg = Vector3Stamped()

    def __call__(self, stamp_ns: int, left: float, right: float) -> Vector3Stamped:
        msg = self.msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.vector.x, msg.vector.y = float(left), float(right)
        return msg


class CrawlerNode(Node):
    """A Node with the package's parameter gate, diagnostics, reject counter and shutdown hook."""

    def __init__(self, node_name: str, **kwargs):
        # Every given value is a parameter at first: the gate takes its groups' values from
        # there (public API, no look into rclpy's overrides) and drops the rest.
        kwargs["automatically_declare_parameters_from_overrides"] = True
        super().__init__(node_name, **kwargs)
        context_args, one_node = context_arguments(self.context)
        self.startup_arguments = (
            StartupArguments.parse(context_args, plain_is_own=one_node)
            + StartupArguments.parse(kwargs.get("cli_args"), plain_is_own=True))
        self._override_names = {p.name for p in kwargs.get("parameter_overrides") or ()}
        self._take_later_plain_values()
        self.parameter_gate = ParameterGate(self)
        self._parameter_services = WholeSetParameterServices(self, self.parameter_gate)
        self.startup: StartupParams = self.declare_group(StartupParams, key="startup",
                                                         read_only=True)
        for line in self.startup_arguments.misaddressed(self.get_fully_qualified_name()):
            self.get_logger().warning(line)
        self.rejects = RejectCounter(self.get_logger())
        self.diagnostics = Diagnostics(self)
        self.clock_sources = ClockSources(self)

    def create_publisher(self, *args, event_callbacks: PublisherEventCallbacks | None = None,
                         **kwargs):
        """rclpy's, without the default QoS-event handlers on publishers unless callbacks are
        given: each handler joins every wait of the executor (two per publisher, about a third
        of the entities a SingleThreadedExecutor rebuilds its wait set from at each wake-up).
        An incompatible subscriber is still reported: by its own side (a requested-QoS event)
        and by this node's subscriptions, which keep theirs."""
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)

    def _take_later_plain_values(self) -> None:
        """A plain ``-p name:=value`` after a ``--params-file`` wins over the file's section for
        this node (rclpy would give the section the value whatever the order)."""
        later = self.startup_arguments.later_plain_values(self.get_fully_qualified_name())
        for name, value in later.items():
            if name in self._override_names or not self.has_parameter(name):
                continue
            current = self.get_parameter(name)
            wanted = Parameter(name, value=value)
            if current.type_ != wanted.type_ or current.value != wanted.value:
                self.undeclare_parameter(name)
                self.declare_parameter(name, value, ignore_override=True)

    def declare_group(self, cls: type, prefix: str = "", **kwargs) -> Any:
        """See :meth:`ParameterGate.declare`."""
        return self.parameter_gate.declare(cls, prefix, **kwargs)

    def watchdog(self, timeout: float) -> Watchdog:
        return Watchdog(self.get_clock(), timeout)

    def check_unknown_parameters(self, shared: Iterable[str] = SHARED_PARAMETERS) -> list[str]:
        """Refuse to start (ParameterError) on a given parameter this node does not have that
        was given to it alone: its own section of a params file, ``-p node:name:=``, a plain
        ``-p`` on its node executable's command line (or in its ``cli_args``), or the
        constructor's ``parameter_overrides``; a typo such as ``cmd_timout`` would otherwise
        leave the default running. ``unknown_parameters: warn`` logs it instead. Names given to
        every node (``/**``, a plain ``-p`` of crawler_bringup's command line) are logged as a
        warning: another node may use them.
        Call it once every group is declared; the unused values are undeclared. Returns every
        unknown name, but for ``shared`` ones (set once in ``/**`` for several nodes).
        """
        unknown = self.parameter_gate.drop_unused(shared)
        own = self.startup_arguments.own_names(self.get_fully_qualified_name())
        own.update({n: "parameter_overrides" for n in self._override_names})
        mine = {n: own[n] for n in unknown if n in own}
        others = [n for n in unknown if n not in own]
        known = self.parameter_gate.names()
        if mine:
            message = unknown_parameter_message(self.get_name(), mine, known)
            if self.startup.unknown_parameters == "error":
                raise param_specs.ParameterError(f"{message}; to start anyway, set "
                                                 f"unknown_parameters: warn")
            self.get_logger().warning(message)
        if others:
            self.get_logger().warning(f"parameters given to every node, not used by this one: "
                                      f"{others}")
        return unknown

    def on_shutdown(self) -> None:
        """Called once before the node is destroyed, while it can still publish."""


def shutdown_node(node: Node) -> None:
    """Call ``on_shutdown()`` (errors logged, not raised), publish the node's last diagnostics
    status (STALE "stopped") and destroy the node."""
    hook = getattr(node, "on_shutdown", None)
    if hook is not None:
        try:
            hook()
        except Exception as exc:  # a failing hook must not keep the node alive
            node.get_logger().error(f"on_shutdown failed: {exc!r}")
    diagnostics = getattr(node, "diagnostics", None)
    if isinstance(diagnostics, Diagnostics):
        try:
            diagnostics.stop()
        except Exception as exc:  # the context is already gone: nobody to tell
            node.get_logger().warning(f"final diagnostics not sent: {exc!r}")
    node.destroy_node()


def spin_until_signal(nodes: Sequence[Node], executor=None) -> None:
    """Spin ``nodes`` until SIGINT/SIGTERM (or the context shuts down, or a node's ``run_ended``
    is set: sim_node's end_at_goal), then shut them down.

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
        while not stop.is_set() and executor.context.ok() and \
                not any(getattr(n, "run_ended", False) for n in nodes):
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
    """'multi': MultiThreadedExecutor (slowest under the GIL); 'single': SingleThreadedExecutor;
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


#: The executor a node executable spins (``--executor``): rclpy's EventsExecutor costs about
#: half the CPU per control period of the SingleThreadedExecutor (benchmarks/bench_node_cpu.py).
EXECUTABLE_EXECUTORS = ("events", "single")


def run_node(node_cls: Callable[..., Node], args: Sequence[str] | None = None, *,
             executor: str = "events", **node_kwargs) -> int:
    """Entry point body: init, build the node, spin until a signal, shut down. Exit code.

    A node that cannot start (invalid parameter, unreadable file) logs why and returns 1;
    arguments rcl cannot parse give 2. ``executor``: one of :data:`EXECUTABLE_EXECUTORS`
    (:func:`make_executor`).
    """
    try:
        init_context(args, one_node=True, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl's argument parser (a malformed --ros-args): say it, briefly
        print(f"{getattr(node_cls, 'NAME', node_cls.__name__)}: cannot start: {exc}", file=sys.stderr)
        return 2
    try:
        try:
            node = node_cls(**node_kwargs)
        except (param_specs.ParameterError, ValueError, OSError, InvalidParameterValueException) as exc:
            rclpy.logging.get_logger(getattr(node_cls, "NAME", node_cls.__name__)).fatal(
                f"cannot start: {exc}")
            return 1
        spin_until_signal([node], make_executor(executor, context=node.context))
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def node_main(node_cls, args: Sequence[str], **node_kwargs) -> int:
    """A node executable's ``main``: ``--help`` prints its usage and exits 0 without starting
    anything (no rcl, no bus); ``--executor`` picks what it spins; a flag that is neither ROS's
    (``--ros-args ... [--]``) nor one of these is refused (exit 2), never passed over;
    otherwise :func:`run_node`."""
    import argparse

    from crawler_sm_adrc import cli
    args = list(args)
    own, _ros = cli.split_ros_args(args[1:])
    module = sys.modules.get(node_cls.__module__)
    doc = (module.__doc__ or "").strip().split("\n\n", 1)[0] if module else ""
    ap = cli.parser(node_cls.NAME, doc,
                    usage=f"{node_cls.NAME} [-h] [--executor {{{','.join(EXECUTABLE_EXECUTORS)}}}] "
                          "[--ros-args ... [--]]",
                    epilog=usage_text(node_cls), formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--executor", choices=EXECUTABLE_EXECUTORS, default="events",
                    help="what the node spins: rclpy's EventsExecutor (default; about half the CPU "
                         "per control period) or its SingleThreadedExecutor")
    try:
        opts = ap.parse_args(own)
    except SystemExit as exc:   # --help (0) or an unknown argument (2): argparse said why
        return int(exc.code or 0)
    return run_node(node_cls, args, executor=opts.executor, **node_kwargs)


def wait_acked(publisher, timeout: float = 0.3) -> bool:
    """Wait until reliable subscribers acknowledged what ``publisher`` sent (final commands)."""
    return publisher.wait_for_all_acked(Duration(seconds=timeout))
