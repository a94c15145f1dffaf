"""Gain fitness on the batched simulator: batch = single runs, penalties, bounds, reproducibility."""

import dataclasses
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import yaml

from crawler_sm_adrc.core import compiled, simulate
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.paths import Path
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.tuning import ChunkedPoolEvaluator, optimise
from crawler_sm_adrc.tuning.fitness import (FitnessWeights, GainFitness, GainSpace, load_bounds,
                                            turn_horizon)
from crawler_sm_adrc.tuning.interleaved import optimise_interleaved

SMA = load_gains_file(config_path("gains", "u_sma.yaml"))


@pytest.fixture(scope="module")
def space():
    return load_bounds(base=SMA)


@pytest.fixture(scope="module")
def scenario():
    return simulate.make_scenario("u")


def particles(space, n, seed=0):
    rng = np.random.default_rng(seed)
    x = space.bounds.lower + rng.random((n, space.dim)) * space.bounds.span
    x[0] = space.vector(*SMA)
    return x


# --- the bounds file and the gain space --------------------------------------------------------

def test_default_bounds_are_the_papers_14_gains_and_contain_its_results(space):
    assert space.dim == 14
    assert space.names[:7] == tuple(f"linear.{g}" for g in ("k1", "k2", "k3", "b0", "beta1", "beta2", "beta3"))
    for path in ("u", "v"):
        for method in ("sma", "psma", "spsma"):
            x = space.vector(*load_gains_file(config_path("gains", f"{path}_{method}.yaml")))
            inside = (space.bounds.lower <= x) & (x <= space.bounds.upper)
            assert inside.all(), f"{path}_{method}: {np.array(space.names)[~inside]} outside the box"
    # the stable region of this plant: b0 reaches 60
    assert space.bounds.upper[space.names.index("angular.b0")] >= 60.0


def test_vector_and_gains_round_trip(space):
    x = particles(space, 3, seed=4)[2]
    lin, ang = space.gains(x)
    np.testing.assert_array_equal(space.vector(lin, ang), x)
    assert lin.c_s == SMA[0].c_s and ang.gamma == SMA[1].gamma  # untuned fields from the base
    arrays = space.arrays(x[None, :])
    assert arrays[1]["k1"][0] == ang.k1 and arrays[0]["eps0"][0] == SMA[0].eps0


@pytest.mark.parametrize("ranges, message", [
    ({"linear": {"k1": [400, 1]}}, "'linear.k1': low 400.0 must be < high 1.0"),
    ({"linear": {"k9": [1, 2]}}, "'linear.k9': unknown gain"),
    ({"steering": {"k1": [1, 2]}}, "unknown channel 'steering'"),
    ({"angular": {"b0": [-1, 60]}}, "'angular.b0': low must be > 0"),
    ({"angular": {"gamma": [0.5, 1.5]}}, "'angular.gamma': high must be < 1.0"),
    ({"angular": {"k1": 3}}, "expected [low, high]"),
    ({"linear": {"alpha2": [0.1, 0.6]}}, "alpha2 0.6 > alpha1 0.5"),
])
def test_bad_bounds_are_refused_naming_the_gain(ranges, message):
    with pytest.raises(ParameterError, match=message.replace("[", r"\[").replace("(", r"\(")):
        GainSpace(ranges)


def test_bounds_file_errors_name_the_file(tmp_path):
    f = tmp_path / "b.yaml"
    f.write_text(yaml.safe_dump({"linear": {"k1": [5.0, 1.0]}}))
    with pytest.raises(ParameterError, match=r"b\.yaml.*linear\.k1"):
        load_bounds(f)


def test_beta1_beyond_the_observer_limit_and_long_horizon_are_refused(scenario):
    with pytest.raises(ParameterError, match="beta1.*observer_substeps"):
        GainFitness(scenario, GainSpace({"angular": {"beta1": [60.0, 500.0]}}))
    space = GainSpace({"angular": {"k1": [1.0, 400.0]}})
    cap = (scenario.path.length - 0.5) / scenario.guidance.v0
    with pytest.raises(ParameterError, match="horizon"):
        GainFitness(scenario, space, horizon=cap + 1.0)
    with pytest.raises(ParameterError, match="seeds"):
        GainFitness(scenario, space, seeds=())


