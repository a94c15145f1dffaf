"""The ROS command line a node started with, read as rcl reads it, for what rclpy cannot say.

rclpy hands a node its start values merged, not where each came from. Three things a user sees
need the source, so the command line is remembered (:func:`init_context`) and read again here:

* a typo in a plain ``-p cmd_timout:=0.3`` given to a node executable alone is refused with the
  nearest name, as the same typo in the node's own params-file section is;
* a plain ``-p name:=value`` after a ``--params-file`` wins over that file's section for the
  node (rclpy merges by section, '/**' first, so the section would otherwise win whatever the
  order): the later argument wins, as rcl's rule for two values of one section;
* ``-p controller_node:name:=value`` under ``-r __ns:=/robot2`` matches no node (rcl compares it
  with the fully qualified name, and takes no namespace in that rule): the node says so and
  names the form that works.
"""

from __future__ import annotations

import dataclasses
import difflib
import sys
import weakref
from typing import Any, Iterable, Mapping, Sequence

import rclpy
import yaml

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.diagnostics import format_value

#: rcl flags followed by a value (after ``--ros-args``)
_FLAGS_WITH_VALUE = {"-p", "--param", "-r", "--remap", "--params-file", "-e", "--enclave",
                     "--log-level", "--log-file-name", "--log-config-file"}


@dataclasses.dataclass(frozen=True)
class _ContextArguments:
    args: list[str]
    one_node: bool      # a node executable: the process runs one node, its plain -p are its own


#: The command line each context was initialised with; rclpy keeps it in rcl only.
_CONTEXT_ARGS: "weakref.WeakKeyDictionary[Any, _ContextArguments]" = weakref.WeakKeyDictionary()


def init_context(args: Sequence[str] | None, *, context=None, one_node: bool = False,
                 **kwargs) -> None:
    """``rclpy.init`` that remembers ``args`` for the nodes of ``context``. ``one_node``: the
    process runs one node (a node executable), so a plain ``-p`` is given to it alone."""
    rclpy.init(args=args, context=context, **kwargs)
    ctx = context if context is not None else rclpy.utilities.get_default_context()
    _CONTEXT_ARGS[ctx] = _ContextArguments(list(args if args is not None else sys.argv),
                                           one_node)


def context_arguments(context) -> tuple[list[str], bool]:
    """(the arguments ``context`` was initialised with by :func:`init_context`, its one_node);
    ([], False) for a context initialised otherwise."""
    found = _CONTEXT_ARGS.get(context)
    return (list(found.args), found.one_node) if found else ([], False)


