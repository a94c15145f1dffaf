"""`colcon build` of the package (as on the robot) gives the ament layout `ros2 run` relies on.

colcon-core and colcon-ros come from PyPI (requirements-dev.txt); an ament_python build needs
nothing of ROS itself, only setuptools. The package is copied into a temporary workspace with a
config file in a new nested directory and a new launch file added, so the test also shows that
files others add later are installed without editing setup.py, and the checkout stays untouched.
Both install kinds are built: a plain install and `--symlink-install` (`setup.py develop`).
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "crawler_sm_adrc"

# The outside contract (shared/interfaces.md plus the tools): executable name -> entry point.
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
}

PROBE_CONFIG = Path("config/zz_packaging_probe/nested/probe.yaml")
PROBE_LAUNCH = Path("launch/zz_packaging_probe.launch.py")

_NOT_SOURCE = shutil.ignore_patterns(
    ".*", "__pycache__", "*.pyc", "*.egg-info", "build", "install", "log", "out"
)


def _data_files(top: Path, sub: str, pattern: str = "*"):
    """Relative paths of the installable files under ``top/sub`` (hidden files and caches skipped)."""
    return sorted(
        p.relative_to(top)
        for p in (top / sub).rglob(pattern)
        if p.is_file() and not any(part.startswith(".") or part == "__pycache__" for part in p.parts)
        and p.suffix != ".pyc"
    )


def _colcon():
    exe = Path(sys.executable).with_name("colcon")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "colcon"]


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("COLCON_") and k != "PYTHONPATH"}
    env.update(extra)
    return env


@pytest.fixture(scope="module", params=[False, True], ids=["install", "symlink-install"])
def workspace(request, tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws_symlink" if request.param else "colcon_ws")
    src = ws / "src" / PACKAGE
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCE, symlinks=True)
    (src / PROBE_CONFIG).parent.mkdir(parents=True, exist_ok=True)
    (src / PROBE_CONFIG).write_text("probe: 1\n")
    (src / PROBE_LAUNCH).parent.mkdir(parents=True, exist_ok=True)
    (src / PROBE_LAUNCH).write_text("def generate_launch_description():\n    return None\n")

    cmd = _colcon() + [
        "build", "--base-paths", str(ws / "src"),
        "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
        "--executor", "sequential", "--event-handlers", "console_direct-",
    ]
    if request.param:
        cmd.append("--symlink-install")
    # COLCON_HOME in the workspace: no user defaults or mixins are read (and none are fetched).
    env = _clean_env(COLCON_HOME=str(ws / "colcon_home"), COLCON_LOG_PATH=str(ws / "log"))
    done = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout}\n{done.stderr}"
    return {"ws": ws, "src": src, "prefix": ws / "install" / PACKAGE, "symlink": request.param}


def _sourced_env(ws: Path):
    """The environment after `. install/setup.sh`, as a user on the robot would have it."""
    out = subprocess.run(
        ["sh", "-c", f". '{ws / 'install' / 'setup.sh'}' && {sys.executable} -c "
         "'import json, os; print(json.dumps(dict(os.environ)))'"],
        env=_clean_env(), capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_ament_index_marker_and_manifest(workspace):
    share = workspace["prefix"] / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    manifest = share / PACKAGE / "package.xml"
    assert manifest.read_text() == (ROOT / "package.xml").read_text()


def test_config_and_launch_files_installed_with_their_subdirectories(workspace):
    src, share = workspace["src"], workspace["prefix"] / "share" / PACKAGE
    expected = _data_files(src, "config") + _data_files(src, "launch", "*.py")
    assert PROBE_CONFIG in expected and PROBE_LAUNCH in expected
    missing = [str(p) for p in expected if not (share / p).is_file()]
    assert not missing, f"not installed under {share}: {missing}"
    differ = [str(p) for p in expected if (share / p).read_bytes() != (src / p).read_bytes()]
    assert not differ, f"installed copies differ from the source: {differ}"


def test_console_scripts_in_lib_package_dir(workspace):
    lib = workspace["prefix"] / "lib" / PACKAGE
    for name in CONSOLE_SCRIPTS:
        exe = lib / name
        assert exe.is_file(), f"{name} not installed in {lib} (ros2 run looks there)"
        assert os.access(exe, os.X_OK), f"{exe} is not executable"
        assert exe.read_text().startswith("#!") and "python" in exe.read_text().splitlines()[0]
    assert not (workspace["prefix"] / "bin").exists(), "scripts also went to bin/: setup.cfg ignored"


_PROBE = r"""
import importlib.metadata as md, json
import crawler_sm_adrc
from crawler_sm_adrc.core import resources
eps = {e.name: e.value for e in md.distribution("crawler_sm_adrc").entry_points
       if e.group == "console_scripts"}
print(json.dumps({"eps": eps, "share": str(resources.share_dir()), "file": crawler_sm_adrc.__file__}))
"""


def test_sourced_install_resolves_entry_points_and_share_dir(workspace, tmp_path):
    env = _sourced_env(workspace["ws"])
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], cwd=tmp_path, env=env,
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert found["eps"] == CONSOLE_SCRIPTS
    if workspace["symlink"]:
        # develop mode runs the source itself, and resources.py prefers its checkout's config
        assert Path(found["file"]).resolve().is_relative_to(workspace["src"])
        assert Path(found["share"]).resolve() == workspace["src"]
    else:
        assert Path(found["file"]).is_relative_to(workspace["prefix"])
        assert Path(found["share"]) == workspace["prefix"] / "share" / PACKAGE
