"""crawler_bringup: start a chosen set of the package's nodes in one process, for machines
without ``ros2 launch``.

    crawler_bringup --nodes sim,guidance,controller                      # SIL on sim time
    crawler_bringup --nodes sim,guidance,controller --record run1        # ... and its bag
    crawler_bringup --nodes guidance,controller,can_bridge --params-file my.yaml
    crawler_bringup --nodes controller --ros-args -p controller_node:rate_hz:=50.0

Every node reads the same ``--params-file`` (its own section and ``/**``), exactly as with
``ros2 run ... --ros-args --params-file``; anything after ``--ros-args`` goes to ROS unchanged.
The nodes spin in one executor, by default (``--executor auto``) rclpy's EventsExecutor when
every node publishes from the executor's thread only (guidance, controller), else the
SingleThreadedExecutor (sim_node's stepping thread and the CAN bridge's receive thread publish
from threads of their own, where the EventsExecutor can deadlock). ``--executor multi`` (the
MultiThreadedExecutor) stays available but is the slowest under Python's GIL: tens of ms of CPU
per 10 ms control step (docs/sil.md); it logs a warning. SIGINT/SIGTERM stop the executor, then
each node's ``on_shutdown`` runs in reverse start order (controller and CAN bridge: a final zero
command), then the nodes are destroyed. With ``sim`` a SIL trial ends by itself: sim_node stops
once guidance_node reports the goal and the robot is at rest (``end_at_goal``, default true), and
the bringup then exits as after a signal. ``--record BAG`` adds crawler_record (started first,
shut down last: the final zero commands are in the bag), and sim_node holds sim time until it
has subscribed (``wait_for_recorder``): the bag holds the trial from rest to the goal. Exit code
0 after a signal or the end of the trial, 1 if a node cannot start, 2 for a bad command line.
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import importlib
import os
import sys
from pathlib import Path
from typing import Sequence

#: --nodes key -> executable / node name, in start order (shutdown runs in reverse).
NODES = {"sim": "sim_node", "guidance": "guidance_node", "controller": "controller_node",
         "can_bridge": "can_bridge_node"}
#: Nodes that publish from a thread of their own (not safe with rclpy's EventsExecutor.spin).
OWN_THREADS = {"sim", "can_bridge"}
MULTI_WARNING = ("the MultiThreadedExecutor costs tens of ms of CPU per 10 ms control step under "
                 "Python's GIL (late and missed steps on a busy CPU): prefer --executor single or auto")


def default_executor(keys: Sequence[str]) -> str:
    """``--executor auto``: 'events' if no node of ``keys`` publishes from its own thread, else
    'single'."""
    return "single" if OWN_THREADS & set(keys) else "events"


def node_class(key: str) -> type:
    """The node class of a ``--nodes`` key: the class in ``nodes/<exe>.py`` whose NAME is <exe>."""
    if key not in NODES:
        raise ValueError(f"unknown node '{key}': choose from {', '.join(NODES)}")
    exe = NODES[key]
    module = importlib.import_module(f"crawler_sm_adrc.nodes.{exe}")
    for value in vars(module).values():
        if isinstance(value, type) and getattr(value, "NAME", None) == exe \
                and value.__module__ == module.__name__:
            return value
    raise ValueError(f"crawler_sm_adrc.nodes.{exe} defines no node class with NAME = '{exe}'")


def parse_nodes(text: str) -> list[str]:
    """'sim,guidance,controller' -> keys in start order; unknown or repeated keys are errors."""
    keys = [k.strip() for k in text.split(",") if k.strip()]
    if not keys:
        raise ValueError("--nodes is empty: name at least one of " + ", ".join(NODES))
    unknown = [k for k in keys if k not in NODES]
    if unknown:
        raise ValueError(f"unknown node(s) {unknown}: choose from {', '.join(NODES)}")
    if len(set(keys)) != len(keys):
        raise ValueError(f"a node is named twice in --nodes {text!r}")
    return [k for k in NODES if k in keys]


def resolve_params_file(value: str | None) -> Path | None:
    """A ``--params-file`` as given (relative to the current directory) if it exists, else
    relative to the package share (``config/params.yaml`` works from anywhere); None: the
    package's default ``config/params.yaml`` if installed."""
    from crawler_sm_adrc.core import resources

    if value is None:
        default = resources.config_path("params.yaml")
        return default if default.is_file() else None
    return resources.find_file(value, "--params-file")


