"""ament_python package crawler_sm_adrc: colcon (robot) and pip (venv, CI) both build from here."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "crawler_sm_adrc"
SHARE = os.path.join("share", PACKAGE)
HERE = os.path.dirname(os.path.abspath(__file__))


def _tree(top):
    """(share/<pkg>/<dir>, [files]) for every directory under ``top``, found when setup.py runs.

    Globbing at build time installs config files that others add later without editing this list,
    and keeps config/gains/..., config/plant/... in their subdirectories.
    """
    entries = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(HERE, top)):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__" and not d.startswith("."))
        files = sorted(
            os.path.relpath(os.path.join(dirpath, f), HERE)
            for f in filenames
            if not f.startswith(".") and not f.endswith((".pyc", "~"))
        )
        if files:
            entries.append((os.path.join(SHARE, os.path.relpath(dirpath, HERE)), files))
    return entries


def _relglob(pattern):
    return sorted(os.path.relpath(p, HERE) for p in glob(os.path.join(HERE, pattern)))


console_scripts = [
    "guidance_node=crawler_sm_adrc.nodes.guidance_node:main",
    "controller_node=crawler_sm_adrc.nodes.controller_node:main",
    "sim_node=crawler_sm_adrc.nodes.sim_node:main",
    "can_bridge_node=crawler_sm_adrc.nodes.can_bridge_node:main",
    "m8_sim_board=crawler_sm_adrc.canbus.sim_board:main",
    "crawler_bringup=crawler_sm_adrc.tools.bringup:main",
    "crawler_demo=crawler_sm_adrc.tools.demo:main",
    "crawler_tune=crawler_sm_adrc.tools.tune:main",
    "crawler_compare=crawler_sm_adrc.tools.compare:main",
    "crawler_record=crawler_sm_adrc.tools.record:main",
    "crawler_report=crawler_sm_adrc.tools.report:main",
    "crawler_identify=crawler_sm_adrc.tools.identify:main",
    "crawler_excite=crawler_sm_adrc.nodes.excite_node:main",
]

# Optional extras. None of them is needed by the nodes; ROS itself (rclpy, messages) is never a
# pip requirement: on the robot it comes from apt, in the venv from requirements-dev.txt.
extras_require = {
    # the tuner's swarm controller compiled (core/compiled.py); without it the same equations run
    # on numpy (the robot's nodes never use it)
    "fast": ["numba>=0.61"],
    # offline tools: plots, progress bars, bag reading and writing, plant identification (scipy)
    "tools": ["matplotlib", "tqdm", "rosbags", "ruamel.yaml", "mcap", "mcap-ros2-support", "scipy"],
    # crawler_tune / crawler_compare --cluster: Dask's scheduler, workers and client (docs/cluster.md);
    # install it on the machine that tunes and on every worker
    "cluster": ["distributed"],
    # crawler_tune --algorithm cmaes: CMA-ES (docs/tuning.md's budget study chose it over pycma)
    "cmaes": ["cmaes>=0.12"],
    # the test suite on a machine whose ROS comes from apt (requirements-dev.txt adds the wheels)
    "test": ["pytest", "pytest-timeout", "hypothesis", "pyswarms", "python-can-remote",
             "colcon-core", "colcon-ros", "distributed", "cmaes"],
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (SHARE, ["package.xml"]),
        *_tree("config"),
        (os.path.join(SHARE, "launch"), _relglob("launch/*.py")),
    ],
    python_requires=">=3.10",
    install_requires=["numpy", "pyyaml", "python-can", "cantools"],
    extras_require=extras_require,
    zip_safe=False,
    maintainer="crawler_sm_adrc maintainers",
    maintainer_email="maintainers@crawler-sm-adrc.invalid",
    description="SPSO-tuned SM-ADRC trajectory tracking for a tracked field robot (ROS 2 Jazzy)",
    license="MIT",
    entry_points={"console_scripts": console_scripts},
)
