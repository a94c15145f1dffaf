"""The field day's recordings on the heavy, slow stand-in robot (config/standin/heavy_slow.yaml),
through the real nodes on sim time as crawler_demo --field-loop records them: the README's
excitation (reference mode, config/excite.yaml's limits, the shipped gains) completes without
a limit stop, and the same excitation recorded on a quiet machine and beside two busy loops
identifies to the same plant within 10 %."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from crawler_sm_adrc.identify.fit import per_mass
from crawler_sm_adrc.tools import field_loop
from crawler_sm_adrc.tools import identify as identify_tool

HEAVY = "config/standin/heavy_slow.yaml"

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_the_readme_excitation_completes_on_the_heavy_slow_stand_in(tmp_path):
    """Its loop rings on the first omega step (test_standin_loop.py): the probe sees it, the
    channel goes on at a smaller amplitude, and the run reaches the sequence's end."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    s = field_loop.sil_record(tmp_path / "excite", "excite", plant=HEAVY, excite_overrides={"mode": "reference"})
    assert s["finished"] and s["stop_reason"].startswith("sequence complete"), s
    assert any(e.startswith("omega loop") for e in s["watch_events"]), s["watch_events"]


@pytest.fixture
def two_busy_loops():
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()


# what the fit determines on this robot (the turning parameters are looser: docs/identify.md)
COMPARED = ("drive_left_per_mass", "drive_right_per_mass", "damping_left_per_mass", "damping_right_per_mass")


def _identified(tmp_path, name):
    bag = tmp_path / name
    s = field_loop.sil_record(bag, "excite", plant=HEAVY, excite_overrides={"mode": "voltage"})
    assert s["finished"], s
    result, _, _ = identify_tool.run([str(bag)], tmp_path / f"{name}.yaml")
    return result.params


def test_quiet_and_loaded_recordings_identify_within_ten_percent(tmp_path, request):
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    quiet = _identified(tmp_path, "quiet")
    request.getfixturevalue("two_busy_loops")
    loaded = _identified(tmp_path, "loaded")
    a, b = per_mass(quiet, 0.0), per_mass(loaded, 0.0)
    for k in COMPARED:
        assert abs(b[k] / a[k] - 1.0) <= 0.10, (k, a[k], b[k])
    assert abs(loaded.tau - quiet.tau) <= 0.1 * quiet.tau + 0.01
    assert abs(loaded.delay_steps - quiet.delay_steps) <= 1
