"""crawler_tune on several plants: the robust fitness is the mean or worst of the plants' own."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tuning.problem import make_problem
from crawler_sm_adrc.tools import tune
from crawler_sm_adrc.tuning.robust import RobustFitness, RobustPoolEvaluator, plant_set

TINY = ["--particles", "3", "--iterations", "2", "--horizon", "0.6", "--quiet"]


def identified_preset(tmp_path, name="robot.yaml", **changes):
    """The default preset with other values and the uncertainty lines crawler_identify writes."""
    text = config_path("plant", "default.yaml").read_text()
    for k, v in changes.items():
        text = "\n".join(f"{k}: {v}" if line.startswith(f"{k}:") else line for line in text.splitlines()) + "\n"
    f = tmp_path / name
    f.write_text("# uncertainty, read by crawler_tune --plant-samples:\n#   rel_std drive_left 0.05\n"
                 "#   rel_std tau 0.2\n" + text)
    return f


def test_mean_and_worst_over_plants_equal_the_plants_own_fitness(tmp_path):
    robot = identified_preset(tmp_path, m=130.0, drive_left=0.8)
    single = [make_problem("u", horizon=0.6, plant=p, terrain_seeds=(1, 2)).fitness
              for p in ("default", str(robot))]
    X = np.stack([single[0].space.bounds.lower * 0.5 + single[0].space.bounds.upper * 0.5,
                  make_problem("u", horizon=0.6).init])
    own = np.stack([f(X) for f in single])
    for mode, expect in (("mean", own.mean(axis=0)), ("worst", own.max(axis=0))):
        f = make_problem("u", horizon=0.6, plant=["default", str(robot)], terrain_seeds=(1, 2),
                              plant_fitness=mode).fitness
        assert isinstance(f, RobustFitness)
        assert np.allclose(f(X), expect, rtol=1e-12, atol=0)
    assert not np.allclose(own[0], own[1])      # the plants do differ


def test_samples_draw_around_the_nominal_within_the_uncertainty(tmp_path):
    robot = identified_preset(tmp_path)
    plants = plant_set([str(robot)], samples=6, seed=3)
    base = load_plant_params(robot)
    assert len(plants) == 6 and plants[0][1] == base
    left = np.array([p.drive_left for _, p in plants[1:]])
    assert np.all(left != base.drive_left) and np.all(np.abs(np.log(left / base.drive_left)) < 5 * 0.05)
    assert all(dataclasses.replace(p, drive_left=base.drive_left, tau=base.tau) == base for _, p in plants)
    assert plant_set([str(robot)], samples=6, seed=3) == plants          # repeatable
    with pytest.raises(ValueError, match="no uncertainty"):
        plant_set(["default"], samples=2)


def test_pool_evaluation_equals_in_process(tmp_path):
    robot = identified_preset(tmp_path, drive_left=0.8)
    problem = make_problem("u", horizon=0.6, plant=["default", str(robot)], plant_fitness="worst",
                                workers=2)
    X = np.tile(problem.init, (4, 1)) * np.linspace(0.9, 1.1, 4)[:, None]
    X = np.clip(X, problem.space.bounds.lower, problem.space.bounds.upper)
    pool = RobustPoolEvaluator(problem.fitness, workers=2, chunk_size=2)
    try:
        assert np.array_equal(pool(X), problem.fitness(X))
    finally:
        pool.close()


def test_cli_header_names_the_plants_and_gains_load(tmp_path, capsys):
    robot = identified_preset(tmp_path, drive_left=0.85)
    out = tmp_path / "g.yaml"
    assert tune.main(["u", "--plant", "default", str(robot), "--plant-fitness", "worst", "--workers", "1",
                      "--output", str(out), *TINY]) == 0
    text = out.read_text()
    assert "plants tuned on (2, worst fitness): default; " + str(robot) in text
    load_gains_file(out)
    out2 = tmp_path / "s.yaml"
    assert tune.main(["u", "--plant", str(robot), "--plant-samples", "3", "--workers", "1",
                      "--output", str(out2), *TINY]) == 0
    assert "plants tuned on (3, mean fitness)" in out2.read_text() and "(sample 2)" in out2.read_text()
    assert tune.main(["u", "--plant", "default", "--plant-samples", "2", "--workers", "1",
                      "--output", str(tmp_path / "x.yaml"), *TINY]) == 2
    assert "no uncertainty" in capsys.readouterr().err
