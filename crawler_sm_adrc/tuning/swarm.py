"""The swarm loop (paper eq. 42, Algorithm 1): one implementation for every coefficient strategy.

Everything is an array over the swarm: positions and velocities are (P, D), the objective is
called once per iteration with all P positions and returns P fitness values (lower is better).
The coefficient strategy (:mod:`.strategies`) decides w, c1, c2 per particle; the loop does the
rest: evaluation, personal and global bests, the velocity and position update, the bounds.
"""

from __future__ import annotations

import dataclasses
import signal
from typing import Any, Callable, Sequence

import numpy as np

from ..core.params import ParameterError
from .strategies import Coefficients, make_strategy

#: Velocity limit per dimension when Bounds is given none: this fraction of the span.
V_MAX_FRACTION = 0.2
#: What a non-finite fitness (NaN, +inf, -inf) is replaced by.
PENALTY = 1e300


def _as_vector(name: str, value, dim: int | None) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 0 and dim is not None:
        arr = np.full(dim, float(arr))
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(f"Bounds: '{name}' must be a non-empty 1-D sequence, got shape {arr.shape}")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Bounds:
    """Search box and velocity limits, per dimension.

    ``v_max`` is the largest |velocity| per dimension (a scalar applies to all); None means
    ``V_MAX_FRACTION`` (0.2) of each span. ``names`` (optional) label the dimensions in errors.
    """

    lower: np.ndarray
    upper: np.ndarray
    v_max: np.ndarray | None = None
    names: tuple[str, ...] | None = None

    def __post_init__(self):
        lower = _as_vector("lower", self.lower, None)
        upper = _as_vector("upper", self.upper, None)
        if lower.shape != upper.shape:
            raise ParameterError(f"Bounds: 'lower' has {lower.size} dimensions, 'upper' {upper.size}")
        dim = lower.size
        names = None if self.names is None else tuple(str(n) for n in self.names)
        if names is not None and len(names) != dim:
            raise ParameterError(f"Bounds: {len(names)} names for {dim} dimensions")
        label = (lambda i: f"dimension {i} ('{names[i]}')") if names else (lambda i: f"dimension {i}")
        problems = []
        for i in range(dim):
            if not (np.isfinite(lower[i]) and np.isfinite(upper[i])):
                problems.append(f"{label(i)}: bounds must be finite, got [{lower[i]}, {upper[i]}]")
            elif not lower[i] < upper[i]:
                problems.append(f"{label(i)}: lower {lower[i]} must be < upper {upper[i]}")
        if problems:
            raise ParameterError("Bounds: " + "; ".join(problems))
        v_max = V_MAX_FRACTION * (upper - lower) if self.v_max is None else \
            _as_vector("v_max", self.v_max, dim)
        if v_max.shape != lower.shape:
            raise ParameterError(f"Bounds: 'v_max' has {v_max.size} dimensions, the bounds {dim}")
        for i in range(dim):
            if not (np.isfinite(v_max[i]) and v_max[i] > 0.0):
                problems.append(f"{label(i)}: v_max must be finite and > 0, got {v_max[i]}")
        if problems:
            raise ParameterError("Bounds: " + "; ".join(problems))
        for name, arr in (("lower", lower), ("upper", upper), ("v_max", v_max)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "names", names)

    @property
    def dim(self) -> int:
        return self.lower.size

    @property
    def span(self) -> np.ndarray:
        return self.upper - self.lower

    def label(self, i: int) -> str:
        return f"dimension {i} ('{self.names[i]}')" if self.names else f"dimension {i}"


@dataclasses.dataclass(frozen=True)
class State:
    """What the callback sees after iteration ``iteration`` (1-based) of ``iterations``.

    Arrays are copies. ``positions``/``fitness`` are the swarm just evaluated; ``coefficients``
    are the per-particle w, c1, c2 (and, for SPSO, s and swapped) for the next move.
    """

    iteration: int
    iterations: int
    best_fitness: float
    best_position: np.ndarray
    history: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    fitness: np.ndarray
    coefficients: Coefficients
    evaluations: int
    penalised: int
    #: With early stopping: which values of ``fitness`` are lower bounds (the particle's run was
    #: stopped once it could not beat its personal best), and the robot-steps simulated and
    #: those a full evaluation costs, this iteration. None without early stopping.
    lower_bound: np.ndarray | None = None
    robot_steps: int | None = None
    full_robot_steps: int | None = None

    @property
    def steps_saved(self) -> float | None:
        """The fraction of this iteration's robot-steps early stopping saved (None: not used)."""
        return saved_fraction(self.robot_steps, self.full_robot_steps)


