"""sil/config.py reads config/params.yaml's sections as rcl gives them to the nodes."""

from pathlib import Path

from crawler_sm_adrc import sil
from crawler_sm_adrc.core.resources import resolve

ROOT = Path(__file__).resolve().parents[2]


def test_each_nodes_own_section_is_found_under_its_any_namespace_key():
    cfg = sil.load_config("u")
    assert cfg.sections["controller_node"]["cmd_timeout"] == 0.5
    assert cfg.sections["can_bridge_node"]["cmd_timeout"] == 0.2
    assert cfg.sections["guidance_node"]["rate_hz"] == 50.0 and cfg.rate_hz == 100.0
    assert "output_mode" not in cfg.sections["guidance_node"]        # '/**' is not a node's own
    # params.yaml names no gains_file: the node's own default, which the core reference runs too
    assert cfg.gains_file == resolve("config/gains/v_spsma_sim.yaml")


def test_a_file_with_gains_file_empty_runs_the_parameters_gains_in_nodes_and_core(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text((ROOT / "config" / "params.yaml").read_text().replace(
        "    sync_to_odom: true ", "    gains_file: ''\n    sync_to_odom: true ", 1))
    cfg = sil.load_config("u", params_file=f)
    assert cfg.gains_file is None and cfg.controller["gains_file"] == ""
