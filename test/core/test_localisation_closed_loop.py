"""Closed loop on real localisation (sensors preset 'rtk': 10 Hz fixes, 2 cm / 0.02 rad, 50 ms
late, 50 Hz odometry, pose held between fixes; 'fix20_1cm': 20 Hz fixes, 1 cm / 0.01 rad, held)
against the default preset and against guidance on odom's pose as it comes with lambda1 as set
(the package before localisation)."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.localisation import LocalisationParams
from crawler_sm_adrc.core.resources import config_path

GAINS = load_gains_file(config_path("gains", "v_spsma_sim.yaml"))   # config/params.yaml's
SEEDS = (101, 102, 103, 104)   # held-out grounds (the tuner uses 1, 2)
RAW = dict(localisation={"mode": "direct"}, guidance={"approach_noise": 0.0, "k_s": 0.6})
NODE = dict(localisation=LocalisationParams())   # guidance_node's defaults (fix_noise 2 cm)


def trial(path, sensors, seed, **over):
    res = simulate.run(simulate.make_scenario(path, sensors=sensors, **over), *GAINS,
                       terrain_seed=seed, sensor_seed=seed)
    s, c = res.series, res.metrics["converged"]
    tv = 0.5 * (np.abs(np.diff(s["u_left"])).sum() + np.abs(np.diff(s["u_right"])).sum()) / res.t[-1]
    return dict(done=bool(res.done), mean=c["mean_lateral"], max=c["max_lateral"], tv=tv)


@pytest.fixture(scope="module", params=["u", "v"])
def runs(request):
    p = request.param
    return {name: [trial(p, sensors, s, **over) for s in SEEDS] for name, sensors, over in
            (("default", "default", {}), ("rtk", "rtk", {}), ("rtk raw", "rtk", RAW),
             ("1cm node", "fix20_1cm", NODE), ("1cm told", "fix20_1cm", {}),
             ("1cm raw", "fix20_1cm", RAW))}


def mean(rows, key):
    return float(np.mean([r[key] for r in rows]))


def test_on_rtk_localisation_tracking_is_close_to_the_default_sensors(runs):
    rtk, default = runs["rtk"], runs["default"]
    assert all(r["done"] for r in rtk)
    assert mean(rtk, "mean") <= 1.3 * mean(default, "mean")
    assert max(r["max"] for r in rtk) <= max(r["max"] for r in default) + 0.01


def test_the_filter_and_the_noise_aware_gain_beat_odom_as_it_comes(runs):
    rtk, raw = runs["rtk"], runs["rtk raw"]
    assert mean(rtk, "mean") < 0.7 * mean(raw, "mean")
    assert mean(rtk, "tv") < 0.3 * mean(raw, "tv")      # track commands: far less chatter


def test_on_its_defaults_the_filter_is_no_worse_than_odoms_pose_on_precise_fixes(runs):
    """20 Hz fixes at 1 cm, the filter starting from fix_noise 2 cm: R from the fixes lets it
    trust them as much as they deserve, on average and on every ground."""
    node, raw = runs["1cm node"], runs["1cm raw"]
    assert mean(node, "mean") <= mean(raw, "mean")
    assert all(n["mean"] <= 1.05 * r["mean"] for n, r in zip(node, raw))


def test_R_from_the_fixes_tracks_as_well_as_R_told_the_truth(runs):
    """On average over the grounds (one run's ratio scatters by several per cent either way;
    R fixed at 2 cm is 6 % off on the V)."""
    node, told = runs["1cm node"], runs["1cm told"]
    assert abs(mean(node, "mean") / mean(told, "mean") - 1.0) <= 0.05