@dataclasses.dataclass(frozen=True)
class Result:
    """Outcome of :func:`optimise`.

    ``history[k]`` is the best fitness after iteration k + 1; ``reason`` is 'iterations',
    'target' (best fitness reached ``target``) or 'callback' (the callback asked to stop);
    ``stopped_early`` is True unless all iterations ran. ``penalised`` counts non-finite fitness
    values replaced by the penalty. ``seed`` reproduces the run.
    """

    best_position: np.ndarray
    best_fitness: float
    history: np.ndarray
    evaluations: int
    iterations: int
    stopped_early: bool
    reason: str
    penalised: int
    seed: int
    algorithm: str
    #: With early stopping: robot-steps simulated and those of the same run without it.
    robot_steps: int | None = None
    full_robot_steps: int | None = None

    @property
    def steps_saved(self) -> float | None:
        """The fraction of the run's robot-steps early stopping saved (None: not used)."""
        return saved_fraction(self.robot_steps, self.full_robot_steps)


def saved_fraction(robot_steps: int | None, full_robot_steps: int | None) -> float | None:
    """1 - simulated / full robot-steps; None without early stopping (or nothing to run)."""
    if robot_steps is None or not full_robot_steps:
        return None
    return 1.0 - robot_steps / full_robot_steps


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"'{name}' must be a positive integer, got {value!r}")
    return int(value)


def _initial_points(init, bounds: Bounds, particles: int) -> np.ndarray | None:
    if init is None:
        return None
    pts = np.array(init, dtype=float)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != bounds.dim:
        raise ValueError(f"init must have shape ({bounds.dim},) or (M, {bounds.dim}), got {np.shape(init)}")
    if pts.shape[0] > particles:
        raise ValueError(f"init has {pts.shape[0]} points for only {particles} particles")
    for row in pts:
        for i in range(bounds.dim):
            if not bounds.lower[i] <= row[i] <= bounds.upper[i]:  # also refuses NaN
                raise ValueError(f"init: {bounds.label(i)} value {row[i]} is outside "
                                 f"[{bounds.lower[i]}, {bounds.upper[i]}]")
    return pts


def evaluate_swarm(fn: Callable, x: np.ndarray, penalty: float) -> tuple[np.ndarray, int]:
    """Fitness of the (P, D) positions, non-finite values replaced by ``penalty``; (fit, count)."""
    view = x.view()
    view.setflags(write=False)  # an objective must not move the swarm
    fit = np.asarray(fn(view), dtype=float)
    if fit.shape != (x.shape[0],):
        raise ValueError(f"the objective returned shape {fit.shape} for positions of shape "
                         f"{x.shape}; expected ({x.shape[0]},)")
    bad = ~np.isfinite(fit)
    n_bad = int(bad.sum())
    if n_bad:
        fit = np.where(bad, penalty, fit)
    return fit, n_bad


def advance(x, v, pbest, g, coeff: Coefficients, r1, r2, bounds: Bounds):
    """One velocity and position update (eq. 42) with the velocity and position limits.

    Velocities are clamped to ±v_max per dimension; a position past a wall is put on the wall and
    that velocity component set to zero, so the particle does not keep pushing outward.
    """
    w, c1, c2 = (np.asarray(c)[:, None] for c in coeff[:3])
    v = w * v + c1 * r1 * (pbest - x) + c2 * r2 * (g - x)  # eq. 42 (velocity)
    v = np.clip(v, -bounds.v_max, bounds.v_max)
    x = x + v  # eq. 42 (position)
    hit = (x < bounds.lower) | (x > bounds.upper)
    x = np.clip(x, bounds.lower, bounds.upper)
    v = np.where(hit, 0.0, v)
    return x, v


