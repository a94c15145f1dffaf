"""Swarm optimisers: convergence, reproducibility, bounds, penalties, stopping, pool, equations."""

import math
import os
import signal
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core.params import ParameterError, validate
from crawler_sm_adrc.tuning import (PENALTY, PSO, SPSO, Bounds, ChunkedPoolEvaluator,
                                    Coefficients, StopOnInterrupt, advance, epsilon, inertia,
                                    learning_factors, make_strategy, optimise, similarity)
from crawler_sm_adrc.tuning.testfunctions import ackley, griewank, rastrigin, rosenbrock, sphere

ALGOS = ["spso", SPSO(p_switch=0.0), SPSO(p_switch=1.0), "pso", "pso-ldiw"]
IDS = ["spso", "spso-p0", "spso-p1", "pso", "pso-ldiw"]


def box(d, lo=-5.0, hi=5.0, **kw):
    return Bounds(np.full(d, lo), np.full(d, hi), **kw)


class Shifted:
    """Sphere centred at c: picklable, row-independent."""

    def __init__(self, c):
        self.c = np.asarray(c, dtype=float)

    def __call__(self, x):
        return np.sum((x - self.c) ** 2, axis=1)


# --- convergence ----------------------------------------------------------------------------

@pytest.mark.parametrize("alg", ALGOS, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sphere_10d_minimum(alg, seed):
    res = optimise(sphere, box(10), algorithm=alg, particles=30, iterations=200, seed=seed)
    assert res.best_fitness < 1e-3  # 6000 evaluations; measured worst over 20 seeds ~1e-4
    assert np.all(np.abs(res.best_position) < 0.05)
    assert res.evaluations == 30 * 200 and res.iterations == 200 and not res.stopped_early


@pytest.mark.parametrize("alg", ALGOS, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rosenbrock_2d_minimum(alg, seed):
    res = optimise(rosenbrock, box(2), algorithm=alg, particles=30, iterations=200, seed=seed)
    assert res.best_fitness < 1e-3
    np.testing.assert_allclose(res.best_position, [1.0, 1.0], atol=0.05)


def test_history_is_best_so_far_and_monotone():
    res = optimise(rastrigin, box(5), particles=20, iterations=60, seed=3)
    assert res.history.shape == (60,)
    assert np.all(np.diff(res.history) <= 0)
    assert res.history[-1] == res.best_fitness == rastrigin(res.best_position[None])[0]


# --- reproducibility ------------------------------------------------------------------------

@pytest.mark.parametrize("alg", ALGOS, ids=IDS)
def test_reproducible_from_seed(alg):
    a = optimise(ackley, box(6, -32, 32), algorithm=alg, particles=15, iterations=40, seed=123)
    b = optimise(ackley, box(6, -32, 32), algorithm=alg, particles=15, iterations=40, seed=123)
    c = optimise(ackley, box(6, -32, 32), algorithm=alg, particles=15, iterations=40, seed=124)
    assert a.history.tobytes() == b.history.tobytes()
    assert a.best_position.tobytes() == b.best_position.tobytes()
    assert a.history.tobytes() != c.history.tobytes()


def test_seed_none_is_recorded_and_replays():
    a = optimise(sphere, box(3), particles=8, iterations=10)
    b = optimise(sphere, box(3), particles=8, iterations=10, seed=a.seed)
    assert a.history.tobytes() == b.history.tobytes()


# --- bounds ---------------------------------------------------------------------------------

@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dim=st.integers(1, 4), data=st.data(), alg=st.sampled_from(["spso", "pso", "pso-ldiw"]),
       seed=st.integers(0, 2**32 - 1))
def test_bounds_always_respected(dim, data, alg, seed):
    lower = np.array(data.draw(st.lists(st.floats(-1e3, 1e3), min_size=dim, max_size=dim)))
    span = np.array(data.draw(st.lists(st.floats(1e-3, 1e3), min_size=dim, max_size=dim)))
    upper = lower + span
    vfrac = data.draw(st.floats(0.01, 2.0))
    # The optimum is often outside the box, so the swarm presses against the walls.
    centre = lower + span * np.array(data.draw(st.lists(st.floats(-2, 3), min_size=dim,
                                                        max_size=dim)))
    bounds = Bounds(lower, upper, v_max=vfrac * span)
    seen = []

    def objective(x):
        assert np.all(x >= bounds.lower) and np.all(x <= bounds.upper)
        return np.sum(((x - centre) / span) ** 2, axis=1)

    def callback(state):
        assert np.all(state.positions >= bounds.lower) and np.all(state.positions <= bounds.upper)
        assert np.all(np.abs(state.velocities) <= bounds.v_max)
        seen.append(state.iteration)

    res = optimise(objective, bounds, algorithm=alg, particles=7, iterations=15, seed=seed,
                   callback=callback)
    assert seen == list(range(1, 16))
    assert np.all(res.best_position >= bounds.lower) and np.all(res.best_position <= bounds.upper)


def test_default_velocity_limit_is_a_fifth_of_the_span():
    b = Bounds([0.0, -1.0], [10.0, 3.0])
    np.testing.assert_array_equal(b.v_max, [2.0, 0.8])
    np.testing.assert_array_equal(Bounds([0, 0], [1, 2], v_max=0.5).v_max, [0.5, 0.5])


@pytest.mark.parametrize("lower, upper, kw, words", [
    ([0, 1, 2], [1, 1, 3], {}, "dimension 1: lower 1.0 must be < upper 1.0"),
    ([0, 5], [1, 2], {"names": ["k1", "b0"]}, "dimension 1 ('b0')"),
    ([0, np.nan], [1, 2], {}, "dimension 1: bounds must be finite"),
    ([0, -np.inf], [1, 2], {}, "dimension 1: bounds must be finite"),
    ([0, 0], [1, 2, 3], {}, "'lower' has 2 dimensions, 'upper' 3"),
    ([], [], {}, "non-empty"),
    ([0, 0], [1, 1], {"v_max": [1.0, 0.0]}, "dimension 1: v_max must be finite and > 0"),
    ([0, 0], [1, 1], {"v_max": [1.0, 1.0, 1.0]}, "'v_max' has 3 dimensions"),
    ([0, 0], [1, 1], {"names": ["a"]}, "1 names for 2 dimensions"),
])
def test_invalid_bounds_name_the_dimension(lower, upper, kw, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Bounds(lower, upper, **kw)


# --- errors before any work -----------------------------------------------------------------

@pytest.mark.parametrize("kw, words", [
    ({"particles": 0}, "'particles' must be a positive integer"),
    ({"particles": -3}, "'particles' must be a positive integer"),
    ({"particles": 2.5}, "'particles' must be a positive integer"),
    ({"iterations": 0}, "'iterations' must be a positive integer"),
    ({"iterations": True}, "'iterations' must be a positive integer"),
])
def test_bad_counts_raise_before_evaluating(kw, words):
    calls = []
    with pytest.raises(ParameterError, match=words):
        optimise(lambda x: calls.append(1) or sphere(x), box(2), seed=0, **kw)
    assert calls == []


@pytest.mark.parametrize("kw, words", [
    ({"algorithm": "ga"}, "unknown algorithm 'ga'"),
    ({"init": [0.0, 9.0]}, r"init: dimension 1 value 9.0 is outside \[-5.0, 5.0\]"),
    ({"init": [0.0, np.nan]}, "init: dimension 1 value nan"),
    ({"init": [0.0, 0.0, 0.0]}, "init must have shape"),
    ({"init": np.zeros((11, 2))}, "11 points for only 10 particles"),
    ({"seed": -1}, "seed must be a non-negative integer"),
    ({"penalty": np.inf}, "penalty must be a finite number"),
])
def test_bad_arguments_raise_before_evaluating(kw, words):
    calls = []
    with pytest.raises(ValueError, match=words):
        optimise(lambda x: calls.append(1) or sphere(x), box(2), particles=10, iterations=5, **kw)
    assert calls == []


def test_bounds_must_be_bounds_and_objective_callable():
    with pytest.raises(ValueError, match="bounds must be a Bounds"):
        optimise(sphere, ([0, 0], [1, 1]), particles=2, iterations=2, seed=0)
    with pytest.raises(ValueError, match="objective must be callable"):
        optimise(None, box(2), particles=2, iterations=2, seed=0)


def test_objective_with_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"returned shape \(4, 1\) .* expected \(4,\)"):
        optimise(lambda x: sphere(x)[:, None], box(2), particles=4, iterations=2, seed=0)


def test_objective_cannot_move_the_swarm():
    def mutating(x):
        x += 1.0
        return sphere(x)

    with pytest.raises(ValueError, match="read-only"):
        optimise(mutating, box(2), particles=4, iterations=2, seed=0)


# --- penalties ------------------------------------------------------------------------------

def test_nan_and_inf_get_the_penalty_and_the_swarm_carries_on():
    def objective(x):
        f = sphere(x - 1.0)
        f = np.where(x[:, 0] < -1.0, np.nan, f)  # a region where the "simulation" fails
        f = np.where(x[:, 1] < -2.0, np.inf, f)
        f = np.where(x[:, 2] > 4.0, -np.inf, f)  # -inf must not win either
        return f

    seen = []
    res = optimise(objective, box(4), particles=20, iterations=120, seed=5,
                   callback=lambda s: seen.append(s.fitness))
    assert res.penalised > 0
    assert sum(int((f == PENALTY).sum()) for f in seen) == res.penalised
    assert all(np.all(np.isfinite(f)) for f in seen)
    assert np.all(np.isfinite(res.history)) and res.best_fitness < 1e-4
    np.testing.assert_allclose(res.best_position, 1.0, atol=0.01)


def test_all_nan_gives_the_penalty_not_nan():
    res = optimise(lambda x: np.full(x.shape[0], np.nan), box(2), particles=5, iterations=4,
                   seed=0, penalty=1e9)
    assert res.best_fitness == 1e9 and res.penalised == 20
    assert np.all(res.history == 1e9)


# --- stopping, callback, init ---------------------------------------------------------------

def test_callback_stop_returns_best_so_far():
    states = []

    def callback(state):
        states.append(state)
        return state.iteration == 5

    res = optimise(griewank, box(5, -600, 600), particles=12, iterations=50, seed=9,
                   callback=callback)
    assert res.stopped_early and res.reason == "callback"
    assert res.iterations == 5 and res.evaluations == 60 and res.history.shape == (5,)
    last = states[-1]
    assert res.best_fitness == last.best_fitness
    np.testing.assert_array_equal(res.best_position, last.best_position)
    np.testing.assert_array_equal(res.history, last.history)
    assert res.best_fitness == min(np.min(s.fitness) for s in states)


def test_stop_on_interrupt_returns_best_so_far():
    previous = signal.getsignal(signal.SIGINT)
    calls = []

    def objective(x):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C during the third evaluation
        return sphere(x)

    with StopOnInterrupt() as stop:
        res = optimise(objective, box(3), particles=6, iterations=100, seed=1, callback=stop)
    assert stop.interrupted and res.reason == "callback" and res.iterations == 3
    assert signal.getsignal(signal.SIGINT) is previous


def test_target_stops_the_run():
    res = optimise(sphere, box(3), particles=20, iterations=500, seed=2, target=1e-2)
    assert res.reason == "target" and res.stopped_early and res.iterations < 500
    assert res.best_fitness <= 1e-2 and np.all(res.history[:-1] > 1e-2)


def test_init_places_the_first_particles():
    start = np.array([1.0, -2.0, 3.0])
    first = []
    optimise(sphere, box(3), particles=5, iterations=2, seed=0, init=start,
             callback=lambda s: first.append(s.positions) if s.iteration == 1 else None)
    np.testing.assert_array_equal(first[0][0], start)
    res = optimise(Shifted(start), box(3), particles=5, iterations=1, seed=0, init=start)
    assert res.best_fitness == 0.0  # the given point is evaluated first


# --- pool evaluator -------------------------------------------------------------------------

def test_pool_evaluator_equals_serial():
    rng = np.random.default_rng(0)
    x = rng.uniform(-5, 5, (23, 5))
    with ChunkedPoolEvaluator(rastrigin, workers=2, chunk_size=7) as pool:
        assert [c.shape[0] for c in pool.chunks(x)] == [7, 7, 7, 2]
        np.testing.assert_array_equal(pool(x), rastrigin(x))
        serial = optimise(rastrigin, box(5), particles=23, iterations=15, seed=4)
        pooled = optimise(None, box(5), particles=23, iterations=15, seed=4, evaluate=pool)
    assert serial.history.tobytes() == pooled.history.tobytes()
    assert serial.best_position.tobytes() == pooled.best_position.tobytes()


def test_pool_evaluator_accepts_any_executor_with_map():
    x = np.random.default_rng(1).uniform(-1, 1, (10, 3))
    with ThreadPoolExecutor(2) as ex:
        ev = ChunkedPoolEvaluator(lambda c: np.sum(c, axis=1), chunk_size=3, executor=ex)
        np.testing.assert_array_equal(ev(x), np.sum(x, axis=1))
        ev.close()  # must leave the caller's executor running
        assert list(ex.map(abs, [-1])) == [1]


def test_pool_evaluator_refuses_bad_setup():
    with pytest.raises(ValueError, match="picklable"):
        ChunkedPoolEvaluator(lambda x: x.sum(1), workers=1)
    with pytest.raises(ParameterError, match="'chunk_size' must be None or a positive integer"):
        ChunkedPoolEvaluator(sphere, chunk_size=0)
    with pytest.raises(ValueError, match="map"):
        ChunkedPoolEvaluator(sphere, executor=object())
    bad = ChunkedPoolEvaluator(lambda c: np.zeros(1), chunk_size=2, executor=ThreadPoolExecutor(1))
    with pytest.raises(ValueError, match=r"chunk of shape \(2, 2\)"):
        bad(np.zeros((4, 2)))


# --- SPSO coefficients ----------------------------------------------------------------------

@pytest.mark.parametrize("fn, lo, hi", [(sphere, -100, 100), (rastrigin, -5.12, 5.12),
                                        (rosenbrock, -30, 30)])
@pytest.mark.parametrize("p", [0.0, 0.5, 1.0])
def test_spso_coefficients_stay_in_range_during_a_run(fn, lo, hi, p):
    seen = []
    optimise(fn, box(8, lo, hi), algorithm=SPSO(p_switch=p), particles=25, iterations=80,
             seed=7, callback=lambda s: seen.append(s.coefficients))
    for c in seen:
        assert np.all((0.4 <= c.w) & (c.w <= 0.9))
        assert np.all((0.5 <= c.c1) & (c.c1 <= 2.5)) and np.all((0.5 <= c.c2) & (c.c2 <= 2.5))
        assert np.all((0.0 <= c.s) & (c.s <= 1.0))
    s = np.concatenate([c.s for c in seen])
    assert s.min() < 0.5 < s.max()  # the run actually moves through the similarity range
    swapped = np.concatenate([c.swapped for c in seen])
    assert swapped.mean() == pytest.approx(p, abs=0.05)


@settings(max_examples=200, deadline=None)
@given(d=st.floats(0, 1e6), k=st.integers(0, 500), n=st.integers(1, 500),
       d_min=st.floats(0, 2), width=st.floats(1e-6, 5))
def test_equations_stay_in_their_ranges(d, k, n, d_min, width):
    k = min(k, n)
    s = similarity(d, d_min, d_min + width)
    assert 0.0 <= s <= 1.0
    w = inertia(s, epsilon(k, n), 0.9, 0.4)
    assert 0.4 <= w <= 0.9
    c1, c2 = learning_factors(s, 0.5, 2.5, 0.5, 2.5)
    assert 0.5 <= c1 <= 2.5 and 0.5 <= c2 <= 2.5


def test_equations_known_values():
    # eq. 43: 1 inside d_min, linear, 0 beyond d_max; floats and arrays give the same values.
    d = np.array([0.0, 0.05, 0.1, 0.25, 0.5, 0.7])
    np.testing.assert_allclose(similarity(d, 0.1, 0.5), [1, 1, 0.8, 0.5, 0, 0])
    assert [similarity(float(v), 0.1, 0.5) for v in d] == list(similarity(d, 0.1, 0.5))
    # eq. 44: eps(k) runs from 0.5 to 0; w is the midpoint when s = eps; more similar -> smaller.
    assert epsilon(0, 200) == 0.5 and epsilon(200, 200) == 0.0 and epsilon(100, 200) == 0.25
    assert inertia(0.25, 0.25, 0.9, 0.4) == pytest.approx(0.65)
    assert inertia(1.0, 0.0, 0.9, 0.4) == pytest.approx(0.9 - 0.5 * (1 + math.tanh(1)) / 2)
    assert inertia(0.9, 0.2, 0.9, 0.4) < inertia(0.1, 0.2, 0.9, 0.4)
    # eq. 45: c1 = 1.5 at s = 0 and 1, 2.5 at s = 1/2; c2 rises from 0.5 (s = 0) to 2.5 (s = 1).
    c1, c2 = learning_factors(np.array([0.0, 0.5, 1.0]), 0.5, 2.5, 0.5, 2.5)
    np.testing.assert_allclose(c1, [1.5, 2.5, 1.5])
    np.testing.assert_allclose(c2, [0.5, 1.5, 2.5])


def test_spso_switch_exchanges_sine_and_cosine_forms():
    rng = np.random.default_rng(0)
    x, g, span = rng.uniform(0, 1, (50, 4)), np.full(4, 0.5), np.ones(4)
    plain = SPSO(p_switch=0.0).coefficients(3, 10, x, g, span, np.random.default_rng(1))
    swap = SPSO(p_switch=1.0).coefficients(3, 10, x, g, span, np.random.default_rng(1))
    assert not plain.swapped.any() and swap.swapped.all()
    # Equal ranges for c1 and c2 (the paper's): swapping exchanges the two values exactly.
    np.testing.assert_array_equal(plain.c1, swap.c2)
    np.testing.assert_array_equal(plain.c2, swap.c1)
    np.testing.assert_array_equal(plain.w, swap.w)
    # s uses distances normalised by the span and d_min, d_max as fractions of sqrt(D).
    d = np.linalg.norm(x - g, axis=1)
    np.testing.assert_allclose(plain.s, similarity(d, 0.01 * 2, 0.5 * 2))
    scaled = SPSO(p_switch=0.0).coefficients(3, 10, 100 * x, 100 * g, 100 * span,
                                             np.random.default_rng(1))
    np.testing.assert_allclose(scaled.s, plain.s)


def test_classic_pso_coefficients():
    x, g, span, rng = np.zeros((3, 2)), np.zeros(2), np.ones(2), np.random.default_rng(0)
    c = make_strategy("pso").coefficients(5, 10, x, g, span, rng)
    assert np.all(c.w == 0.729) and np.all(c.c1 == 1.494) and np.all(c.c2 == 1.494) and c.s is None
    ldiw = make_strategy("pso-ldiw")
    assert ldiw.coefficients(0, 10, x, g, span, rng).w[0] == pytest.approx(0.9)
    assert ldiw.coefficients(5, 10, x, g, span, rng).w[0] == pytest.approx(0.65)
    assert ldiw.coefficients(10, 10, x, g, span, rng).c1[0] == 2.0


@pytest.mark.parametrize("make, words", [
    (lambda: SPSO(w_min=0.95), "'w_min' \\(0.95\\) must not exceed 'w_max'"),
    (lambda: SPSO(p_switch=1.5), "'p_switch' must be <= 1.0"),
    (lambda: SPSO(d_max=0.0), "'d_max' must be > 0.0"),
    (lambda: SPSO(c1_min=float("nan")), "'c1_min' must be a finite number"),
    (lambda: PSO(w_end=3.0), "'w_end' must be <= 2.0"),
    (lambda: make_strategy("spso", q=1), "unknown parameter"),
    (lambda: validate(SPSO, {"p_switch": -0.1}), "'p_switch' must be >= 0.0"),
])
def test_bad_strategy_parameters(make, words):
    with pytest.raises(ParameterError, match=words):
        make()


def test_validate_builds_strategies_from_yaml_mappings():
    assert validate(SPSO, {"p_switch": 0.25, "d_max": 1}).p_switch == 0.25
    assert make_strategy("pso-ldiw", c1=1.8).name == "pso-ldiw"


# --- the update (eq. 42) by hand --------------------------------------------------------------

def test_advance_is_eq_42_with_clamps_and_walls():
    bounds = Bounds([0.0, 0.0], [10.0, 10.0], v_max=[2.0, 5.0])
    x = np.array([[5.0, 5.0], [9.5, 1.0]])
    v = np.array([[1.0, -1.0], [0.5, 0.0]])
    pbest = np.array([[6.0, 4.0], [9.0, 2.0]])
    g = np.array([8.0, 2.0])
    coeff = Coefficients(np.array([0.5, 0.5]), np.array([1.0, 1.0]), np.array([2.0, 2.0]))
    r1 = np.full((2, 2), 0.5)
    r2 = np.full((2, 2), 0.25)
    x2, v2 = advance(x, v, pbest, g, coeff, r1, r2, bounds)
    # particle 0: v = 0.5*1 + 1*0.5*1 + 2*0.25*3 = 2.5 -> clamped 2; dim 1: -0.5 - 0.5 - 1.5 = -2.5
    # particle 1: v = 0.25 - 0.25 - 0.75 = -0.75; dim 1: 0 + 0.5 + 0.5 = 1
    np.testing.assert_allclose(v2, [[2.0, -2.5], [-0.75, 1.0]])
    np.testing.assert_allclose(x2, [[7.0, 2.5], [8.75, 2.0]])
    # A particle pushed past a wall stays on it with that velocity component zeroed.
    # Components that land inside (or exactly on the wall) keep their velocity.
    x3, v3 = advance(np.array([[9.0, 1.0], [9.0, 1.0]]), np.array([[2.0, -1.5], [1.0, -1.0]]),
                     np.array([[9.0, 1.0], [9.0, 1.0]]), np.array([9.0, 1.0]),
                     Coefficients(np.ones(2), np.zeros(2), np.zeros(2)), r1, r2, bounds)
    np.testing.assert_array_equal(x3, [[10.0, 0.0], [10.0, 0.0]])
    np.testing.assert_array_equal(v3, [[0.0, 0.0], [1.0, -1.0]])
