"""The field loop through the real nodes (crawler_demo --field-loop --quick): it runs end to end.

The loop's own recordings and identification (the recovered plant within its tolerances), then
a tiny swarm and two held-out seeds: every artefact is written and loads; the retune's numbers
of the full run are in docs/identify.md.
"""

from __future__ import annotations

import dataclasses
import json
import os

import pytest

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.tools import field_loop
from crawler_sm_adrc.trials.bagread import read_bag


def test_quick_field_loop_writes_every_artefact(tmp_path):
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    assert field_loop.main(["--quick", "--out", str(tmp_path), "--workers", "1"]) == 0
    for bag in ("excite", "u_trial"):
        b = read_bag(tmp_path / bag)
        assert sum(b.count(t) for t in b.find("track_cmd")) > 1000
        assert b.find("ground_truth") and b.find("joint_states")
    p = load_plant_params(tmp_path / "identified.yaml")
    assert p.drive_left < p.drive_right                # the weak left track is seen
    load_gains_file(tmp_path / "u_retuned.yaml")
    # judged as deployed (--deploy-latency 1): tuned on the identified delay + 1 period
    assert load_plant_params(tmp_path / "identified_deployed.yaml").delay_steps == p.delay_steps + 1
    assert "--plant " + str(tmp_path / "identified_deployed.yaml") in (tmp_path / "u_retuned.yaml").read_text()
    # --quick retunes once (swarm seed 1), and that run is the one kept
    assert (tmp_path / "u_retuned.yaml").read_text() == (tmp_path / "u_retuned_seed1.yaml").read_text()
    data = json.loads((tmp_path / "field_loop.json").read_text())
    rec = {r["quantity"]: r for r in data["recovered"]}
    # the recovered plant within its stated tolerance (field_loop.TOLERANCE): drive and damping
    # per track 10 %, lag and delay one control period, total skid 0.03, gauge 10 %, J per mass
    # 20 %. Not the resistances f and mu: the per-segment ground values take up part of them
    # (docs/identify.md, Measured), they are reported, not asserted.
    assert field_loop.TOLERANCE["drive_left_per_mass"] == 0.10 and field_loop.TOLERANCE["tau"] == ("abs", 0.01)
    for q in ("drive_left_per_mass", "drive_right_per_mass", "damping_left_per_mass", "damping_right_per_mass",
              "tau", "delay_steps", "skid_total", "b", "J_per_mass"):
        assert rec[q]["ok"], rec[q]
    assert set(data["stats"]) == {"default v_spsma_sim", "shipped u_spsma_sim", "pre-tuning u_sma", "retuned",
                                  "recommended"}
    # the U trial replayed on the identified plant, its five statistics judged over the same
    # window (first pose to the robot's own goal report): the identified plant reproduces it
    v = data["validation"]
    assert set(v["within"]) == {"conv_mean_lateral", "conv_max_lateral", "command_rms", "saturation", "command_tv"}
    assert all(v["within"].values()), v
    md = (tmp_path / "field_loop.md").read_text()
    assert "**Consistent**" in md and "**Not consistent**" not in md
    assert "Validation: the recorded trial replayed" in (tmp_path / "identify_report" / "identify.md").read_text()
    # the gate: the recommendation is the retune only where it beat the shipped gains on the
    # identified plant widened (7 plants in --quick), else the shipped gains, said in one line
    gate = data["gate"]
    assert len(gate["cases"]["retuned"]) == 7
    recommended = load_gains_file(tmp_path / "u_recommended.yaml")
    summary = (tmp_path / "field_loop.md").read_text()
    if gate["recommend"]:
        assert recommended == load_gains_file(tmp_path / "u_retuned.yaml")
        assert gate["line"].startswith("the retune beats config/gains/u_spsma_sim.yaml")
    else:
        assert recommended == load_gains_file(field_loop.SHIPPED)
        assert gate["line"].startswith("KEEPING config/gains/u_spsma_sim.yaml: the retune does not beat it")
    assert summary.splitlines()[2] == gate["line"]
    assert data["on_robot"]["cases"] == 2
    assert data["kept_seed"] == 1 and list(data["retune_fitness"]) == ["1"]
    assert all(s["runs"] == 2 and s["converged"] <= 2 for s in data["stats"].values())
    start = (tmp_path / "u_retuned.yaml").read_text().split("start and untuned fields: ")[1].splitlines()[0]
    assert start.endswith("v_spsma_sim.yaml")          # retuned from the controller's default gains
    assert "J = ITAE(lateral error)" in (tmp_path / "u_retuned.yaml").read_text()   # tuned for cross-track
    assert "Field loop" in (tmp_path / "field_loop.md").read_text()
    assert "1 period(s) of real-time command latency" in (tmp_path / "field_loop.md").read_text()