def _yaml_value(text: str) -> Any:
    """A ``-p`` value as rcl reads it (YAML; '' for an empty string needs quotes there too)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


@dataclasses.dataclass(frozen=True)
class StartupArguments:
    """The parameter rules of a ROS command line in their order: ``("file", path)``,
    ``("plain", name, value, own)`` (``-p name:=value``; ``own``: given to this node alone, in
    its ``cli_args`` or on its node executable's command line) and ``("node", node, name,
    value)`` (``-p node:name:=value``)."""

    rules: tuple[tuple, ...] = ()

    @classmethod
    def parse(cls, args: Sequence[str] | None, *, plain_is_own: bool = False) -> "StartupArguments":
        rules, in_ros, args, i = [], False, list(args or ()), 0
        while i < len(args):
            a = args[i]
            if a == "--ros-args":
                in_ros = True
            elif a == "--" and in_ros:
                in_ros = False
            elif in_ros and a in _FLAGS_WITH_VALUE and i + 1 < len(args):
                value, i = args[i + 1], i + 1
                if a == "--params-file":
                    rules.append(("file", value))
                elif a in ("-p", "--param") and ":=" in value:
                    lhs, _, rhs = value.partition(":=")
                    node, _, name = lhs.rpartition(":")
                    rules.append(("node", node, name, _yaml_value(rhs)) if node
                                 else ("plain", name, _yaml_value(rhs), plain_is_own))
            i += 1
        return cls(tuple(rules))

    def __add__(self, other: "StartupArguments") -> "StartupArguments":
        return StartupArguments(self.rules + other.rules)

    @property
    def params_files(self) -> tuple[str, ...]:
        return tuple(r[1] for r in self.rules if r[0] == "file")

    @property
    def plain(self) -> tuple[tuple[str, Any], ...]:
        return tuple(r[1:3] for r in self.rules if r[0] == "plain")

    @property
    def targeted(self) -> tuple[tuple[str, str, Any], ...]:
        return tuple(r[1:] for r in self.rules if r[0] == "node")

    def _file_sections(self, path: str, node_name: str) -> list[tuple[str, dict[str, Any]]]:
        """(section key, flat values) of each section of ``path`` that applies to the node."""
        try:
            doc = param_specs.load_yaml(path)
        except param_specs.ParameterError:
            return []          # rcl read it already, or refused to start
        if not isinstance(doc, Mapping):
            return []
        out = []
        for key in [k for k in doc if str(k).strip() == "/**"] + param_specs.own_sections(doc, node_name):
            section = doc[key].get("ros__parameters") if isinstance(doc[key], Mapping) else None
            if isinstance(section, Mapping):
                out.append((str(key), param_specs.flatten(section)))
        return out

    def own_names(self, node_name: str) -> dict[str, str]:
        """{parameter name: where it was given} for the names given to ``node_name`` alone: a
        matching section of a params file other than ``/**``, ``-p node:name:=``, and the
        plain ``-p`` given to it alone."""
        out: dict[str, str] = {}
        for rule in self.rules:
            if rule[0] == "file":
                for key, flat in self._file_sections(rule[1], node_name):
                    if key.strip() != "/**":
                        out.update({n: f"{rule[1]} section '{key}'" for n in flat})
            elif rule[0] == "node" and param_specs.section_matches(rule[1], node_name):
                out[rule[2]] = f"-p {rule[1]}:{rule[2]}"
            elif rule[0] == "plain" and rule[3]:
                out[rule[1]] = f"-p {rule[1]}"
        return out

    def later_plain_values(self, node_name: str) -> dict[str, Any]:
        """{name: value} of each plain ``-p`` that comes after every other rule giving the node
        that name: the value the command line's order says the node starts with."""
        last: dict[str, tuple[str, Any]] = {}
        for rule in self.rules:
            if rule[0] == "file":
                for _key, flat in self._file_sections(rule[1], node_name):
                    last.update({n: ("file", v) for n, v in flat.items()})
            elif rule[0] == "node" and param_specs.section_matches(rule[1], node_name):
                last[rule[2]] = ("node", rule[3])
            elif rule[0] == "plain":
                last[rule[1]] = ("plain", rule[2])
        return {n: v for n, (kind, v) in last.items() if kind == "plain"}

    def misaddressed(self, node_name: str) -> list[str]:
        """One sentence per ``-p <name>:NAME:=V`` meant for this node (its base name) that rcl
        does not apply, because the node runs in a namespace."""
        ns, _, short = node_name.rpartition("/")
        out = []
        for node, name, value in self.targeted:
            if node.strip("/") == short and not param_specs.section_matches(node, node_name):
                text = value if isinstance(value, str) else format_value(value)
                out.append(f"-p {node}:{name}:={text} does not apply to "
                           f"{node_name}: rcl matches '-p node:name:=' with the full name "
                           f"(/{node.strip('/')}) and takes no namespace in it; give "
                           f"-p {name}:=... (this node's command line) or a params file "
                           f"section '{node_name}' (or '/**/{short}')")
        return out


def unknown_parameter_message(node_name: str, unknown: Mapping[str, str],
                              known: Iterable[str]) -> str:
    """The sentence naming each unknown given parameter, where it came from, and the nearest
    name the node has (a typo's likely fix)."""
    known = sorted(known)
    parts = []
    for name, where in sorted(unknown.items()):
        near = difflib.get_close_matches(name, known, n=1)
        parts.append(f"'{name}' ({where}{f'; did you mean {near[0]!r}?' if near else ''})")
    return f"{node_name}: unknown parameter{'s' if len(parts) > 1 else ''}: " + ", ".join(parts)
