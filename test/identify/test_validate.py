"""The recorded trial replayed on an identified plant (crawler_identify --validate): a model
that is the robot reproduces it, one whose motors are wrong does not, and what the bag lacks is
said."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bagfixtures import TS, T, header, write_sim_bag
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.paths import u_waypoints
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.identify import validate
from crawler_sm_adrc.identify.fit import IdentifyError

GAINS = "config/gains/u_spsma_sim.yaml"


def controller_diagnostics(t: float, gains_file: str) -> bytes:
    d = "diagnostic_msgs/msg/"
    st = T[d + "DiagnosticStatus"](level=0, name="controller_node", message="running", hardware_id="",
                                   values=[T[d + "KeyValue"](key="gains_file", value=gains_file)])
    return TS.serialize_cdr(T[d + "DiagnosticArray"](header=header(t, ""), status=[st]), d + "DiagnosticArray")


def trial_bag(path, *, gains_named=True):
    """A U trial of field_robot_slow with the shipped gains (core simulator, terrain seed 7), as
    crawler_record would hold it: poses, commands, the path, and controller_node's diagnostics."""
    sc = simulate.make_scenario("u", plant="field_robot_slow")
    r = simulate.run(sc, *load_gains_file(config_path("gains", "u_spsma_sim.yaml")), terrain_seed=7, sensor_seed=7)
    w = write_sim_bag(path, r, u_waypoints(), close=False)
    if gains_named:
        topic = next(c for c in w.connections if c.topic == "/diagnostics")
        for t in np.arange(0.0, r.t[-1], 1.0):
            w.write(topic, int(round((100.0 + t) * 1e9)), controller_diagnostics(100.0 + t, GAINS))
    w.close()
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return trial_bag(tmp_path_factory.mktemp("trial") / "trial_u")


def test_the_robot_itself_reproduces_its_trial(bag):
    v = validate.validate(bag, "field_robot_slow")
    assert v.consistent, v.line()
    assert v.line().startswith("the identified plant reproduces the recorded trial: recorded vs predicted")
    assert f"gains: gains_file {GAINS} (the bag's /diagnostics)" in v.notes
    assert abs(v.start[0] - 0.2) < 0.01 and abs(v.start[1]) < 0.02     # the paper's start, 20 cm left
    lo, hi = v.spread["command_rms"]
    assert lo <= v.predicted["command_rms"] <= hi and v.recorded["saturation"] == 0.0


def test_a_plant_whose_back_emf_is_wrong_does_not(bag, tmp_path):
    text = config_path("plant", "field_robot_slow.yaml").read_text()
    truth = load_plant_params("field_robot_slow")
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(text.replace(f"kb: {truth.kb}", f"kb: {1.4 * truth.kb:.7g}"))
    assert load_plant_params(wrong) == dataclasses.replace(truth, kb=float(f"{1.4 * truth.kb:.7g}"))
    v = validate.validate(bag, wrong)
    assert not v.consistent and not v.within["command_rms"]
    assert "does NOT reproduce the recorded trial (command RMS" in v.line()
    report = tmp_path / "identify.md"
    report.write_text("# report\n")
    validate.append_to_report(report, v)
    assert "**Not consistent**" in report.read_text() and report.read_text().startswith("# report")


def test_a_bag_without_the_gains_is_refused_naming_what_to_record(tmp_path):
    bag = trial_bag(tmp_path / "trial", gains_named=False)
    with pytest.raises(IdentifyError, match="names no controller_node gains"):
        validate.validate(bag, "field_robot_slow")


def test_command_statistics():
    t = np.arange(5) * 0.01
    s = validate.command_stats(t, [1.0, -1.0, 1.0, -1.0, 48.0], [1.0, 1.0, 1.0, 1.0, 1.0], u_max=48.0)
    assert s["saturation"] == pytest.approx(0.2)
    # u_v, u_w = (1, 0), (0, 1), (1, 0), (0, 1), (24.5, -23.5): |du_v| 1+1+1+24.5, |du_w| 1+1+1+24.5
    assert s["command_tv"] == pytest.approx((27.5 + 27.5) / 0.04)


def test_the_cli_validates_the_preset_it_wrote_under_a_relative_out(bag, tmp_path, monkeypatch, capsys):
    """crawler_identify --out plant/r.yaml --validate TRIAL, from the user's directory: the
    replay runs on the preset just written there (presets otherwise resolve against the share)."""
    from crawler_sm_adrc.tools import identify as cli

    monkeypatch.chdir(tmp_path)
    assert cli.main([str(bag), "--out", "plant/r.yaml", "--validate", str(bag)]) == 0
    err = capsys.readouterr().err
    assert (tmp_path / "plant" / "r.yaml").is_file()
    assert "reproduce" in err and "recorded trial" in err, err