def optimise(objective: Callable[[np.ndarray], np.ndarray] | None, bounds: Bounds, *,
             algorithm: Any = "spso", particles: int = 40, iterations: int = 200,
             seed: int | None = None, init: Sequence[float] | np.ndarray | None = None,
             callback: Callable[[State], Any] | None = None,
             evaluate: Callable[[np.ndarray], np.ndarray] | None = None,
             target: float | None = None, penalty: float = PENALTY,
             early_stop: bool = False) -> Result:
    """Minimise ``objective`` over ``bounds`` with a particle swarm (Algorithm 1).

    objective: (P, D) positions -> (P,) fitness, lower is better. evaluate: replaces the direct
    call (e.g. a :class:`~.parallel.ChunkedPoolEvaluator`); objective may then be None.
    algorithm: 'spso', 'pso', 'pso-ldiw' or a strategy object. init: one point (D,) or M points
    (M, D) placed as the first particles. callback(state) is called after every iteration; a
    true return value stops the run, which then returns the best so far. target: stop once the
    best fitness is <= target. seed: the run is bitwise reproducible from it (None: a fresh seed,
    recorded in the result). early_stop: evaluate by ``(evaluate or objective).bounded(X,
    personal_bests)`` (an :class:`.early.Evaluation`): a particle's simulation stops once it
    cannot beat its personal best, which changes no comparison, so the gains, history and best
    fitness are bitwise those without it; the callback's ``state.lower_bound`` marks the values
    that are lower bounds.
    """
    strategy = make_strategy(algorithm)
    p = _count("particles", particles)
    n = _count("iterations", iterations)
    if not isinstance(bounds, Bounds):
        raise ValueError(f"bounds must be a Bounds, got {type(bounds).__name__}")
    fn = evaluate if evaluate is not None else objective
    if not callable(fn):
        raise ValueError("objective must be callable (or give a callable 'evaluate')")
    if early_stop and not callable(getattr(fn, "bounded", None)):
        raise ValueError("early_stop needs an objective with a bounded(X, threshold) method "
                         "(the gain fitness, its pool evaluators)")
    if callback is not None and not callable(callback):
        raise ValueError("callback must be callable")
    if not (isinstance(penalty, (int, float)) and np.isfinite(penalty)):
        raise ValueError(f"penalty must be a finite number, got {penalty!r}")
    if target is not None and not isinstance(target, (int, float)):
        raise ValueError(f"target must be a number or None, got {target!r}")
    start = _initial_points(init, bounds, p)
    if seed is None:
        seed = int(np.random.SeedSequence().entropy)
    elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or None, got {seed!r}")
    rng = np.random.default_rng(int(seed))

    d, lo, span = bounds.dim, bounds.lower, bounds.span
    x = np.clip(lo + rng.random((p, d)) * span, lo, bounds.upper)  # rounding may touch upper
    if start is not None:
        x[: start.shape[0]] = start
    v = (2.0 * rng.random((p, d)) - 1.0) * bounds.v_max
    pbest, pbest_f = x.copy(), np.full(p, np.inf)
    history = np.empty(n)
    evaluations = penalised = 0
    steps = full_steps = 0
    lower = None
    reason = "iterations"
    k = 0
    for k in range(1, n + 1):
        if early_stop:
            ev = fn.bounded(x.copy(), pbest_f.copy())
            fit, bad = evaluate_swarm(lambda _: ev.values, x, penalty)
            lower = np.asarray(ev.lower_bound, dtype=bool)
            steps, full_steps = steps + ev.robot_steps, full_steps + ev.full_robot_steps
        else:
            fit, bad = evaluate_swarm(fn, x, penalty)
        evaluations += p
        penalised += bad
        better = fit < pbest_f
        pbest[better], pbest_f[better] = x[better], fit[better]
        best = int(np.argmin(pbest_f))
        g = pbest[best].copy()
        history[k - 1] = pbest_f[best]
        coeff = strategy.coefficients(k, n, x, g, span, rng)
        if callback is not None:
            state = State(k, n, float(pbest_f[best]), g.copy(), history[:k].copy(), x.copy(),
                          v.copy(), fit.copy(), coeff, evaluations, penalised,
                          *((lower.copy(), ev.robot_steps, ev.full_robot_steps) if early_stop else ()))
            if callback(state):
                reason = "callback"
                break
        if target is not None and pbest_f[best] <= target:
            reason = "target"
            break
        if k == n:
            break
        r1, r2 = rng.random((p, d)), rng.random((p, d))
        x, v = advance(x, v, pbest, g, coeff, r1, r2, bounds)
    best = int(np.argmin(pbest_f))
    return Result(best_position=pbest[best].copy(), best_fitness=float(pbest_f[best]),
                  history=history[:k].copy(), evaluations=evaluations, iterations=k,
                  stopped_early=reason != "iterations", reason=reason, penalised=penalised,
                  seed=int(seed), algorithm=strategy.name,
                  robot_steps=steps if early_stop else None,
                  full_robot_steps=full_steps if early_stop else None)


class StopOnInterrupt:
    """A callback that asks the swarm to stop at the end of the iteration after Ctrl-C (SIGINT).

    Use as a context manager around :func:`optimise` (main thread only); it forwards each state
    to ``inner`` (if given) first. Outside the ``with`` block the signals behave as before.
    ``signals``: which signals stop the run (default SIGINT; the tools add SIGTERM, so a killed
    run also writes its best so far and shuts its worker pool down).
    """

    def __init__(self, inner: Callable[[State], Any] | None = None,
                 signals: Sequence[int] = (signal.SIGINT,)):
        self.inner = inner
        self.signals = tuple(signals)
        self.interrupted = False
        self.signal = None
        self._previous: dict = {}

    def _handler(self, signum, frame):
        self.interrupted = True
        self.signal = signum

    def __enter__(self):
        self._previous = {s: signal.signal(s, self._handler) for s in self.signals}
        return self

    def __exit__(self, *exc):
        for s, previous in self._previous.items():
            signal.signal(s, previous)
        return False

    def __call__(self, state: State) -> bool:
        stop = bool(self.inner(state)) if self.inner is not None else False
        return stop or self.interrupted
