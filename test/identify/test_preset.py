"""An identified plant written as a complete preset (identify/preset.py): every field, where each
value came from, and the uncertainty header the tuner reads back."""

import dataclasses

import pytest

from crawler_sm_adrc.core.plant import PlantParams, load_plant_params
from crawler_sm_adrc.identify.fit import FitResult
from crawler_sm_adrc.identify.preset import preset_text, read_uncertainty, write_preset

PARAMS = dataclasses.replace(PlantParams(), tau=0.0371234, drive_left=0.8123, skid=0.0125,
                             delay_steps=2, Be=3.5e-5)
REL_STD = {"tau": 0.0412345678, "drive_left": 0.0031}


def result(**changes) -> FitResult:
    fields = dict(
        params=PARAMS, estimated={"tau": PARAMS.tau, "drive_left": PARAMS.drive_left, "delay_steps": 2},
        rel_std=REL_STD, kept={"m": "mass is not separable from the drive"}, measured={"skid": PARAMS.skid},
        delay_costs={}, delay_full_fits=[], fit_train={"v": 5.0, "omega": 6.0},
        fit_held_out={"v": 7.31, "omega": 9.5}, fit_held_out_mean_ground={}, residual_std={},
        segments=[], sim={}, limits=[], notes=[], nfev=0, input_mode="voltage")
    fields.update(changes)
    return FitResult(**fields)


def test_the_preset_loads_as_the_identified_plant_every_field_tagged(tmp_path):
    f = write_preset(tmp_path / "new" / "dir" / "robot.yaml", result(), "default", ["a.mcap", "b.mcap"])
    assert f.parent.is_dir() and load_plant_params(f) == PARAMS
    body = {line.split(":")[0]: line for line in f.read_text().splitlines() if not line.startswith("#") and line}
    assert set(body) == {x.name for x in dataclasses.fields(PlantParams)}
    assert body["tau"].endswith("# estimated [s]") and "# measured" in body["skid"]
    assert "# base" in body["m"] and body["model"] == "model: motor    # base"
    assert body["Be"].startswith("Be: 3.5e-05 ")          # small values keep their digits


def test_the_header_says_where_the_plant_came_from_and_what_was_kept():
    text = preset_text(result(), "heavy", ["one.mcap"], command="crawler_identify one.mcap")
    header = text.split("\n\n")[0]
    assert "from 1 bag(s):\n#   one.mcap\n" in header and "base preset: heavy; driver mode of the bags: voltage" in header
    assert "held-out fit (NRMSE): v 7.3 %, omega 9.5 %" in header
    assert "#   tau = 0.0371234  ± 4.1%" in header and "#   delay_steps = 2\n" in header
    assert "# measured directly:\n#   skid = 0.0125" in header
    assert "#   m: mass is not separable from the drive" in header
    assert "# command: crawler_identify one.mcap" in header
    assert "# measured directly" not in preset_text(result(measured={}), "heavy", [])


def test_the_uncertainty_is_read_back_from_the_header_only(tmp_path):
    f = write_preset(tmp_path / "robot.yaml", result(), "default", [])
    assert read_uncertainty(f) == {"tau": pytest.approx(0.0412346, rel=1e-6), "drive_left": 0.0031}
    assert "delay_steps" not in read_uncertainty(f)      # an integer delay: no relative std
    f.write_text(f.read_text() + "#   rel_std m 0.5\n")   # after the body: not the header's
    assert "m" not in read_uncertainty(f)


def test_a_preset_without_a_header_has_no_uncertainty(tmp_path):
    f = tmp_path / "plain.yaml"
    f.write_text("m: 105.0\n# rel_std tau 0.2\n")
    assert read_uncertainty(f) == {}
