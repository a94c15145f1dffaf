"""The field day's recordings on the heavy, slow stand-in robot (config/standin/heavy_slow.yaml):
the README's excitation (reference mode, config/excite.yaml as it is, the shipped gains)
completes without a limit stop, in the core and through the real nodes on sim time as
crawler_demo --field-loop records it; and the same excitation recorded on a quiet machine and
beside two busy loops identifies to the same plant within 10 %."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import yaml

from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE, load_gains_file
from crawler_sm_adrc.core.params import ros_parameters
from crawler_sm_adrc.core.resources import config_path, resolve
from crawler_sm_adrc.core.sensors import SensorModel
from crawler_sm_adrc.core.smadrc import ControllerConfig, VelocityController
from crawler_sm_adrc.core.terrain import Terrain, load_terrain_params
from crawler_sm_adrc.identify.excitation import ChannelWatch, Excitation, ExcitationParams, limit_reason
from crawler_sm_adrc.identify.fit import per_mass
from crawler_sm_adrc.standin import load_standin_params, make_robot
from crawler_sm_adrc.tools import field_loop
from crawler_sm_adrc.tools import identify as identify_tool

HEAVY = "config/standin/heavy_slow.yaml"

DT = 0.01


def _excite_yaml() -> ExcitationParams:
    node = ros_parameters(yaml.safe_load(config_path("excite.yaml").read_text()), "excite_node")
    return ExcitationParams(**{k: v for k, v in node.items() if k in ExcitationParams.__dataclass_fields__})


@pytest.mark.parametrize("gains", [DEFAULT_GAINS_FILE, "config/gains/u_spsma_sim.yaml"])
def test_the_readme_excitation_completes_in_the_core_with_the_shipped_gains(gains):
    """excite_node's tick in the core: the sequence, each channel's watch, the limits on the
    measured speeds; the controller with the shipped gains (controller_node's default, and the
    field loop's trial gains) on the heavy, slow stand-in, grass."""
    x = _excite_yaml()
    assert x.mode == "reference"
    seq = Excitation(x)
    watches = (ChannelWatch(seq, 0), ChannelWatch(seq, 1))
    robot = make_robot(load_standin_params(HEAVY), Terrain(load_terrain_params("grass"), 1), DT)
    robot.reset(0.0, 0.0, 0.0)
    sensors = SensorModel(seed=1)
    controller = VelocityController(*load_gains_file(resolve(gains)), ControllerConfig())
    events, peak = [], 0.0
    for k in range(int(seq.duration / DT) + 1):
        t = k * DT
        m = sensors.measure(t, robot)
        reason = limit_reason(x, t, m.v, m.omega, robot.x, robot.y)
        a, b, phase = seq.at(t)
        if reason is None and phase == "done":
            break
        assert reason is None, (reason, phase, events)
        for watch, asked, measured in zip(watches, (a, b), (m.v, m.omega)):
            event = watch.check(asked, measured, phase)
            if event:
                events.append(event)
        a, b, _ = seq.at(t)
        robot.step(*controller.step(m.v, m.omega, a, b))
        peak = max(peak, abs(m.omega))
    assert phase == "done", (t, phase)
    # both channels' probes were judged, and turning was driven (identify needs 0.2 rad/s)
    assert sum(e.startswith(("v loop", "omega loop")) for e in events) == 2, events
    assert 0.2 < peak <= x.max_turn_rate


@pytest.mark.ros
@pytest.mark.slow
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


# the open-loop sequence, shortened to 42 s (test_standin_loop.py's)
SHORT = dict(mode="voltage", step_time=1.5, chirp_time=8.0, prbs_time=14.0)
# what the fit determines on this robot (the turning parameters are looser: docs/identify.md)
COMPARED = ("drive_left_per_mass", "drive_right_per_mass", "damping_left_per_mass", "damping_right_per_mass")


def _identified(tmp_path, name):
    bag = tmp_path / name
    s = field_loop.sil_record(bag, "excite", plant=HEAVY, excite_overrides=SHORT)
    assert s["finished"], s
    result, _, _ = identify_tool.run([str(bag)], tmp_path / f"{name}.yaml")
    return result.params


@pytest.mark.ros
@pytest.mark.slow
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
