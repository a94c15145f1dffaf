"""The pure floors (core, tuning, canbus, identify, trials) never reach ROS: by source scan and by a real import."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "crawler_sm_adrc"
PURE = ("core", "tuning", "canbus", "identify", "trials")
#: Single modules of the pure floor outside those folders.
PURE_MODULES = ("interfaces",)

# Top-level modules that belong to ROS' runtime (rclpy, its C layers, launch) ...
ROS_MODULES = {
    "rclpy", "rcl", "rmw", "rmw_implementation", "rosidl_runtime_py", "rosidl_parser",
    "launch", "launch_ros", "tf2_ros", "message_filters", "rosbag2_py", "ros2cli",
}
# ... and any interface package, by its naming convention (std_msgs, std_srvs, rcl_interfaces)
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")
# The floors above, which may import rclpy themselves: a pure module must not import them either.
UPPER_FLOORS = (f"{PACKAGE}.nodes", f"{PACKAGE}.tools")


def _forbidden(module: str) -> bool:
    top = module.split(".")[0]
    return (
        top in ROS_MODULES
        or top.endswith(ROS_SUFFIXES)
        or any(module == f or module.startswith(f + ".") for f in UPPER_FLOORS)
    )


def _imported_modules(source: str, module: str, is_package: bool):
    """Absolute names of every module the source imports (relative imports resolved), with lines.

    ``module`` is the dotted name of the file itself; calls to ``importlib.import_module`` or
    ``__import__`` with a literal name count too.
    """
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            yield prefix, node.lineno
            for alias in node.names:  # `from crawler_sm_adrc import nodes` imports a module
                yield f"{prefix}.{alias.name}", node.lineno
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and (
                (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__"))
            )
        ):
            yield node.args[0].value, node.lineno


def _violations(source: str, module: str, is_package: bool = False):
    return sorted({(m, line) for m, line in _imported_modules(source, module, is_package) if _forbidden(m)})


def _pure_files():
    files = []
    for floor in PURE:
        files += sorted((ROOT / PACKAGE / floor).rglob("*.py"))
    return files + [ROOT / PACKAGE / f"{m}.py" for m in PURE_MODULES]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@pytest.mark.parametrize(
    "source, offending",
    [
        ("import rclpy", {"rclpy"}),
        ("from rclpy.node import Node", {"rclpy.node", "rclpy.node.Node"}),
        ("import numpy, nav_msgs.msg as m", {"nav_msgs.msg"}),
        ("from std_srvs.srv import Trigger", {"std_srvs.srv", "std_srvs.srv.Trigger"}),
        ("from ..nodes import common", {"crawler_sm_adrc.nodes", "crawler_sm_adrc.nodes.common"}),
        ("from .. import tools", {"crawler_sm_adrc.tools"}),
        ("import importlib\nimportlib.import_module('launch_ros.actions')", {"launch_ros.actions"}),
        ("def f():\n    import rcl_interfaces.msg", {"rcl_interfaces.msg"}),
        ("import numpy\nimport yaml\nfrom . import xp\nfrom .params import spec", set()),
        ("try:\n    import ament_index_python\nexcept ImportError:\n    pass", set()),
    ],
)
def test_scanner_flags_ros_imports(source, offending):
    """The scan itself: it catches each way of importing ROS and lets the pure imports through."""
    found = {m for m, _ in _violations(source, f"{PACKAGE}.core.example")}
    assert found == offending


def test_pure_floors_do_not_import_ros():
    files = _pure_files()
    assert any(f.parent.name == "core" for f in files), f"no modules found under {ROOT / PACKAGE / 'core'}"
    problems = []
    for path in files:
        module = _module_name(path)
        for imported, line in _violations(path.read_text(encoding="utf-8"), module, path.name == "__init__.py"):
            problems.append(f"{path.relative_to(ROOT)}:{line} imports {imported}")
    assert not problems, "the pure core must not import ROS:\n" + "\n".join(problems)


_IMPORT_ALL = r"""
import importlib, json, pkgutil, sys
failed = {}
imported = []
for floor in sys.argv[1:]:
    try:
        pkg = importlib.import_module(floor)
    except ModuleNotFoundError as e:
        if e.name == floor:  # the floor does not exist (yet): nothing to import
            continue
        raise
    names = [floor] + [m.name for m in pkgutil.walk_packages(getattr(pkg, "__path__", []), floor + ".")]
    for name in names:
        try:
            importlib.import_module(name)
            imported.append(name)
        except Exception as e:
            failed[name] = f"{type(e).__name__}: {e}"
print(json.dumps({"imported": imported, "failed": failed, "modules": sorted(sys.modules)}))
"""


def test_importing_pure_floors_loads_no_ros():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    floors = [f"{PACKAGE}.{floor}" for floor in PURE + PURE_MODULES]
    out = subprocess.run(
        [sys.executable, "-c", _IMPORT_ALL, *floors],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=True,
    ).stdout
    report = json.loads(out.strip().splitlines()[-1])
    assert f"{PACKAGE}.core.params" in report["imported"]
    assert f"{PACKAGE}.interfaces" in report["imported"]
    assert not report["failed"], f"modules that fail to import: {report['failed']}"
    loaded = sorted(m for m in report["modules"] if _forbidden(m))
    assert not loaded, f"importing {', '.join(floors)} loaded ROS modules: {loaded}"
