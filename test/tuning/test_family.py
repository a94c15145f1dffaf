"""The first-day plant family: its members, its fitness with the step penalty, and the shipped
gains' steps over it."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.smadrc import stack_gains
from crawler_sm_adrc.core.terrain import load_terrain_params
from crawler_sm_adrc.tuning.family import (FIXED_MEMBERS, FamilyFitness, StepLimits, StepPenalty, corners,
                                           load_family, members)
from crawler_sm_adrc.tuning.problem import make_problem
from crawler_sm_adrc.tuning.step_response import CHANNEL_STEPS, step_check

FAMILY_TEXT = config_path("tuning", "first_day_family.yaml").read_text()


def test_members_lie_in_the_family_with_j_scaled_by_mass_and_the_corners_first():
    fam, base = load_family("first_day"), load_plant_params("default")
    drawn = members(fam, 12, seed=3)
    assert len(drawn) == 12 and drawn == members(fam, 12, seed=3) and drawn != members(fam, 12, seed=4)
    assert drawn[0][1] == base and drawn[0][2] == "grass"
    assert (drawn[1][1].m, drawn[1][1].delay_steps, drawn[1][1].tau, drawn[1][1].drive_left) == (150, 5, 0.1, 0.8)
    assert (drawn[2][1].m, drawn[2][1].delay_steps, drawn[2][1].tau) == (90, 5, 0.015)
    for _, p, terrain in drawn:
        assert 90 <= p.m <= 150 and p.J == pytest.approx(base.J * p.m / base.m)
        assert 1 <= p.delay_steps <= 5 and 0.015 <= p.tau <= 0.1
        assert 0.7 * base.mu - 1e-12 <= p.mu <= 1.3 * base.mu + 1e-12
        assert 0.8 <= min(p.drive_left, p.drive_right) and max(p.drive_left, p.drive_right) == 1.0
        assert terrain in ("grass", "rough")
    assert len(corners(fam)) == 1 + 2 ** 5 * 2
    with pytest.raises(ParameterError, match=">= 3"):
        members(fam, len(FIXED_MEMBERS) - 1)


@pytest.mark.parametrize("change, message", [
    (("mass: [90.0, 150.0]", "mass: [150.0, 90.0]"), "'mass'"),
    (("delay_steps: [1, 5]", "delay_steps: [1, 4.5]"), "whole periods"),
    (("terrain: [grass, rough]", "terrain: [grass, mud]"), "mud"),
    (("tau: [0.015, 0.100]", "lag: [0.015, 0.100]"), "unknown field"),
    (("weaker_track: [0.8, 1.0]", "weaker_track: [0.8, 2.5]"), "drive"),
])
def test_a_bad_family_file_is_refused_naming_the_problem(tmp_path, change, message):
    bad = tmp_path / "bad_family.yaml"
    bad.write_text(FAMILY_TEXT.replace(*change))
    with pytest.raises(ParameterError, match=message):
        load_family(bad)


def test_the_family_fitness_is_the_members_tracking_plus_the_worst_step_penalty():
    pr = make_problem("v", family="first_day", family_samples=3, horizon=0.6, workers=1)
    f = pr.fitness
    assert isinstance(f, FamilyFitness) and len(f.labels) == 3 and "family 'first_day'" in f.describe()
    sma = pr.init
    hot = np.array(sma)
    for j, name in enumerate(pr.space.names):       # a high omega-loop gain behind 5 periods of delay
        if name in ("angular.k1", "angular.k2"):
            hot[j] = 400.0
        if name == "angular.b0":
            hot[j] = 2.0
    X = np.stack([sma, hot])
    tracking = np.mean([g(X) for g in f.fitnesses], axis=0)
    excess = f.step_penalty.excess(X)
    assert 0.0 <= excess[0] < 0.1 < excess[1]        # the untuned gains ring little, the hot ones much
    np.testing.assert_allclose(f(X), tracking + StepLimits().weight * excess, rtol=1e-12)
    plain = make_problem("v", family="first_day", family_samples=3, horizon=0.6, workers=1,
                         step_penalty=False).fitness
    np.testing.assert_allclose(plain(X), tracking, rtol=1e-12)
    assert isinstance(f.step_penalty, StepPenalty)


SIM_SETS = ("u_psma_sim", "u_spsma_sim", "v_psma_sim", "v_spsma_sim")


@pytest.fixture(scope="module")
def shipped_worst_steps():
    """Per channel, the worst (overshoot, second peak) of each shipped sim set over every corner
    of the first-day family on both grounds: {channel: {set: (overshoot, ringing)}}."""
    sets = [load_gains_file(config_path("gains", f"{n}.yaml")) for n in SIM_SETS]
    lin, ang = stack_gains([s[0] for s in sets]), stack_gains([s[1] for s in sets])
    worst = {ch: np.zeros((2, len(SIM_SETS))) for ch in CHANNEL_STEPS}
    for _, plant, terrain in corners(load_family("first_day")):
        for ch, m in step_check(plant, lin, ang, terrain=load_terrain_params(terrain),
                                shape=len(SIM_SETS)).items():
            worst[ch] = np.maximum(worst[ch], [m.overshoot, m.ringing])
    return {ch: dict(zip(SIM_SETS, zip(*w))) for ch, w in worst.items()}


def within_limits(overshoot, ringing) -> bool:
    """docs/tuning.md's step limits: overshoot <= 25 %, a second peak < 10 % of the step."""
    return overshoot <= 0.25 and ringing < 0.10


def test_the_u_sets_v_steps_meet_the_step_limits_on_every_corner(shipped_worst_steps):
    for name in ("u_psma_sim", "u_spsma_sim"):
        assert within_limits(*shipped_worst_steps["linear"][name]), (name, shipped_worst_steps["linear"])


@pytest.mark.xfail(strict=True, reason="the shipped omega loops overshoot and ring on the family's "
                   "light corners with 5 periods of delay, and no retune yet met the step limits "
                   "without losing over 10 % of tracking on default.yaml (docs/tuning.md)")
def test_every_shipped_sim_set_meets_the_step_limits_on_every_corner(shipped_worst_steps):
    """The first-day goal: v and omega step overshoot <= 25 % and a second peak < 10 % of the
    step, every corner of the family on both grounds, for every shipped sim set."""
    over = {(ch, n): w for ch, sets in shipped_worst_steps.items() for n, w in sets.items()
            if not within_limits(*w)}
    assert not over, over
