"""Exact early stopping: the same gains, history and best fitness as without it, bitwise."""

import numpy as np
import pytest

from crawler_sm_adrc.core import compiled
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.tuning import optimise
from crawler_sm_adrc.tuning.early import term_groups
from crawler_sm_adrc.tuning.problem import make_problem

ENGINES = ["numpy"] + (["compiled"] if compiled.AVAILABLE else [])


def _identified(folder):
    """field_robot_slow with the uncertainty lines crawler_identify writes (for --plant-samples)."""
    f = folder / "identified.yaml"
    f.write_text("#   rel_std m 0.05\n#   rel_std tau 0.2\n#   rel_std drive_left 0.06\n"
                 + config_path("plant", "field_robot_slow.yaml").read_text())
    return str(f)


def _problem(engine, robust=False, folder=None):
    if robust == "samples":        # samples of one plant: the same delay, one batch per seed
        kw = dict(plant=[_identified(folder)], plant_samples=2)
    else:
        kw = dict(plant=["default", "field_robot_slow"]) if robust else {}
    return make_problem("u", horizon=6.0, terrain_seeds=(1, 2) if robust else (1,), engine=engine,
                        workers=1, **kw)


def _swarm(problem, n=10, seed=3):
    b = problem.space.bounds
    x = b.lower + np.random.default_rng(seed).random((n, b.dim)) * b.span
    x[0] = problem.init
    return x


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("robust", [False, True, "samples"])
def test_bounded_values_equal_or_bound_the_full_fitness(engine, robust, tmp_path):
    problem = _problem(engine, robust, tmp_path)
    f = problem.fitness
    x = _swarm(problem)
    full = f(x)
    threshold = np.full(len(x), np.median(full))     # about half the swarm can stop
    ev = f.bounded(x, threshold)
    exact = ~ev.lower_bound
    assert ev.lower_bound.any() and exact.any()
    assert np.array_equal(ev.values[exact], full[exact])               # bitwise
    assert np.all(ev.values[ev.lower_bound] > threshold[ev.lower_bound])
    assert np.all(ev.values[ev.lower_bound] <= full[ev.lower_bound])   # a true lower bound
    assert np.all(full[ev.lower_bound] > threshold[ev.lower_bound])
    assert 0 < ev.robot_steps <= ev.full_robot_steps
    # no threshold: nothing is a bound, every value the full one
    free = f.bounded(x, np.full(len(x), np.inf))
    assert not free.lower_bound.any() and np.array_equal(free.values, full)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("algorithm", ["spso", "pso"])
@pytest.mark.parametrize("robust", [False, True, "samples"])
def test_early_stopping_gives_the_same_run_bitwise(engine, algorithm, robust, tmp_path):
    problem = _problem(engine, robust, tmp_path)
    kw = dict(algorithm=algorithm, particles=8, iterations=4, seed=5, init=problem.init)
    states = []
    plain = optimise(problem.fitness, problem.space.bounds, **kw)
    early = optimise(problem.fitness, problem.space.bounds, early_stop=True,
                     callback=states.append, **kw)
    assert np.array_equal(plain.best_position, early.best_position)
    assert np.array_equal(plain.history, early.history)
    assert plain.best_fitness == early.best_fitness
    assert plain.robot_steps is None and 0 < early.robot_steps <= early.full_robot_steps
    if engine == "compiled":      # numpy skips a robot only in the terms after its stop
        assert early.robot_steps < early.full_robot_steps
    assert any(s.lower_bound.any() for s in states)
    assert all(0.0 <= s.steps_saved < 1.0 for s in states)


def test_a_family_with_its_step_penalty_stops_early_exactly():
    """The step penalty is not a path run: it runs whole on the particles not yet stopped, and a
    stopped particle's value stays a lower bound of the fitness with it."""
    problem = make_problem("v", family="first_day", family_samples=3, horizon=3.0, workers=1, engine="numpy")
    f = problem.fitness
    x = _swarm(problem, n=8)
    full = f(x)
    ev = f.bounded(x, np.full(len(x), np.median(full)))
    exact = ~ev.lower_bound
    assert ev.lower_bound.any() and exact.any()
    assert np.array_equal(ev.values[exact], full[exact])
    assert np.all(ev.values[ev.lower_bound] <= full[ev.lower_bound])
    assert 0 < ev.robot_steps <= ev.full_robot_steps
    kw = dict(algorithm="spso", particles=6, iterations=2, seed=5, init=problem.init)
    plain = optimise(f, problem.space.bounds, **kw)
    early = optimise(f, problem.space.bounds, early_stop=True, **kw)
    assert np.array_equal(plain.best_position, early.best_position) and plain.best_fitness == early.best_fitness


def test_term_groups_cover_every_term_once():
    for count in (1, 2, 5, 16):
        for workers in (1, 2, 3, 20):
            groups = term_groups(count, workers)
            assert sum(groups, []) == list(range(count)) and len(groups) <= workers


def test_early_stop_needs_a_bounded_objective():
    from crawler_sm_adrc.tuning import Bounds

    with pytest.raises(ValueError, match="bounded"):
        optimise(lambda x: x.sum(axis=1), Bounds([0.0], [1.0]), early_stop=True, iterations=1)


@pytest.mark.skipif(not compiled.AVAILABLE, reason="numba (the fast extra) not installed")
def test_a_robust_set_in_one_batch_per_seed_equals_its_terms_bitwise(tmp_path):
    from crawler_sm_adrc.tuning.robust import RobustFitness

    problem = _problem("compiled", robust="samples", folder=tmp_path)
    f = problem.fitness
    assert f.stacked() and f.term_groups() == [[0, 2], [1, 3]]
    x = _swarm(problem, n=6)
    alone = RobustFitness.combine(f, [t(x) for t in f.terms()])
    assert np.array_equal(f(x), alone)
    threshold = np.full(len(x), np.median(alone))
    ev = f.bounded(x, threshold)
    exact = ~ev.lower_bound
    assert ev.lower_bound.any() and np.array_equal(ev.values[exact], alone[exact])
    assert np.all((ev.values[ev.lower_bound] > threshold[0]) & (ev.values[ev.lower_bound] <= alone[ev.lower_bound]))