def test_auto_horizon_covers_start_and_turn(scenario):
    T = turn_horizon(scenario.path, scenario.guidance.v0)
    turning = np.asarray(scenario.path.s)[np.abs(scenario.path.kappa) > 0.2]
    assert turning[-1] / 0.5 < T <= (scenario.path.length - 0.5) / 0.5
    straight = Path(np.array([[0.0, 0.0], [10.0, 0.0]]))   # no turn: the whole path, minus the margin
    assert turn_horizon(straight, 0.5) == pytest.approx((10.0 - 0.5) / 0.5)


# --- fitness values ----------------------------------------------------------------------------

def test_batch_equals_single_runs(space, scenario):
    """The swarm's batched step and the single-robot run are one set of equations."""
    f = GainFitness(scenario, space, seeds=(3,), horizon=2.5)
    x = particles(space, 4, seed=1)
    batch = f(x)
    single = np.array([f.single(row) for row in x])
    np.testing.assert_allclose(batch, single, rtol=1e-9)
    assert np.all(np.isfinite(batch)) and np.all(batch > 0)


def test_terms_pool_and_seed_mean_agree(space, scenario):
    f = GainFitness(scenario, space, seeds=(1, 2), horizon=1.5)
    x = particles(space, 5, seed=2)
    serial = f(x)
    per_seed = [g(x) for g in f.terms()]
    np.testing.assert_array_equal(serial, (per_seed[0] + per_seed[1]) / 2)
    with ThreadPoolExecutor(2) as ex:
        pooled = ChunkedPoolEvaluator(f.terms(), workers=2, chunk_size=2, executor=ex)(x)
    # to rounding, not bitwise: numpy's SIMD loops may round a 1-row chunk differently in the last bit
    np.testing.assert_allclose(pooled, serial, rtol=1e-12)
    assert not np.array_equal(per_seed[0], per_seed[1])   # the seeds are different grounds


def test_fitness_is_itae_plus_weighted_terms(space, scenario):
    f0 = GainFitness(scenario, space, seeds=(1,), horizon=2.0, weights={"heading": 0.0, "control_tv": 0.0})
    f1 = GainFitness(scenario, space, seeds=(1,), horizon=2.0, weights={"heading": 0.5, "control_tv": 1e-3})
    x = particles(space, 2, seed=5)
    lin, ang = space.arrays(x)
    res = simulate.run_batch(f0.scenario, lin, ang, 2, terrain_seed=1, sensor_seed=1)
    s, t = res.series, res.t
    from crawler_sm_adrc.core.metrics import itae
    pos = [itae(t, np.hypot(s["lateral"][:, i], s["longitudinal"][:, i])) for i in range(2)]
    hdg = [itae(t, s["heading"][:, i]) for i in range(2)]
    u_v, u_w = (s["u_right"] + s["u_left"]) / 2, (s["u_right"] - s["u_left"]) / 2
    tv = np.abs(np.diff(u_v, axis=0)).sum(0) + np.abs(np.diff(u_w, axis=0)).sum(0)
    np.testing.assert_allclose(f0(x), pos, rtol=1e-12)
    np.testing.assert_allclose(f1(x), np.array(pos) + 0.5 * np.array(hdg) + 1e-3 * tv, rtol=1e-12)


def test_chattering_costs_more_than_smooth_control():
    """The paper's tuned V gains chatter at the Nyquist rate in this plant: the TV term sees it."""
    sc = simulate.make_scenario("v")
    chatter = load_gains_file(config_path("gains", "v_spsma.yaml"))
    space = load_bounds(base=chatter)
    f = GainFitness(sc, space, seeds=(1,), horizon=4.0, weights={"heading": 0.0})
    f_no_tv = GainFitness(sc, space, seeds=(1,), horizon=4.0, weights={"heading": 0.0, "control_tv": 0.0})
    x = np.array([space.vector(*chatter), space.vector(*load_gains_file(config_path("gains", "v_sma.yaml")))])
    tv_cost = f(x) - f_no_tv(x)
    assert tv_cost[0] > 5 * tv_cost[1]


