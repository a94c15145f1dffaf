"""CMA-ES over the same box, start and outputs as the swarm: ``optimise_cmaes`` (``--algorithm cmaes``).

The covariance matrix adaptation evolution strategy (Hansen) through the ``cmaes`` library (the
``cmaes`` extra). It searches the box normalised to [0, 1] in every dimension (the gains' ranges
differ by orders of magnitude; CMA-ES's one step size needs commensurate axes), starts its mean
at the start particle (or the box's centre), with step size ``sigma0`` of the unit box; a
generation of ``particles`` candidates is one batched evaluation, as a swarm iteration is, and the
callback sees the same :class:`~.swarm.State` (no velocities or coefficients: zeros and None).

No early stopping: CMA-ES ranks a whole generation, and its update (the library's weights are
active: negative for the worse half) uses every candidate's rank, so no candidate's value can be
cut short without changing the run; even with positive weights only, a candidate's rank against
the mu best is known only once the generation has finished, as no upper bound of a running
fitness exists.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from .swarm import Bounds, Result, State, _count, _initial_points, evaluate_swarm

#: The start's step size, as a fraction of the normalised box (each axis 0..1).
SIGMA0 = 0.3
NAME = "cmaes"


def optimise_cmaes(objective: Callable[[np.ndarray], np.ndarray] | None, bounds: Bounds, *,
                   particles: int = 40, iterations: int = 200, seed: int | None = None,
                   init: Sequence[float] | np.ndarray | None = None,
                   callback: Callable[[State], Any] | None = None,
                   evaluate: Callable[[np.ndarray], np.ndarray] | None = None,
                   target: float | None = None, penalty: float = 1e300,
                   sigma0: float = SIGMA0) -> Result:
    """Minimise ``objective`` over ``bounds`` by CMA-ES: ``particles`` candidates per generation,
    ``iterations`` generations; the arguments and the Result as :func:`.swarm.optimise` (init: its
    first point is the start mean)."""
    try:
        import cmaes
    except ImportError as exc:
        raise ImportError("--algorithm cmaes needs the cmaes library: pip install "
                          "'crawler_sm_adrc[cmaes]'") from exc
    p, n = _count("particles", particles), _count("iterations", iterations)
    if p < 2:
        raise ValueError("CMA-ES needs at least 2 candidates per generation")
    if not isinstance(bounds, Bounds):
        raise ValueError(f"bounds must be a Bounds, got {type(bounds).__name__}")
    fn = evaluate if evaluate is not None else objective
    if not callable(fn):
        raise ValueError("objective must be callable (or give a callable 'evaluate')")
    if not (isinstance(sigma0, (int, float)) and 0.0 < sigma0 <= 1.0):
        raise ValueError(f"sigma0 must be in (0, 1], got {sigma0!r}")
    start = _initial_points(init, bounds, p)
    if seed is None:
        seed = int(np.random.SeedSequence().entropy)
    elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    lo, span, d = bounds.lower, bounds.span, bounds.dim
    mean = np.full(d, 0.5) if start is None else np.clip((start[0] - lo) / span, 0.0, 1.0)
    unit = np.column_stack((np.zeros(d), np.ones(d)))
    es = cmaes.CMA(mean=mean, sigma=float(sigma0), bounds=unit, seed=int(seed) % 2**32,
                   population_size=p)
    best_x, best_f = None, np.inf
    history = np.empty(n)
    evaluations = penalised = 0
    reason, k = "iterations", 0
    for k in range(1, n + 1):
        z = np.array([es.ask() for _ in range(p)])
        x = np.clip(lo + z * span, lo, bounds.upper)
        fit, bad = evaluate_swarm(fn, x, penalty)
        evaluations += p
        penalised += bad
        es.tell(list(zip(z, fit)))
        i = int(np.argmin(fit))
        if fit[i] < best_f:
            best_x, best_f = x[i].copy(), float(fit[i])
        history[k - 1] = best_f
        if callback is not None:
            state = State(k, n, best_f, best_x.copy(), history[:k].copy(), x.copy(),
                          np.zeros_like(x), fit.copy(), None, evaluations, penalised)
            if callback(state):
                reason = "callback"
                break
        if target is not None and best_f <= target:
            reason = "target"
            break
    return Result(best_position=best_x, best_fitness=best_f, history=history[:k].copy(),
                  evaluations=evaluations, iterations=k, stopped_early=reason != "iterations",
                  reason=reason, penalised=penalised, seed=int(seed), algorithm=NAME)
