"""The gate before a retune is recommended: the widened plant set, the rule, and crawler_tune
--against keeping the incumbent gains when the retune does not beat them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tools import tune
from crawler_sm_adrc.tuning import transfer
from crawler_sm_adrc.tuning.robust import Widening, plant_set, widened_plants


def identified_preset(tmp_path, **changes):
    """The default preset with other values and the uncertainty lines crawler_identify writes."""
    text = config_path("plant", "default.yaml").read_text()
    for k, v in changes.items():
        text = "\n".join(f"{k}: {v}" if line.startswith(f"{k}:") else line for line in text.splitlines()) + "\n"
    f = tmp_path / "robot.yaml"
    f.write_text("# uncertainty, read by crawler_tune --plant-samples:\n#   rel_std drive_left 0.05\n"
                 "#   rel_std tau 0.2\n" + text)
    return f

SHIPPED = str(config_path("gains", "u_spsma_sim.yaml"))
PRE_TUNING = str(config_path("gains", "u_sma.yaml"))


def test_widened_plants_hold_the_nominal_the_edges_and_widened_draws(tmp_path):
    robot = identified_preset(tmp_path, delay_steps=3, tau=0.05)
    base = load_plant_params(robot)
    plants = widened_plants(str(robot), 13, seed=4)
    assert len(plants) == 13 and plants[0][1] == base
    edges = [p for _, p in plants[1:7]]
    assert sorted(p.delay_steps for p in edges) == [2, 3, 3, 3, 3, 4]
    assert sorted(round(p.tau / base.tau, 12) for p in edges) == [0.5, 1, 1, 1, 1, 2]
    assert sorted(round(p.drive_left / base.drive_left, 12) for p in edges) == [0.8, 1, 1, 1, 1, 1.2]
    for _, p in plants[7:]:
        assert abs(p.delay_steps - base.delay_steps) <= 1
        # the widening on top of a draw of the uncertainty (drive_left 5 %, tau 20 % in the header)
        assert 0.8 * math.exp(-5 * 0.05) <= p.drive_left / base.drive_left <= 1.2 * math.exp(5 * 0.05)
        assert 0.5 * math.exp(-5 * 0.2) <= p.tau / base.tau <= 2.0 * math.exp(5 * 0.2)
        assert 0.8 <= p.drive_right / base.drive_right <= 1.2
        assert dataclasses.replace(p, drive_left=base.drive_left, drive_right=base.drive_right, tau=base.tau,
                                   delay_steps=base.delay_steps) == base
    assert widened_plants(str(robot), 13, seed=4) == plants                  # repeatable
    assert plant_set([str(robot)], 13, seed=4, widening=Widening()) == plants
    assert widened_plants(str(robot), 3, seed=4) == plants[:3]
    # a preset without uncertainty lines is widened all the same, and a delay never goes below 0
    zero = widened_plants("default", 8, seed=1, widening=Widening(delay_steps=2))
    assert min(p.delay_steps for _, p in zero) == 0
    with pytest.raises(ParameterError, match="lag range"):
        Widening(lag=(1.5, 2.0))


def case(label, mean, peak, done=True):
    return dict(case=label, conv_mean_lateral=mean, conv_max_lateral=peak, done=done, runs=1)


def test_the_rule_needs_every_criterion():
    shipped = [case("a", 0.010, 0.05), case("b", 0.010, 0.05)]
    better = [case("a", 0.008, 0.05), case("b", 0.008, 0.055)]
    v = transfer.judge(better, shipped, incumbent_name="shipped.yaml")
    assert v.recommend and v.line.startswith("the retune beats shipped.yaml")
    assert math.isclose(v.mean_change, -0.2) and math.isclose(v.max_excess, 0.005)
    # one case more than 5 % worse
    v = transfer.judge([case("a", 0.005, 0.05), case("b", 0.0106, 0.05)], shipped, incumbent_name="s")
    assert not v.recommend and "b +6.0 %, limit +5.0 %" in v.line and v.line.startswith("KEEPING s")
    # a max more than 1 cm above
    v = transfer.judge([case("a", 0.008, 0.07), case("b", 0.008, 0.05)], shipped)
    assert not v.recommend and "max +2.00 cm" in v.line
    # better everywhere, but by less than 15 %
    v = transfer.judge([case("a", 0.009, 0.05), case("b", 0.009, 0.05)], shipped)
    assert not v.recommend and v.reasons == ["mean -10.0 %, needs -15.0 %"]
    # a run that never converges, or does not finish, cannot be recommended
    v = transfer.judge([case("a", float("nan"), float("nan")), case("b", 0.001, 0.01)], shipped)
    assert not v.recommend and "not converged" in v.line
    v = transfer.judge([case("a", 0.008, 0.05, done=False), case("b", 0.008, 0.05)], shipped)
    assert not v.recommend and "does not finish on a" in v.line
    with pytest.raises(ValueError, match="paired"):
        transfer.judge([case("a", 0.01, 0.05)], [case("b", 0.01, 0.05)])


def test_recommend_writes_the_incumbent_and_puts_the_retune_aside(tmp_path):
    retune = tmp_path / "u_mine.yaml"
    retune.write_text(config_path("gains", "u_sma.yaml").read_text())
    keep = transfer.judge([case("a", 0.02, 0.05)], [case("a", 0.01, 0.05)], incumbent_name="shipped")
    aside = transfer.recommend(keep, retune, SHIPPED, retune)
    assert aside == tmp_path / "u_mine_retune_not_better.yaml"
    assert load_gains_file(aside) == load_gains_file(PRE_TUNING)            # the retune, aside
    assert load_gains_file(retune) == load_gains_file(SHIPPED)              # the incumbent, kept
    assert keep.line in retune.read_text() and "NOT a retune" in retune.read_text()


def test_check_seeds_avoid_the_tuning_grounds():
    assert transfer.check_seeds(3, [51, 53]) == [52, 54, 55]


@pytest.mark.parametrize("start, against, kept", [
    # a retune with no budget (one particle: its start) from the pre-tuning gains is those
    # gains, far worse than the shipped ones on this robot (docs/identify.md: +126 % after
    # convergence): the shipped gains are kept
    (PRE_TUNING, SHIPPED, True),
    # the same from the shipped gains, against the pre-tuning gains: recommended
    (SHIPPED, PRE_TUNING, False),
])
def test_tune_against_keeps_or_recommends(tmp_path, capsys, start, against, kept):
    out = tmp_path / "u_mine.yaml"
    argv = ["u", "--plant", "field_robot_slow", "--particles", "1", "--iterations", "1", "--horizon", "4",
            "--quiet", "--no-plot", "--workers", "1", "--start", start, "--output", str(out),
            "--against", against, "--against-plants", "2"]
    assert tune.main(argv) == 0
    err = capsys.readouterr().err
    aside = tmp_path / "u_mine_retune_not_better.yaml"
    if kept:
        assert f"KEEPING {against}: the retune does not beat it on 2 widened plants of field_robot_slow" in err
        assert load_gains_file(out) == load_gains_file(against)
        assert "NOT a retune" in out.read_text() and "u_mine_retune_not_better.yaml" in out.read_text()
        assert load_gains_file(aside) == load_gains_file(start) and "crawler_tune" in aside.read_text()
    else:
        assert f"the retune beats {against} on 2 widened plants of field_robot_slow" in err
        assert load_gains_file(out) == load_gains_file(start) and not aside.exists()


def test_on_the_stand_in_robot_a_worse_retune_is_refused():
    """On a robot of another structure (config/standin/heavy_slow.yaml), the pre-tuning gains as
    a "retune" lose against the shipped gains, and the rule says so."""
    from crawler_sm_adrc.standin import load_robot_params

    robot = load_robot_params("config/standin/heavy_slow.yaml")
    verdict, cases = transfer.compare(PRE_TUNING, SHIPPED, [("heavy_slow", robot)], [101, 102],
                                      incumbent_name="u_spsma_sim.yaml", where="stand-in robots")
    assert not verdict.recommend and verdict.line.startswith("KEEPING u_spsma_sim.yaml")
    assert verdict.mean_change > 0 and len(cases["retuned"][0]["rows"]) == 2
