"""What every command-line tool of the package shares: its parser, ``--ros-args``, missing
optional packages, files it must not overwrite, and Ctrl-C.

* :func:`parser`: argparse without prefix matching (``--particle 3`` is an error, not
  ``--particles``); unknown flags are errors (argparse's own). :func:`int_at_least`,
  :data:`positive_int`, :data:`non_negative_int`: the integer argument types the tools share.
* :func:`split_ros_args`: ROS arguments (``--ros-args ... [--]``, several blocks allowed, as rcl
  reads them) apart from the tool's own. A tool that starts no ROS node ignores them with one
  line saying so (:func:`ignore_ros_args`), so ``ros2 run`` and launch files may pass them.
* :func:`require`: an optional package (the ``tools`` extra: matplotlib, tqdm, rosbags, ...)
  that is missing is one line naming it and how to install it (:class:`MissingDependency`).
* :func:`check_new_file`: an existing output file is kept unless ``--force``.
* :func:`run`: the console-script wrapper: Ctrl-C at any point (start-up included) exits 130
  with one line, a missing package exits 1 with one line; no traceback for either.

Importing this module also installs a ``sys.excepthook`` that prints those two cases as one line
when they happen outside :func:`run` (a tool's module-level imports, before its ``main``); any
other exception goes to the previous hook unchanged. Each tool imports this module first.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Callable, Sequence

#: Python module -> (pip distribution, rosdep key in package.xml) of the optional packages.
OPTIONAL = {
    "matplotlib": ("matplotlib", "python3-matplotlib"),
    "tqdm": ("tqdm", "python3-tqdm"),
    "rosbags": ("rosbags", "python3-rosbags-pip"),
    "mcap": ("mcap", "mcap-ros2-support"),   # rosdep has no key for mcap alone: this pulls it in
    "rclpy": (None, "rclpy: source a ROS 2 Jazzy install, or the venv's ros-jazzy-rclpy wheels"),
}


class MissingDependency(ImportError):
    """An optional package a tool needs is not installed (the message names it)."""


def _prog() -> str:
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "crawler_sm_adrc"


def _excepthook(kind, exc, tb, _previous=sys.excepthook):
    if issubclass(kind, MissingDependency):
        print(f"{_prog()}: error: {exc}", file=sys.stderr)
    elif issubclass(kind, KeyboardInterrupt):
        print(f"\n{_prog()}: interrupted", file=sys.stderr)
    else:
        _previous(kind, exc, tb)


if not getattr(sys.excepthook, "_crawler_cli", False):
    _excepthook._crawler_cli = True
    sys.excepthook = _excepthook


class CommandLineError(ValueError):
    """Bad arguments found after parsing (exit code 2, like argparse's own errors)."""


def parser(prog: str, description: str, **kwargs) -> argparse.ArgumentParser:
    """An ArgumentParser for a tool: no abbreviations of long options."""
    return argparse.ArgumentParser(prog=prog, description=description, allow_abbrev=False, **kwargs)


def int_at_least(lo: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer >= ``lo``, with a message naming what was expected."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {what} integer, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be a {what} integer, got {value}")
        return value
    return parse


#: argparse types of the tools' counts (particles, iterations, workers) and seeds.
positive_int = int_at_least(1, "positive")
non_negative_int = int_at_least(0, "non-negative")


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the tool's arguments, the ROS arguments): each ``--ros-args`` block runs to a lone ``--``
    or the end (rcl's rule); the ROS list keeps its ``--ros-args`` flags, drops the ``--``."""
    ours, ros, inside = [], [], False
    for a in argv:
        if a == "--ros-args":
            inside = True
            ros.append(a)
        elif inside and a == "--":
            inside = False
        elif inside:
            ros.append(a)
        else:
            ours.append(a)
    return ours, ros


def ignore_ros_args(prog: str, argv: Sequence[str]) -> list[str]:
    """The tool's arguments; ROS arguments, if any, are dropped with one line on stderr (a tool
    without a ROS node has nothing to apply them to)."""
    ours, ros = split_ros_args(argv)
    if ros:
        print(f"{prog}: ignoring ROS arguments (this tool starts no ROS node): {' '.join(ros)}",
              file=sys.stderr)
    return ours


def require(prog: str, *modules: str):
    """Import ``modules`` (the first is returned); a missing one raises MissingDependency."""
    out = []
    for name in modules:
        try:
            out.append(importlib.import_module(name))
        except ImportError as exc:
            if getattr(exc, "name", None) not in (name, name.split(".")[0]):
                raise
            top = name.split(".")[0]
            pip, rosdep = OPTIONAL.get(top, (top, None))
            how = []
            if pip:
                how.append(f"pip install {pip}")
            if rosdep:
                how.append(f"rosdep key {rosdep}")
            raise MissingDependency(f"{prog} needs the Python package '{top}', which is not installed"
                                    + (f" ({'; '.join(how)})" if how else "")) from None
    return out[0] if out else None


def check_new_file(path: Path, force: bool, what: str = "output") -> Path:
    """``path`` if it does not exist (or ``force``); else CommandLineError naming --force."""
    path = Path(path)
    if path.exists() and not force:
        raise CommandLineError(f"{what} '{path}' exists: not overwritten (give --force to replace it)")
    return path


def run(prog: str, main: Callable[[], int]) -> int:
    """``main()``'s exit code; Ctrl-C -> 130, a missing package -> 1, one line each on stderr."""
    try:
        return main()
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return 130
    except MissingDependency as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
