"""`pip install` puts the same executables on PATH (<prefix>/bin), editable or not.

setup.cfg sends scripts to lib/crawler_sm_adrc for `ros2 run`; only pyproject.toml's build
backend keeps pip away from the legacy `setup.py develop` that would obey it for `pip install -e`
(checked: without pyproject.toml, pip 23.2 puts them in <prefix>/lib/crawler_sm_adrc). Offline:
--no-index and --no-build-isolation build with this environment's setuptools and wheel;
--ignore-installed keeps pip from uninstalling this environment's own copy (the Makefile's
editable install) while it installs into the scratch prefix.
"""

import importlib.metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from packaging_support import (
    CONSOLE_SCRIPTS, PACKAGE, PROBE_CONFIG, PROBE_LAUNCH, clean_env, copy_package, data_files,
)


def _installed_here():
    """Where this environment has the package installed (its checkout, for an editable install)."""
    return sorted(str(d.locate_file("")) for d in importlib.metadata.distributions(name=PACKAGE))


@pytest.fixture(scope="module", params=[False, True], ids=["wheel", "editable"])
def installed(request, tmp_path_factory):
    top = tmp_path_factory.mktemp("pip_editable" if request.param else "pip_wheel")
    src = copy_package(top / "src")
    prefix = top / "prefix"
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--no-build-isolation",
           "--ignore-installed", "--disable-pip-version-check", "--prefix", str(prefix)]
    cmd += ["-e", str(src)] if request.param else [str(src)]
    before = _installed_here()
    done = subprocess.run(cmd, cwd=top, env=clean_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"pip install failed:\n{done.stdout}\n{done.stderr}"
    assert _installed_here() == before, "pip changed this environment's own install of the package"
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    return {"src": src, "prefix": prefix, "site": site, "editable": request.param}


def test_console_scripts_in_bin_not_lib(installed):
    prefix = installed["prefix"]
    for name in CONSOLE_SCRIPTS:
        exe = prefix / "bin" / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{name} not an executable in {prefix / 'bin'}"
    assert not (prefix / "lib" / PACKAGE).exists(), "pip put scripts in lib/crawler_sm_adrc (setup.cfg)"


# An editable install reads config/ from its checkout instead (next test).
@pytest.mark.parametrize("installed", [False], ids=["wheel"], indirect=True)
def test_wheel_installs_data_files_under_share(installed):
    src, share = installed["src"], installed["prefix"] / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    expected = data_files(src, "config") + data_files(src, "launch", "*.py") + [Path("package.xml")]
    assert PROBE_CONFIG in expected and PROBE_LAUNCH in expected
    missing = [str(p) for p in expected if not (share / PACKAGE / p).is_file()]
    assert not missing, f"not installed under {share / PACKAGE}: {missing}"


_PROBE = r"""
import importlib.metadata as md, json, site, sys
# Forget this environment's own editable install of the package (the Makefile's): its finder
# module has the same name as the scratch install's and would map the package to that checkout.
own = [m for m in sys.modules if m.startswith("__editable___crawler_sm_adrc")]
sys.meta_path[:] = [f for f in sys.meta_path if getattr(f, "__module__", None) not in own]
for m in own:
    del sys.modules[m]
# The scratch install's site dir searched first, then its .pth processed as the venv's site does.
sys.path.insert(0, sys.argv[1])
site.addsitedir(sys.argv[1])
import crawler_sm_adrc
from crawler_sm_adrc.core import resources
eps = {e.name: e.value for e in md.distribution("crawler_sm_adrc").entry_points
       if e.group == "console_scripts"}
print(json.dumps({"eps": eps, "file": crawler_sm_adrc.__file__, "share": str(resources.share_dir())}))
"""


# With AMENT_PREFIX_PATH (a ROS-sourced shell, the Makefile) the ament index is asked first; an
# editable install must still use its checkout, and must work without the variable too. A wheel in
# a scratch --prefix (not sys.prefix) is found only through the ament index.
@pytest.mark.parametrize(
    "installed, ament_prefix",
    [(False, True), (True, True), (True, False)],
    ids=["wheel", "editable", "editable-no-ament-prefix"],
    indirect=["installed"],
)
def test_installed_entry_points_and_share_dir(installed, ament_prefix, tmp_path):
    env = clean_env(AMENT_PREFIX_PATH=str(installed["prefix"]))
    if not ament_prefix:
        del env["AMENT_PREFIX_PATH"]
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, str(installed["site"])], cwd=tmp_path, env=env,
        capture_output=True, text=True, timeout=60,
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["eps"] == CONSOLE_SCRIPTS
    if installed["editable"]:
        assert Path(found["file"]).is_relative_to(installed["src"])
        assert Path(found["share"]) == installed["src"]
    else:
        assert Path(found["file"]).is_relative_to(installed["site"])
        assert Path(found["share"]) == installed["prefix"] / "share" / PACKAGE