def test_diverging_particle_gets_a_finite_penalty_and_the_swarm_carries_on(space):
    # Start heading 0.5 rad away from the path and call 25 cm off the path "left the path": a
    # particle with almost no angular gain leaves, the paper's gains do not.
    sc = simulate.make_scenario("u", sim={"diverge_distance": 0.25, "initial_heading": 0.5})
    f = GainFitness(sc, space, seeds=(1,), horizon=2.0)
    weak = space.vector(*SMA)
    for name, value in (("angular.k1", 1.0), ("angular.k2", 1.0), ("angular.b0", 60.0)):
        weak[space.names.index(name)] = value
    x = np.vstack([space.vector(*SMA), weak])
    J = f(x)
    assert np.all(np.isfinite(J))
    assert J[0] < f.worst_on_path() < f.penalty < J[1] <= 2 * f.penalty
    assert J[1] == pytest.approx(f.single(weak))
    seen = []
    res = optimise(f, space.bounds, particles=4, iterations=3, seed=0, init=x,
                   callback=lambda st: seen.append(st.fitness.copy()))
    assert res.iterations == 3 and not res.stopped_early
    assert seen[0][1] > f.penalty          # the diverging particle was scored, not fatal
    assert res.best_fitness < f.penalty     # and the swarm kept the good ones
    assert np.all(np.isfinite(np.concatenate(seen)))


def test_penalty_ranks_late_divergence_better(space, scenario):
    f = GainFitness(scenario, space, seeds=(1,), horizon=2.0)
    t = np.arange(200) * 0.01
    lat = np.full((200, 2), 0.1)
    lat[50:, 0] = 2.0     # leaves at 0.5 s
    lat[150:, 1] = np.nan  # lost at 1.5 s
    zeros = np.zeros((200, 2))
    series = dict(lateral=lat, longitudinal=zeros, heading=zeros, u_left=zeros, u_right=zeros)
    J = f.score(simulate.SimResult(t=t, series=series, done=np.zeros(2, bool), diverged=np.ones(2, bool)))
    assert f.penalty < J[1] < J[0] <= 2 * f.penalty


# --- the swarm over the fitness ----------------------------------------------------------------

def test_tuning_is_reproducible_from_its_seed_and_respects_bounds(space, scenario):
    f = GainFitness(scenario, space, seeds=(1,), horizon=1.0)
    seen = []

    def run(seed, record=False):
        cb = (lambda st: seen.append(st.positions)) if record else None
        return optimise(f, space.bounds, algorithm="spso", particles=5, iterations=3, seed=seed,
                        init=space.vector(*SMA), callback=cb)

    a, b, c = run(7, record=True), run(7), run(8)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.best_position, b.best_position)
    assert not np.array_equal(a.best_position, c.best_position)
    for pos in seen:
        assert np.all(pos >= space.bounds.lower) and np.all(pos <= space.bounds.upper)
    assert a.history[-1] <= f(space.vector(*SMA)[None, :])[0]  # never worse than the start


def test_interleaved_runs_equal_separate_runs(space, scenario):
    f = GainFitness(scenario, space, seeds=(1,), horizon=1.0)
    runs = [dict(bounds=space.bounds, algorithm=alg, particles=4, iterations=3, seed=s)
            for alg, s in (("pso", 1), ("spso", 1), ("spso", 2))]
    calls = []

    def evaluate(x):
        calls.append(x.shape[0])
        return f(x)

    together = optimise_interleaved(evaluate, runs)
    assert calls == [12, 12, 12]  # one stacked evaluation per iteration
    for r, res in zip(runs, together):
        alone = optimise(f, **r)
        np.testing.assert_allclose(res.history, alone.history, rtol=1e-12)
        np.testing.assert_allclose(res.best_position, alone.best_position, rtol=1e-12)


def test_interleaved_runs_propagate_errors():
    from crawler_sm_adrc.tuning import Bounds

    def bad(x):
        raise RuntimeError("simulator broke")

    runs = [dict(bounds=Bounds([0.0], [1.0]), particles=2, iterations=2, seed=s) for s in (1, 2)]
    with pytest.raises(RuntimeError, match="simulator broke"):
        optimise_interleaved(bad, runs)


