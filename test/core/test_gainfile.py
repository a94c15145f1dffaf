"""core/gainfile.py: gain files (the paper's, and dump/load), no rclpy."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core import gainfile as G
from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.core.smadrc import ChannelGains

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["u_sma", "u_psma", "u_spsma", "v_sma", "v_psma", "v_spsma"])
def test_the_paper_gain_files_load_complete(name):
    linear, angular = G.load_gains_file(ROOT / "config" / "gains" / f"{name}.yaml")
    assert isinstance(linear, ChannelGains) and isinstance(angular, ChannelGains)
    text = (ROOT / "config" / "gains" / f"{name}.yaml").read_text()
    assert "PAPER" in text and "THE AUTHORS' robot" in text


@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 500.0), st.floats(1.0, 50.0), st.floats(0.05, 0.95))
def test_dump_then_load_round_trips(k1, b0, gamma):
    lin, ang = ChannelGains(k1=k1, b0=b0), ChannelGains(gamma=gamma)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        path = G.write_gains_file(Path(d) / "g.yaml", lin, ang, header="tuned\nby a test")
        assert G.load_gains_file(path) == (lin, ang)
        assert path.read_text().startswith("# tuned\n# by a test\n/**/controller_node:")  # any namespace


def test_gain_parameters_refuse_strays_and_name_every_problem():
    flat = {f"{ch}.{n}": 1.0 for ch in ("linear", "angular") for n in ("k1", "k2")}
    with pytest.raises(param_specs.ParameterError) as e:
        G.gains_from_parameters({**flat, "use_sim_time": True, "linear.kk": 2.0}, where="f")
    msg = str(e.value)
    assert "only linear.* and angular.*" in msg and "use_sim_time" in msg
    assert "f: linear: unknown parameter 'kk'" in msg and "missing parameter 'beta3'" in msg
    lin, _ = G.gains_from_parameters(flat, require_all=False)
    assert lin == ChannelGains(k1=1.0, k2=1.0)


def test_a_dump_of_the_node_gives_its_gains_and_a_preset_loader_names_a_gains_file(tmp_path):
    """`ros2 param dump` of controller_node holds the gains among its other parameters; a
    gains file where a plant preset belongs is named as such, not as 15 missing fields."""
    import yaml
    from crawler_sm_adrc.core.gainfile import load_running_gains
    from crawler_sm_adrc.core.plant import load_plant_params
    from crawler_sm_adrc.core.resources import config_path
    gains = config_path("gains", "u_spsma.yaml")
    doc = yaml.safe_load(gains.read_text())
    section = dict(doc["/**/controller_node"]["ros__parameters"], rate_hz=100.0, gains_file="")
    dump = tmp_path / "dump.yaml"
    dump.write_text(yaml.dump({"/robot1/controller_node": {"ros__parameters": section}}))
    assert load_running_gains(dump, "/robot1/controller_node") == G.load_gains_file(gains)
    with pytest.raises(param_specs.ParameterError, match="only linear.* and angular.*"):
        G.load_gains_file(dump, "/robot1/controller_node")    # a gains file stays strict
    with pytest.raises(param_specs.ParameterError) as exc:
        load_plant_params(gains)
    assert "a ROS parameter file (sections ['/**/controller_node'], a gains file)" in str(exc.value)
    assert "missing parameter" not in str(exc.value)
