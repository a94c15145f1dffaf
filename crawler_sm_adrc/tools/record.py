"""crawler_record: record the package's topics into a crash-safe rosbag2 bag (MCAP or sqlite3).

The recorder is the node :class:`crawler_sm_adrc.nodes.recorder_node.BagRecorderNode`; the topic preset
and the loss accounting are :mod:`crawler_sm_adrc.trials.recording`; docs/record_report.md tells
how to use it. Every flag sets the ROS parameter of the same name, so ``--ros-args -p
storage:=sqlite3`` or ``--params-file`` work too.
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import sys

cli.require("crawler_record", "rclpy", "rosbags")   # one line naming what is missing
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.utilities import remove_ros_args  # noqa: E402

from crawler_sm_adrc.core import resources  # noqa: E402
from crawler_sm_adrc.nodes.base import run_node  # noqa: E402
from crawler_sm_adrc.nodes.recorder_node import NAME, BagRecorderNode  # noqa: E402
from crawler_sm_adrc.trials.bagwrite import STORAGES  # noqa: E402
from crawler_sm_adrc.trials.recording import (PRESET, TopicSpec, load_preset,  # noqa: E402
                                              ros_bag_qos_overrides, ros_bag_record_command)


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
            specs = load_preset(resources.resolve_parameter_file(overrides.get("preset", PRESET))) \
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
    # its loss figures were measured on the SingleThreadedExecutor (docs/record_report.md)
    return run_node(BagRecorderNode, argv, executor="single", parameter_overrides=params)


if __name__ == "__main__":
    sys.exit(main())