def test_weights_validated():
    with pytest.raises(ParameterError, match="control_tv"):
        GainFitness(simulate.make_scenario("u"), GainSpace({"angular": {"k1": [1.0, 2.0]}}),
                    weights={"control_tv": -1.0})
    assert dataclasses.asdict(FitnessWeights()) == {"objective": "position", "heading": 0.1, "control_tv": 2e-4,
                                                   "penalty": 1e4}


# --- the objective: position (the paper's) or lateral ------------------------------------------

def _known_run(lateral, longitudinal, t_end=2.0, steps=201):
    """A result whose errors are constant: ITAE of a constant e over [0, T] is |e| T^2 / 2,
    exactly by the trapezoid rule (t |e| is linear)."""
    t = np.linspace(0.0, t_end, steps)
    full = lambda v: np.full((steps, 1), float(v))  # noqa: E731
    series = dict(lateral=full(lateral), longitudinal=full(longitudinal), heading=full(0.0),
                  u_left=full(0.0), u_right=full(0.0))
    return simulate.SimResult(t=t, series=series, done=np.zeros(1, bool), diverged=np.zeros(1, bool))


def test_lateral_objective_scores_the_cross_track_error_alone(space, scenario):
    res = _known_run(lateral=-0.03, longitudinal=0.4)
    lateral = GainFitness(scenario, space, horizon=2.0, weights={"objective": "lateral"})
    position = GainFitness(scenario, space, horizon=2.0)
    assert lateral.score(res)[0] == pytest.approx(0.03 * 2.0 ** 2 / 2, rel=1e-12)
    assert position.score(res)[0] == pytest.approx(np.hypot(0.03, 0.4) * 2.0 ** 2 / 2, rel=1e-12)
    assert "ITAE(lateral error)" in lateral.describe() and "ITAE(position error)" in position.describe()
    # still above every on-path run when off the path
    assert lateral.penalty > lateral.worst_on_path() > 0


@pytest.mark.parametrize("engine", ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not compiled.AVAILABLE, reason="numba (the fast extra) not installed"))])
def test_default_objective_is_the_position_error_unchanged(space, scenario, engine):
    """The default scores exactly as before the objective existed: bitwise the ITAE of
    hypot(lateral, longitudinal) plus the weighted terms, on either engine (the scoring reads
    the simulation's series, whichever engine made them)."""
    from crawler_sm_adrc.tuning.fitness import SCORED_SERIES, _trapezoid_itae

    x = particles(space, 3, seed=7)
    make = lambda **w: GainFitness(scenario, space, seeds=(2,), horizon=2.0, engine=engine, **w)  # noqa: E731
    default, named, lat = make(), make(weights={"objective": "position"}), make(weights={"objective": "lateral"})
    assert FitnessWeights().objective == "position" and default.penalty == named.penalty
    lin, ang = space.arrays(x)
    res = simulate.run_batch(default.scenario, lin, ang, 3, terrain_seed=2, sensor_seed=2, record=SCORED_SERIES,
                             engine=engine)
    s, t = res.series, res.t
    u_v, u_w = 0.5 * (s["u_right"] + s["u_left"]), 0.5 * (s["u_right"] - s["u_left"])
    tv = np.sum(np.abs(np.diff(u_v, axis=0)), axis=0) + np.sum(np.abs(np.diff(u_w, axis=0)), axis=0)
    w = FitnessWeights()
    before = (_trapezoid_itae(t, np.hypot(s["lateral"], s["longitudinal"]))
              + w.heading * _trapezoid_itae(t, s["heading"]) + w.control_tv * tv)
    np.testing.assert_array_equal(default(x), before)
    np.testing.assert_array_equal(named(x), before)
    cross_track = (_trapezoid_itae(t, s["lateral"]) + w.heading * _trapezoid_itae(t, s["heading"])
                   + w.control_tv * tv)
    np.testing.assert_allclose(lat(x), cross_track, rtol=1e-12)
    assert np.all(lat(x) < default(x))    # |lateral| <= the position error, and the 0.5 m/s start


def test_unknown_objective_is_refused_naming_the_choices(space, scenario):
    with pytest.raises(ParameterError, match=r"'objective' must be one of \['position', 'lateral'\], got 'along'"):
        GainFitness(scenario, space, weights={"objective": "along"})
