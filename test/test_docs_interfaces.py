"""docs/interfaces.md and docs/install.md name every executable setup.py installs, and the
interface reference every parameter of every node."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = re.findall(r'"([a-z0-9_]+)=crawler_sm_adrc\.[a-z_.]+:main"', (ROOT / "setup.py").read_text())


def test_setup_py_has_console_scripts():
    assert "crawler_identify" in SCRIPTS and "crawler_excite" in SCRIPTS and len(SCRIPTS) >= 13


@pytest.mark.parametrize("doc", ["interfaces.md", "install.md"])
def test_every_executable_is_named(doc):
    text = (ROOT / "docs" / doc).read_text()
    missing = [s for s in SCRIPTS if f"`{s}`" not in text]
    assert not missing, f"docs/{doc} does not name {missing}"


def _groups():
    from crawler_sm_adrc.core.degradation import DegradationParams
    from crawler_sm_adrc.core.guidance import GuidanceParams
    from crawler_sm_adrc.identify.excitation import ExcitationParams
    from crawler_sm_adrc.nodes.controller_node import ControllerNodeParams
    from crawler_sm_adrc.nodes.excite_node import ExciteNodeParams
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNodeParams
    from crawler_sm_adrc.nodes.sim_node import SimNodeParams

    return {"guidance_node": (GuidanceNodeParams, GuidanceParams, DegradationParams),
            "controller_node": (ControllerNodeParams,), "sim_node": (SimNodeParams,),
            "excite_node": (ExciteNodeParams, ExcitationParams)}


@pytest.mark.parametrize("node", ["guidance_node", "controller_node", "sim_node", "excite_node"])
def test_every_node_parameter_is_in_the_table(node):
    pytest.importorskip("rclpy")
    text = (ROOT / "docs" / "interfaces.md").read_text()
    row = next((line for line in text.splitlines() if line.startswith(f"| {node} ")), None)
    assert row is not None, f"docs/interfaces.md has no parameter row for {node}"
    names = [f.name for cls in _groups()[node] for f in dataclasses.fields(cls)]
    missing = [n for n in names if not re.search(rf"`(\.|[a-z_]+\.)?{n}`", row)]
    assert not missing, f"{node}'s row in docs/interfaces.md lacks {missing}"
