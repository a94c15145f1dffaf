"""The optimisers' test functions (tuning/testfunctions.py): minima, known values, the swarm
shape they take, and the problems' boxes."""

import re

import numpy as np
import pytest

from crawler_sm_adrc.tuning.testfunctions import (PROBLEMS, Problem, ackley, griewank, rastrigin,
                                                  rosenbrock, sphere)

FUNCTIONS = [sphere, rosenbrock, rastrigin, ackley, griewank]


@pytest.mark.parametrize("name", sorted(PROBLEMS))
@pytest.mark.parametrize("dim", [2, 10, 30])
def test_functions_minimum_and_vectorised(name, dim):
    p = PROBLEMS[name]
    assert p(p.minimiser(dim)[None])[0] == pytest.approx(0.0, abs=1e-12)
    x = np.random.default_rng(dim).uniform(p.lower, p.upper, (9, dim))
    rows = np.array([p(row[None])[0] for row in x])
    np.testing.assert_allclose(p(x), rows, rtol=1e-13)
    assert np.all(p(x) > 0)


def test_functions_known_values():
    assert rastrigin(np.ones((1, 3)))[0] == pytest.approx(3.0)
    assert rosenbrock(np.zeros((1, 4)))[0] == pytest.approx(3.0)
    assert sphere(np.array([[1.0, 2.0]]))[0] == 5.0
    assert griewank(np.array([[0.0, 0.0]]))[0] == 0.0
    assert ackley(np.ones((1, 2)))[0] == pytest.approx(3.6253849384403627)
    with pytest.raises(ValueError, match=r"\(P, D\)"):
        sphere(np.zeros(3))


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("shape", [(3,), (2, 3, 4), ()])
def test_a_position_not_a_swarm_is_refused_with_its_shape(f, shape):
    with pytest.raises(ValueError, match=re.escape(f"(P, D) positions, got shape {shape}")):
        f(np.zeros(shape))


def test_rosenbrock_needs_two_dimensions():
    with pytest.raises(ValueError, match="Rosenbrock needs at least 2 dimensions"):
        rosenbrock(np.ones((4, 1)))


@pytest.mark.parametrize("f", FUNCTIONS, ids=lambda f: f.__name__)
def test_lists_are_taken_as_arrays_one_value_per_row(f):
    x = [[0.5, -1.0, 2.0], [1.0, 1.0, 1.0]]
    out = f(x)
    assert out.shape == (2,)
    np.testing.assert_array_equal(out, f(np.asarray(x)))


def test_the_functions_are_symmetric_where_their_formula_is():
    x = np.random.default_rng(5).uniform(-3.0, 3.0, (6, 4))
    for f in (sphere, rastrigin, ackley, griewank):      # even in each coordinate
        np.testing.assert_allclose(f(-x), f(x), rtol=1e-13)
    perm = x[:, ::-1]                                     # order-free sums
    for f in (sphere, rastrigin, ackley):
        np.testing.assert_allclose(f(perm), f(x), rtol=1e-13)
    assert not np.allclose(rosenbrock(perm), rosenbrock(x))   # its chain has an order


def test_each_problem_has_its_function_its_minimiser_inside_its_box_and_a_positive_threshold():
    assert set(PROBLEMS) == {f.__name__ for f in FUNCTIONS}
    for name, p in PROBLEMS.items():
        assert p.name == name and p.function.__name__ == name
        assert p.lower < p.argmin < p.upper and p.threshold > 0
        np.testing.assert_array_equal(p.minimiser(4), np.full(4, p.argmin))
        assert p.minimiser(4).shape == (4,)


def test_a_problem_calls_its_function_and_is_frozen():
    p = Problem("shifted", lambda x: np.sum((np.asarray(x) - 2.0) ** 2, axis=1), -5.0, 5.0, 2.0, 0.1)
    assert p(p.minimiser(3)[None])[0] == 0.0
    with pytest.raises(AttributeError):
        p.threshold = 1.0
