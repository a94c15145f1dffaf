"""tuning/comparison: one held-out trial and the gain sets over the held-out seeds (the table
helpers' tests are in test/tools/test_compare.py)."""

import numpy as np

from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.core.channel_params import ChannelGains
from crawler_sm_adrc.tuning import comparison

# one second of path u: long enough for a command history, far short of the goal
PRESETS = dict(plant="default", terrain="grass", sensors="default", sim={"t_max": 1.0})


def test_a_held_out_trial_is_the_simulated_run_with_its_angular_command_variation():
    trial = comparison.held_out_trial(("u", PRESETS, None, None, 3))
    res = simulate.run(simulate.make_scenario("u", **PRESETS), terrain_seed=3, sensor_seed=3)
    u_w = 0.5 * (res.series["u_right"] - res.series["u_left"])          # eq. 10
    assert trial["duration"] == float(res.t[-1])
    assert trial["tv_w"] == float(np.sum(np.abs(np.diff(u_w)))) / trial["duration"]
    assert trial["tv_w"] > 0.0
    assert (trial["done"], trial["diverged"]) == (False, False)          # 1 s: not at the goal
    assert trial["metrics"]["whole"] == res.metrics["whole"]
    assert list(trial["series"]) == ["t", "x", "y", "lateral", "longitudinal", "heading"]
    np.testing.assert_array_equal(trial["series"]["lateral"], res.series["lateral"])


def test_the_seed_draws_terrain_and_sensor_noise():
    a, b = (comparison.held_out_trial(("u", PRESETS, None, None, s)) for s in (3, 4))
    again = comparison.held_out_trial(("u", PRESETS, None, None, 3))
    assert again["tv_w"] == a["tv_w"] and again["metrics"] == a["metrics"]
    assert b["tv_w"] != a["tv_w"]


def test_evaluate_sets_gives_each_set_its_trials_in_seed_order():
    soft = (ChannelGains(), ChannelGains(k1=0.5 * ChannelGains().k1))
    sets = {"default": (None, None), "soft": soft}
    out = comparison.evaluate_sets("u", PRESETS, sets, seeds=[3, 4], workers=1)
    assert list(out) == ["default", "soft"]
    for label, (lin, ang) in sets.items():
        assert [tr["tv_w"] for tr in out[label]] == [
            comparison.held_out_trial(("u", PRESETS, lin, ang, s))["tv_w"] for s in (3, 4)]
    assert out["soft"][0]["tv_w"] != out["default"][0]["tv_w"]       # the gains are the set's