def test_the_kept_retune_is_read_from_its_history(tmp_path):
    history = tmp_path / "u.csv"
    history.write_text("iteration,best_fitness,swarm_median_fitness,penalised_particles,elapsed_s\n"
                       "1,2.5,4.0,0,1.0\n2,2.25,3.0,0,2.0\n")
    assert field_loop.best_fitness(history) == 2.25
    history.write_text("iteration,best_fitness,swarm_median_fitness,penalised_particles,elapsed_s\n")
    with pytest.raises(ValueError, match="no iteration"):
        field_loop.best_fitness(history)


def test_retune_grounds_that_are_held_out_are_refused(capsys):
    with pytest.raises(SystemExit):
        field_loop.main(["--terrain-seeds", "1", "101", "--out", "unused"])
    assert "--terrain-seeds [101] are also --held-out seeds" in capsys.readouterr().err


def test_trial_stats_means_and_worst_over_runs():
    rows = [dict(mean_lateral=0.01, max_lateral=0.2, conv_mean_lateral=0.004, conv_max_lateral=0.05, done=True),
            dict(mean_lateral=0.03, max_lateral=0.1, conv_mean_lateral=float("nan"),
                 conv_max_lateral=float("nan"), done=False)]
    s = field_loop.trial_stats(rows)
    assert s["mean_lateral"] == 0.02 and s["max_lateral"] == 0.2
    assert s["conv_mean_lateral"] == 0.004 and s["conv_max_lateral"] == 0.05     # a run never within 5 cm: out
    assert (s["converged"], s["finished"], s["runs"]) == (1, 1, 2)


def test_reused_recordings_are_read_from_out_and_missing_ones_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="--reuse-recordings: .*excite.*u_trial.* not found"):
        field_loop.reused_recordings(tmp_path)
    for bag in ("excite", "u_trial"):
        (tmp_path / bag).mkdir()
    assert field_loop.reused_recordings(tmp_path).summary == {}
    summary = {"excite": {"sim_time": 75.0, "wall_time": 40.0, "received": 9, "stop_reason": ""}}
    (tmp_path / "recordings.json").write_text(json.dumps(summary))
    rec = field_loop.reused_recordings(tmp_path)
    assert rec.bags == [str(tmp_path / "excite"), str(tmp_path / "u_trial")]
    assert rec.summary == summary and rec.seconds == {}


def test_the_retune_is_widened_by_default_and_can_be_narrowed():
    """The widened plant set is what transferred to the stand-in robot (docs/identify.md)."""
    assert field_loop._parser().parse_args([]).plant_widen is True
    assert field_loop._parser().parse_args(["--no-plant-widen"]).plant_widen is False


def test_the_deployed_plant_has_the_real_time_latency_as_delay(tmp_path):
    """Lock-step recordings show no loop latency; the deployed plant adds it to the identified
    delay and keeps the uncertainty crawler_tune --plant-samples reads."""
    from crawler_sm_adrc.core.resources import config_path
    from crawler_sm_adrc.identify.preset import read_uncertainty

    preset = tmp_path / "identified.yaml"
    base = config_path("plant", "field_robot_slow.yaml").read_text()
    preset.write_text("# uncertainty, read by crawler_tune --plant-samples:\n#   rel_std tau 0.01\n" + base)
    assert field_loop.deployed_preset(preset, 0) == preset
    deployed = field_loop.deployed_preset(preset, 2)
    assert deployed.name == "identified_deployed.yaml"
    a, b = load_plant_params(preset), load_plant_params(deployed)
    assert b.delay_steps == a.delay_steps + 2
    assert dataclasses.replace(b, delay_steps=a.delay_steps) == a
    assert read_uncertainty(deployed) == read_uncertainty(preset) == {"tau": 0.01}
    assert field_loop._parser().parse_args([]).deploy_latency == 1
    for bad in ("-1", "1.5", "11"):
        with pytest.raises(SystemExit):
            field_loop._parser().parse_args(["--deploy-latency", bad])
