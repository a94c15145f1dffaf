"""`colcon build` of the package (as on the robot) gives the ament layout `ros2 run` relies on.

colcon-core and colcon-ros come from PyPI (requirements-dev.txt); an ament_python build needs
nothing of ROS itself, only setuptools. The package is copied into a temporary workspace (the
checkout stays untouched) with a config file in a new nested directory and a new launch file
added (packaging_support.copy_package).
Both install kinds are built: a plain install and `--symlink-install` (`setup.py develop`).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from packaging_support import (
    CONSOLE_SCRIPTS, PACKAGE, PROBE_CONFIG, PROBE_LAUNCH, ROOT, clean_env, copy_package, data_files,
)


def _colcon():
    exe = Path(sys.executable).with_name("colcon")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "colcon"]


@pytest.fixture(scope="module", params=[False, True], ids=["install", "symlink-install"])
def workspace(request, tmp_path_factory):
    ws = tmp_path_factory.mktemp("colcon_ws_symlink" if request.param else "colcon_ws")
    src = copy_package(ws / "src" / PACKAGE)

    cmd = _colcon() + [
        "build", "--base-paths", str(ws / "src"),
        "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
        "--executor", "sequential", "--event-handlers", "console_direct-",
    ]
    if request.param:
        cmd.append("--symlink-install")
    # COLCON_HOME in the workspace: no user defaults.yaml is read. Nothing is fetched: colcon-mixin,
    # the one extension that downloads, is not installed.
    env = clean_env(COLCON_HOME=str(ws / "colcon_home"), COLCON_LOG_PATH=str(ws / "log"))
    done = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout}\n{done.stderr}"
    return {"ws": ws, "src": src, "prefix": ws / "install" / PACKAGE, "symlink": request.param}


def _sourced_env(ws: Path):
    """The environment after `. install/setup.sh`, as a user on the robot would have it."""
    out = subprocess.run(
        ["sh", "-c", f". '{ws / 'install' / 'setup.sh'}' && {sys.executable} -c "
         "'import json, os; print(json.dumps(dict(os.environ)))'"],
        env=clean_env(), capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_ament_index_marker_and_manifest(workspace):
    share = workspace["prefix"] / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    manifest = share / PACKAGE / "package.xml"
    assert manifest.read_text() == (ROOT / "package.xml").read_text()


def test_config_and_launch_files_installed_with_their_subdirectories(workspace):
    src, share = workspace["src"], workspace["prefix"] / "share" / PACKAGE
    expected = data_files(src, "config") + data_files(src, "launch", "*.py")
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
