"""crawler_sm_adrc.sil as a package: importing it loads no ROS; the ROS names load on first use."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_CODE = """
import sys
from crawler_sm_adrc import sil
assert "rclpy" not in sys.modules, "importing crawler_sm_adrc.sil loaded rclpy"
cfg = sil.load_config("v", seed=3)
assert cfg.sim["terrain_seed"] == cfg.sim["sensor_seed"] == 3 and cfg.path_file.name == "v_path.yaml"
from crawler_sm_adrc.sil.run import run_sil
assert sil.run_sil is run_sil and "rclpy" in sys.modules
try:
    sil.no_such_name
except AttributeError as exc:
    assert "no_such_name" in str(exc)
else:
    raise AssertionError("no AttributeError")
"""


def test_importing_the_sil_loads_no_ros_until_a_run_is_asked_for():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-c", _CODE], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
