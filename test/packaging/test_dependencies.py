"""Every third-party module the package imports is declared: in setup.py (install_requires, or
an extra for the optional tools) and in package.xml (its rosdep key, a pip key where rosdistro
has no apt one), so a colcon install via rosdep runs the tools (no "No module named 'rosbags'")."""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from crawler_sm_adrc import cli

REPO = Path(__file__).resolve().parents[2]
#: imported module -> (pip distribution, rosdep key); ROS packages are their own rosdep key.
PYTHON_DEPENDENCIES = {
    "numpy": ("numpy", "python3-numpy"),
    "yaml": ("pyyaml", "python3-yaml"),
    "can": ("python-can", "python3-can"),
    "cantools": ("cantools", "python3-cantools-pip"),
    "matplotlib": ("matplotlib", "python3-matplotlib"),
    "tqdm": ("tqdm", "python3-tqdm"),
    "rosbags": ("rosbags", "python3-rosbags-pip"),
    "ruamel": ("ruamel.yaml", "python3-ruamel.yaml"),
    "scipy": ("scipy", "python3-scipy"),
    # rosdistro has no key for mcap alone; mcap-ros2-support's pip install brings it
    "mcap": ("mcap", "mcap-ros2-support"),
    # --cluster only (tuning/cluster.py): Debian's and Ubuntu's package of Dask's distributed
    "distributed": ("distributed", "python3-distributed"),
    "numba": ("numba", "python3-numba"),      # the `fast` extra: the tuner's compiled controller
    # crawler_tune --algorithm cmaes only (the `cmaes` extra): rosdistro has no key, pip only
    "cmaes": ("cmaes", None),
}


def imported_modules() -> set[str]:
    """Top-level names of every import in crawler_sm_adrc/, at module level or in a function."""
    found = set()
    for f in (REPO / "crawler_sm_adrc").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"crawler_sm_adrc"}


def exec_depends() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend")}


def setup_requirements() -> set[str]:
    text = (REPO / "setup.py").read_text()
    install = re.search(r"install_requires=\[(.*?)\]", text, re.S).group(1)
    extras = "".join(re.search(rf'"{name}": \[(.*?)\]', text, re.S).group(1) for name in ("tools", "cluster", "fast", "cmaes"))
    return {re.split(r"[<>=!~ ]", r)[0] for r in re.findall(r'"([^"]+)"', install + extras)}


def test_every_imported_module_is_declared_in_setup_py_and_package_xml():
    keys, reqs = exec_depends(), setup_requirements()
    for module in sorted(imported_modules()):
        if module in PYTHON_DEPENDENCIES:
            pip, key = PYTHON_DEPENDENCIES[module]
            assert pip in reqs, f"'{module}' is imported: add '{pip}' to setup.py (install_requires or extras)"
            assert key is None or key in keys, \
                f"'{module}' is imported: add <exec_depend>{key}</exec_depend> to package.xml"
        else:   # a ROS package (rclpy, the message packages): its own rosdep key
            assert module in keys, (f"'{module}' is imported but not an exec_depend in package.xml "
                                    f"(a Python package? map it in PYTHON_DEPENDENCIES)")


def test_missing_package_messages_name_the_declared_keys():
    for module, (pip, key) in PYTHON_DEPENDENCIES.items():
        if module in cli.OPTIONAL:
            assert cli.OPTIONAL[module] == (pip, key), module
