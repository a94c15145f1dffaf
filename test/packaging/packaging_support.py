"""Shared by the packaging tests (imported by name: pytest puts this directory on sys.path).

The executables' contract and a scratch copy of the package to build and install.
"""

import os
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "crawler_sm_adrc"

# The executables (docs/interfaces.md, Executables): executable name -> entry point.
CONSOLE_SCRIPTS = {
    "guidance_node": "crawler_sm_adrc.nodes.guidance_node:main",
    "controller_node": "crawler_sm_adrc.nodes.controller_node:main",
    "sim_node": "crawler_sm_adrc.nodes.sim_node:main",
    "can_bridge_node": "crawler_sm_adrc.nodes.can_bridge_node:main",
    "m8_sim_board": "crawler_sm_adrc.canbus.sim_board:main",
    "crawler_bringup": "crawler_sm_adrc.tools.bringup:main",
    "crawler_demo": "crawler_sm_adrc.tools.demo:main",
    "crawler_tune": "crawler_sm_adrc.tools.tune:main",
    "crawler_compare": "crawler_sm_adrc.tools.compare:main",
    "crawler_record": "crawler_sm_adrc.tools.record:main",
    "crawler_report": "crawler_sm_adrc.tools.report:main",
    "crawler_identify": "crawler_sm_adrc.tools.identify:main",
    "crawler_excite": "crawler_sm_adrc.nodes.excite_node:main",
}

# Added to every copy: a config file in a new nested directory and a new launch file, so a test
# also shows that files others add later are installed without editing setup.py.
PROBE_CONFIG = Path("config/zz_packaging_probe/nested/probe.yaml")
PROBE_LAUNCH = Path("launch/zz_packaging_probe.launch.py")

_NOT_SOURCE = shutil.ignore_patterns(
    ".*", "__pycache__", "*.pyc", "*.egg-info", "build", "install", "log", "out"
)


def data_files(top: Path, sub: str, pattern: str = "*"):
    """Relative paths of the installable files under ``top/sub`` (hidden files and caches skipped)."""
    return sorted(
        p.relative_to(top)
        for p in (top / sub).rglob(pattern)
        if p.is_file() and p.suffix != ".pyc"
        and not any(part.startswith(".") or part == "__pycache__" for part in p.relative_to(top).parts)
    )


def clean_env(**extra):
    """This environment without colcon settings or a PYTHONPATH pointing at the checkout."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("COLCON_") and k != "PYTHONPATH"}
    env.update(extra)
    return env


def copy_package(dest: Path) -> Path:
    """The checkout's sources (no .git, .venv, caches, build output) plus the probe files at ``dest``."""
    shutil.copytree(ROOT, dest, ignore=_NOT_SOURCE, symlinks=True)
    for probe, text in ((PROBE_CONFIG, "probe: 1\n"),
                        (PROBE_LAUNCH, "def generate_launch_description():\n    return None\n")):
        (dest / probe).parent.mkdir(parents=True, exist_ok=True)
        (dest / probe).write_text(text)
    return dest

