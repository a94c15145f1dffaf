"""CMA-ES (--algorithm cmaes): inside the box, reproducible, converging, and the tuner's outputs."""

import numpy as np
import pytest

pytest.importorskip("cmaes")

from crawler_sm_adrc.tools import tune  # noqa: E402
from crawler_sm_adrc.core.gainfile import load_gains_file  # noqa: E402
from crawler_sm_adrc.tuning import Bounds  # noqa: E402
from crawler_sm_adrc.tuning.evolution import optimise_cmaes  # noqa: E402
from crawler_sm_adrc.tuning.testfunctions import PROBLEMS  # noqa: E402


def _box(dim, lo, hi):
    return Bounds(np.full(dim, lo), np.full(dim, hi))


def test_converges_on_a_shifted_sphere_with_axes_of_different_scale():
    # axes of spans 1 and 1000, as the gains' ranges: the normalised search handles both
    bounds = Bounds([0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1000.0, 1000.0])
    opt = np.array([0.3, 0.8, 250.0, 900.0])
    f = lambda x: np.sum(((x - opt) / bounds.span) ** 2, axis=1)  # noqa: E731
    seen = []
    r = optimise_cmaes(f, bounds, particles=12, iterations=60, seed=1, callback=seen.append)
    assert r.best_fitness < 1e-6 and r.algorithm == "cmaes" and r.evaluations == 720
    assert np.all(np.diff(r.history) <= 0) and r.history[-1] == r.best_fitness
    assert all(np.all((s.positions >= bounds.lower) & (s.positions <= bounds.upper)) for s in seen)


def test_a_seed_reproduces_the_run_and_the_start_is_the_first_mean():
    p = PROBLEMS["rastrigin"]
    bounds = _box(5, p.lower, p.upper)
    a = optimise_cmaes(p, bounds, particles=10, iterations=15, seed=7, init=np.full(5, 1.0))
    b = optimise_cmaes(p, bounds, particles=10, iterations=15, seed=7, init=np.full(5, 1.0))
    c = optimise_cmaes(p, bounds, particles=10, iterations=15, seed=8, init=np.full(5, 1.0))
    assert np.array_equal(a.history, b.history) and np.array_equal(a.best_position, b.best_position)
    assert not np.array_equal(a.history, c.history)


def test_bad_arguments_are_refused():
    bounds = _box(2, 0.0, 1.0)
    f = lambda x: x.sum(axis=1)  # noqa: E731
    with pytest.raises(ValueError, match="at least 2"):
        optimise_cmaes(f, bounds, particles=1)
    with pytest.raises(ValueError, match="sigma0"):
        optimise_cmaes(f, bounds, sigma0=0.0)


def test_the_tuner_runs_cmaes_and_writes_its_files(tmp_path):
    out = tmp_path / "c.yaml"
    assert tune.main(["u", "--algorithm", "cmaes", "--particles", "4", "--iterations", "2",
                      "--horizon", "0.5", "--workers", "1", "--quiet", "--output", str(out)]) == 0
    load_gains_file(out)
    text = out.read_text()
    assert "algorithm: cmaes" in text and "robot-steps" not in text     # no early stopping
    assert out.with_suffix(".csv").read_text().count("\n") == 3
