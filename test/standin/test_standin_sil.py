"""The stand-in robot in the SIL: sim_node runs it (its ``plant`` parameter names a stand-in
preset) under the package's real nodes over DDS, as the core simulator runs it."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import DEFAULT_GAINS_FILE, load_gains_file
from crawler_sm_adrc.core.resources import resolve
from crawler_sm_adrc.sil.run import run_sil

HEAVY = "config/standin/heavy_slow.yaml"
SEED = 2

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_u_run_through_the_nodes_on_the_heavy_slow_stand_in_tracks_as_the_core():
    """The shipped gains (controller_node's default file) follow the U path on the stand-in
    through sim_node, within 1.5 cm of the core's run of the same robot, seeds and gains (the
    nodes add a period of latency, docs/sil.md)."""
    r = run_sil("u", seed=SEED, timeout=None, stall_timeout=60.0,
                node_overrides={"sim_node": {"plant": HEAVY, "lockstep_timeout": 30.0}})
    assert r.done and not r.diverged and not r.timed_out
    assert r.lockstep_timeouts == 0
    conv = r.metrics["converged"]
    assert conv is not None and conv["mean_lateral"] < 0.02 and conv["max_lateral"] < 0.10
    sc = simulate.make_scenario("u", plant=HEAVY)
    c = simulate.run(sc, *load_gains_file(resolve(DEFAULT_GAINS_FILE)), terrain_seed=SEED,
                     sensor_seed=SEED)
    assert c.done
    for k in ("mean_lateral", "max_lateral"):
        assert abs(r.metrics["whole"][k] - c.metrics["whole"][k]) <= 0.015, k
    # the motor currents on joint_states are the stand-in's armature currents, within its limit
    effort = np.abs(np.asarray(r.topics["joint_states"]["i_left"]))
    assert 0.0 < effort.max() <= 39.0 + 1e-9