def build_parser() -> argparse.ArgumentParser:
    ap = cli.parser(
        "crawler_bringup", __doc__.split("\n\n")[0].replace("\n", " "),
        epilog="Arguments after --ros-args are passed to ROS (e.g. -p node:name:=value, -r a:=b).")
    ap.add_argument("--nodes", default="sim,guidance,controller",
                    help=f"comma-separated subset of {','.join(NODES)} (default: sim,guidance,controller)")
    ap.add_argument("--params-file", default=None,
                    help="ROS parameter YAML for every node (default: the package's config/params.yaml)")
    ap.add_argument("--use-sim-time", choices=("auto", "true", "false"), default="auto",
                    help="auto: true when 'sim' is among the nodes (sim_node publishes /clock), "
                         "else as the parameter file says")
    ap.add_argument("--executor", choices=("auto", "single", "events", "multi"), default="auto",
                    help="auto (default): events for guidance/controller alone, else single; "
                         "single: SingleThreadedExecutor; events: rclpy's experimental "
                         "EventsExecutor (least CPU); multi: MultiThreadedExecutor (slowest, "
                         "warns)")
    ap.add_argument("--threads", type=int, default=None,
                    help="threads of the MultiThreadedExecutor (default: one per CPU)")
    ap.add_argument("--record", metavar="BAG", default=None,
                    help="also record the run with crawler_record into BAG (must not exist); with "
                         "'sim', sim time waits until the recorder has subscribed")
    return ap


#: (our arguments, the ROS arguments): each ``--ros-args`` block to a lone ``--`` or the end.
split_ros_args = cli.split_ros_args


def ros_arguments(params_file: Path | None, sim_time: bool | None, ros_args: Sequence[str],
                  wait_for_recorder: bool = False) -> list[str]:
    """The rcl command line: the parameter file, then use_sim_time (and sim_node's
    wait_for_recorder), then the user's arguments (later wins at equal specificity, so the user's
    ``-p use_sim_time:=...`` has the last word)."""
    out = ["--ros-args"]
    if params_file is not None:
        out += ["--params-file", str(params_file)]
    if sim_time is not None:
        out += ["-p", f"use_sim_time:={'true' if sim_time else 'false'}"]
    if wait_for_recorder:
        out += ["-p", "sim_node:wait_for_recorder:=true"]
    return out + list(ros_args)


def create_recorder(bag: str):
    """crawler_record's node, recording into ``bag``."""
    from rclpy.parameter import Parameter

    from crawler_sm_adrc.nodes.recorder_node import BagRecorderNode
    return BagRecorderNode(parameter_overrides=[Parameter("output", value=str(bag))])


def create_nodes(keys: Sequence[str], **node_kwargs) -> list:
    """Build the nodes of ``keys`` in start order; on failure destroy those built and re-raise."""
    nodes = []
    try:
        for key in keys:
            nodes.append(node_class(key)(**node_kwargs))
    except BaseException:
        for n in reversed(nodes):
            n.destroy_node()
        raise
    return nodes


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run("crawler_bringup", lambda: _main(argv))


def _main(argv) -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    argv = sys.argv[1:] if argv is None else list(argv)
    ours, ros_args = split_ros_args(argv)
    ap = build_parser()
    opts = ap.parse_args(ours)
    try:
        keys = parse_nodes(opts.nodes)
        params_file = resolve_params_file(opts.params_file)
        if opts.threads is not None and opts.threads < 1:
            raise ValueError(f"--threads must be at least 1, got {opts.threads}")
        if opts.record is not None and Path(opts.record).exists():
            raise ValueError(f"--record {opts.record}: exists already; a bag is never overwritten")
    except ValueError as exc:
        ap.error(str(exc))  # exits with 2
    sim_time = {"true": True, "false": False}.get(opts.use_sim_time,
                                                  True if "sim" in keys else None)

    import rclpy
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.signals import SignalHandlerOptions

    from crawler_sm_adrc.core.params import ParameterError
    from crawler_sm_adrc.nodes.base import init_context, make_executor, spin_until_signal

    recording = opts.record is not None
    init_context(["crawler_bringup", *ros_arguments(params_file, sim_time, ros_args,
                                                    wait_for_recorder=recording and "sim" in keys)],
                 signal_handler_options=SignalHandlerOptions.NO)
    log = rclpy.logging.get_logger("crawler_bringup")
    try:
        try:
            nodes = create_nodes(keys)
            if recording:       # first in the list: shut down last, after the final commands
                try:
                    nodes.insert(0, create_recorder(opts.record))
                except BaseException:
                    for n in reversed(nodes):
                        n.destroy_node()
                    raise
        except (ParameterError, ValueError, OSError, ImportError,
                InvalidParameterValueException) as exc:
            log.fatal(f"cannot start: {exc}")
            return 1
        kind = default_executor(keys) if opts.executor == "auto" else opts.executor
        if recording and opts.executor == "auto":
            kind = "single"     # the recorder takes its backlogs in its callbacks: not events
        if kind == "multi":
            log.warning(MULTI_WARNING)
        executor = make_executor(kind, threads=opts.threads)
        log.info(f"running {', '.join(n.get_name() for n in nodes)} in one {type(executor).__name__}"
                 f" (params: {params_file or 'none'}, use_sim_time: "
                 f"{'from the file' if sim_time is None else sim_time})")
        spin_until_signal(nodes, executor)   # after SIGINT/SIGTERM or the sim's end, nodes shut down
        if any(getattr(n, "run_ended", False) for n in nodes):
            log.info("the simulation ended at the goal (sim_node end_at_goal; -p "
                     "sim_node:end_at_goal:=false runs on)")
        log.info("all nodes shut down")
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
