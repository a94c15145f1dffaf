"""The controller's fitness: a closed-loop run of the simulator per particle, scored by ITAE.

A particle is a vector of SM-ADRC gains (:class:`GainSpace` says which gain of which channel each
dimension is; the gains it does not tune come from a base pair of ``ChannelGains``). Its fitness
(lower is better), over a fixed horizon ``T`` from the paper's start (at rest, 20 cm left of the
path), on the true pose, is::

    J = ∫ t |e| dt  +  w_θ ∫ t |e_θ| dt  +  w_u (TV(u_v) + TV(u_ω))        (ITAE, paper §4)

    e     = e_pos = hypot(lateral, longitudinal)   (objective 'position', the default: the
            paper's "position error", Tables 4/6), or e = lateral (objective 'lateral': the
            cross-track error alone, what keeps a field robot on its line; the along-track
            error then counts only through the heading and command terms)
    e_θ   = heading error;  TV(u) = Σ_k |u_k − u_{k−1}|, the total variation of each channel's
            command (u_v = (u_r + u_l)/2, u_ω = (u_r − u_l)/2), which penalises chattering

Every term is non-negative and only grows along the horizon: the exact early stopping of
:mod:`.early` relies on it (a term added to J must be >= 0 so the running sum stays a lower bound).

and, with several terrain seeds, the mean of J over them. A run that leaves the path (|lateral|
past the simulator's ``diverge_distance``, or non-finite) scores ``penalty · (2 − t_div / T)``:
finite, above every run that stays on the path, and lower the longer the run survived.

The whole swarm is one batched simulation (:func:`simulate.run_batch`, arrays over particles);
a batch of N equals N single runs (:meth:`GainFitness.single`) to rounding, and the rows are
independent, so a swarm can be split into chunks over processes (:class:`ChunkedPoolEvaluator`
with :meth:`GainFitness.terms`: one task per seed and chunk).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FilePath
from typing import Any, Mapping, Sequence

import numpy as np

from ..core import params as param_specs
from ..core import simulate
from ..core.kinematics import channel_commands
from ..core.metrics import itae_areas
from ..core.params import ParameterError, as_dict, load_yaml, positive, spec, validate
from ..core.resources import config_path
from ..core.smadrc import GAIN_NAMES, ChannelGains
from ..interfaces import CHANNELS
from .swarm import Bounds

_FIELDS = {f.name: f for f in dataclasses.fields(ChannelGains)}
#: Curvature above which a path sample counts as part of a turn (1/m; radius below 5 m).
TURN_CURVATURE = 0.2
#: The automatic horizon runs this long past the reference point's exit from the last turn (s).
TURN_SETTLE = 2.0
#: The horizon must end before the reference point is this close to the path's end (m): then no
#: robot finishes inside the horizon, and a batch (which keeps every robot running) equals
#: single runs (which stop at the goal).
END_MARGIN = 0.5


#: The series :meth:`GainFitness.score` reads (a batch records only these).
SCORED_SERIES = ("lateral", "longitudinal", "heading", "u_left", "u_right")


def default_bounds_file() -> FilePath:
    return config_path("tuning", "bounds.yaml")


# ------------------------------------------------------------------------------- gain space

class GainSpace:
    """Which gains are tuned, their box, and the conversion vector <-> (linear, angular) gains.

    ``ranges``: ``{channel: {gain: (low, high)}}`` (channels 'linear', 'angular'; gains any
    :data:`GAIN_NAMES`). Dimension names are ``'linear.k1'`` etc., in the order given.
    ``base``: the (linear, angular) gains every untuned field takes (default: ChannelGains()).
    """

    def __init__(self, ranges: Mapping[str, Mapping[str, Sequence[float]]],
                 base: tuple[ChannelGains, ChannelGains] | None = None, *, where: str = "bounds"):
        if not isinstance(ranges, Mapping) or not ranges:
            raise ParameterError(f"{where}: expected a mapping 'linear'/'angular' -> gain -> [low, high]")
        problems, dims = [], []
        for ch, gains in ranges.items():
            if ch not in CHANNELS:
                problems.append(f"unknown channel '{ch}' (expected {list(CHANNELS)})")
                continue
            if not isinstance(gains, Mapping) or not gains:
                problems.append(f"'{ch}' must map gain names to [low, high]")
                continue
            for name, pair in gains.items():
                label = f"'{ch}.{name}'"
                if name not in GAIN_NAMES:
                    problems.append(f"{label}: unknown gain (expected one of {list(GAIN_NAMES)})")
                    continue
                if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in pair)):
                    problems.append(f"{label}: expected [low, high] (two numbers), got {pair!r}")
                    continue
                lo, hi = float(pair[0]), float(pair[1])
                if not lo < hi:  # also refuses NaN
                    problems.append(f"{label}: low {lo} must be < high {hi}")
                    continue
                for end, value in (("low", lo), ("high", hi)):
                    # each end must itself be a valid gain (k > 0, 0 < gamma < 1, ...)
                    _, problem = param_specs.check_field(_FIELDS[name], value)
                    if problem:
                        problems.append(f"{label}: {end} {problem}")
                dims.append((ch, name, lo, hi))
        if problems:
            raise ParameterError(f"{where}: " + "; ".join(problems))
        base = base if base is not None else (ChannelGains(), ChannelGains())
        if len(base) != 2 or not all(isinstance(g, ChannelGains) for g in base):
            raise ValueError("GainSpace: base must be a (linear, angular) pair of ChannelGains")
        for ch, g in zip(CHANNELS, base):
            # the one cross-field rule of ChannelGains (alpha2 <= alpha1) must hold in the whole box
            box = {name: (lo, hi) for c, name, lo, hi in dims if c == ch}
            a1 = box.get("alpha1", (g.alpha1, g.alpha1))[0]
            a2 = box.get("alpha2", (g.alpha2, g.alpha2))[1]
            if a2 > a1:
                raise ParameterError(f"{where}: '{ch}': the box allows alpha2 {a2} > alpha1 {a1}")
        self.dims = tuple((ch, name) for ch, name, _, _ in dims)
        self.names = tuple(f"{ch}.{name}" for ch, name in self.dims)
        self.bounds = Bounds([d[2] for d in dims], [d[3] for d in dims], names=self.names)
        self.base = tuple(base)
        self.where = where

    @property
    def dim(self) -> int:
        return len(self.dims)

    def with_base(self, linear: ChannelGains, angular: ChannelGains) -> "GainSpace":
        """The same box, with other gains for the untuned fields."""
        return GainSpace(self.ranges(), (linear, angular), where=self.where)

    def ranges(self) -> dict[str, dict[str, list[float]]]:
        out: dict[str, dict[str, list[float]]] = {}
        for (ch, name), lo, hi in zip(self.dims, self.bounds.lower, self.bounds.upper):
            out.setdefault(ch, {})[name] = [float(lo), float(hi)]
        return out

    def vector(self, linear: ChannelGains, angular: ChannelGains) -> np.ndarray:
        """The particle (D,) of a gain pair (its tuned fields, in dimension order)."""
        pair = dict(zip(CHANNELS, (linear, angular)))
        return np.array([getattr(pair[ch], name) for ch, name in self.dims], dtype=float)

    def gains(self, x) -> tuple[ChannelGains, ChannelGains]:
        """(linear, angular) ChannelGains of one particle (D,): validated."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.dim,):
            raise ValueError(f"a particle has {self.dim} values ({', '.join(self.names)}), got shape {x.shape}")
        values = {ch: as_dict(g) for ch, g in zip(CHANNELS, self.base)}
        for (ch, name), v in zip(self.dims, x):
            values[ch][name] = float(v)
        return ChannelGains(**values["linear"]), ChannelGains(**values["angular"])

    def arrays(self, X) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The batched gains {field: (P,)} of both channels for particles X (P, D)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"particles must have shape (P, {self.dim}), got {X.shape}")
        p = X.shape[0]
        out = {ch: {k: np.full(p, float(v)) for k, v in as_dict(g).items()}
               for ch, g in zip(CHANNELS, self.base)}
        for j, (ch, name) in enumerate(self.dims):
            out[ch][name] = X[:, j].copy()
        return out["linear"], out["angular"]


def load_bounds(path: str | FilePath | None = None,
                base: tuple[ChannelGains, ChannelGains] | None = None) -> GainSpace:
    """A :class:`GainSpace` from a bounds YAML (default ``config/tuning/bounds.yaml``)::

        linear:  {k1: [1, 400], b0: [0.0333, 60], ...}
        angular: {k1: [1, 400], ...}
    """
    path = FilePath(path) if path is not None else default_bounds_file()
    doc = load_yaml(path)
    return GainSpace(doc if doc is not None else {}, base, where=f"bounds file '{path}'")


# ---------------------------------------------------------------------------------- fitness

#: The tracking errors a fitness can integrate (:attr:`FitnessWeights.objective`).
OBJECTIVES = ("position", "lateral")


@dataclasses.dataclass(frozen=True)
class FitnessWeights:
    """The tracking error the fitness integrates, and the weights of the terms beside its ITAE (m·s²)."""

    objective: str = spec("position", choices=OBJECTIVES, doc="the error whose ITAE is the fitness: "
                          "position, hypot(lateral, longitudinal) (the paper's), or lateral, the "
                          "cross-track error alone")
    heading: float = spec(0.1, unit="m/rad", lo=0.0, doc="weight of the heading error's ITAE: "
                          "0.1 counts a 0.1 rad heading error like a 1 cm position error")
    control_tv: float = spec(2e-4, unit="m*s^2/V", lo=0.0, doc="weight of the total variation of "
                             "the two channel commands (chattering; per m/s in speed mode): ±48 V "
                             "at the Nyquist rate for 18 s costs ~35, noise-driven jitter of a good "
                             "controller ~1 (its position ITAE ~2.5)")
    penalty: float = positive(1e4, doc="score of a run that left the path (times 1 to 2: earlier "
                              "is worse); raised automatically above the worst on-path score")


ENGINES = ("auto", "numpy", "compiled")


def resolve_engine(engine: str) -> str:
    """'numpy' or 'compiled' for an engine name ('auto': compiled where numba is installed)."""
    from ..core import compiled

    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    if engine == "auto":
        return "compiled" if compiled.AVAILABLE else "numpy"
    if engine == "compiled" and not compiled.AVAILABLE:
        raise ParameterError("engine 'compiled' needs numba: pip install 'crawler_sm_adrc[fast]' "
                             "(or use --engine numpy)")
    return engine


def turn_horizon(path, v0: float) -> float:
    """Automatic horizon (s): the reference point (moving at v0) leaves the last turn + 2 s,
    but ends before it is ``END_MARGIN`` from the path's end (the whole path if it has no turn)."""
    cap = (path.length - END_MARGIN) / v0
    kappa = np.abs(np.asarray(path.kappa, dtype=float))
    turning = np.flatnonzero(kappa > TURN_CURVATURE)
    if turning.size == 0:
        return cap
    return min(float(np.asarray(path.s)[turning[-1]]) / v0 + TURN_SETTLE, cap)


def _trapezoid_itae(t, e):
    """∫ (t − t0) |e| dt along axis 0 per column (:func:`metrics.itae_areas`, summed in time order)."""
    return np.sum(itae_areas(t, e), axis=0)


def _mean_in_order(parts: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of per-seed fitness arrays, summed in the listed order (the pool joins the same way)."""
    total = np.asarray(parts[0], dtype=float)
    for f in parts[1:]:
        total = total + f
    return total / len(parts)


class GainFitness:
    """Fitness of a swarm of gain vectors: callable (P, D) -> (P,), picklable, rows independent.

    scenario: a :class:`simulate.Scenario` (its ``sim.t_max`` is replaced by the horizon).
    space: the :class:`GainSpace` of the particles. seeds: terrain seeds (each also the sensor
    seed), the fitness is the mean over them. horizon: seconds, or 'auto' (:func:`turn_horizon`).
    engine: how the swarm's controller runs, 'numpy', 'compiled' (numba, the ``fast`` extra:
    :mod:`core.compiled`) or 'auto' (compiled where numba is installed).
    """

    def __init__(self, scenario: simulate.Scenario, space: GainSpace, *, seeds: Sequence[int] = (1,),
                 horizon: float | str = "auto", weights: FitnessWeights | Mapping[str, Any] | None = None,
                 engine: str = "auto"):
        if not isinstance(scenario, simulate.Scenario):
            raise ValueError(f"scenario must be a simulate.Scenario, got {type(scenario).__name__}")
        if not isinstance(space, GainSpace):
            raise ValueError(f"space must be a GainSpace, got {type(space).__name__}")
        seeds = tuple(seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in seeds):
            raise ParameterError(f"terrain seeds must be a non-empty list of non-negative integers, got {list(seeds)}")
        if weights is None:
            weights = FitnessWeights()
        elif not isinstance(weights, FitnessWeights):
            weights = validate(FitnessWeights, weights, where="fitness weights")
        v0 = scenario.guidance.v0
        cap = (scenario.path.length - END_MARGIN) / v0
        if horizon == "auto":
            horizon = turn_horizon(scenario.path, v0)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, float)) or not math.isfinite(horizon):
            raise ParameterError(f"horizon must be a number of seconds or 'auto', got {horizon!r}")
        dt = scenario.controller.dt
        if not 10 * dt <= horizon <= cap + 1e-9:
            raise ParameterError(
                f"horizon {horizon:g} s must be between {10 * dt:g} s and {cap:.2f} s, when the "
                f"reference point is {END_MARGIN} m from the path's end (a robot that finishes "
                "stops a single run but not a batch)")
        # The batched observer takes max(beta1) * dt sub-steps over the whole batch: a particle's
        # result would depend on its batch-mates unless every beta1 keeps to the minimum count.
        limit = scenario.controller.observer_substeps / dt
        for (ch, name), hi in zip(space.dims, space.bounds.upper):
            if name == "beta1" and hi > limit + 1e-9:
                raise ParameterError(
                    f"{space.where}: '{ch}.beta1' high {hi:g} exceeds observer_substeps / dt = "
                    f"{limit:g}: above it the observer's sub-steps depend on the whole batch")
        for ch, g in zip(CHANNELS, space.base):
            if g.beta1 > limit + 1e-9 and (ch, "beta1") not in space.dims:
                raise ParameterError(f"base {ch}.beta1 {g.beta1:g} exceeds observer_substeps / dt = {limit:g}")
        self.engine = resolve_engine(engine)
        self.space = space
        self.seeds = tuple(int(s) for s in seeds)
        self.horizon = float(horizon)
        self.weights = weights
        self.scenario = dataclasses.replace(scenario, sim=dataclasses.replace(scenario.sim, t_max=self.horizon))
        self.penalty = max(weights.penalty, 10.0 * self.worst_on_path())

    def worst_on_path(self) -> float:
        """An upper bound of J for a run that stays on the path over the horizon."""
        sc, T, w = self.scenario, self.horizon, self.weights
        steps = round(T / sc.controller.dt)
        e_max = (sc.sim.diverge_distance if w.objective == "lateral"
                 else math.hypot(sc.sim.diverge_distance, sc.guidance.v0 * T + sc.sim.initial_offset))
        return 0.5 * T * T * (e_max + w.heading * math.pi) + w.control_tv * 4.0 * sc.controller.limit * steps

    def describe(self) -> str:
        w = self.weights
        return (f"J = ITAE({w.objective} error) + {w.heading:g} m/rad * ITAE(heading error) + "
                f"{w.control_tv:g} * (TV(u_v) + TV(u_w)), true pose, horizon {self.horizon:.2f} s, "
                f"mean over terrain seeds {list(self.seeds)}; off the path: {self.penalty:.3g} * (2 - t/T)")

    def terms(self) -> list["GainFitness"]:
        """One fitness per seed (their mean, in this order, is this fitness): the pool's tasks."""
        if len(self.seeds) == 1:
            return [self]
        out = []
        for s in self.seeds:
            f = object.__new__(GainFitness)
            f.__dict__.update(self.__dict__, seeds=(s,))
            out.append(f)
        return out

    # -- scoring (batched (steps, N) or single (steps,))
    def score(self, res: simulate.SimResult) -> np.ndarray:
        """J per robot of one simulation result (a batch, or a single run as one robot)."""
        s = res.series
        cols = lambda key: np.asarray(s[key], dtype=float).reshape(len(res.t), -1)  # noqa: E731
        lat, lon, hdg = cols("lateral"), cols("longitudinal"), cols("heading")
        u_l, u_r = cols("u_left"), cols("u_right")
        t = np.asarray(res.t, dtype=float)
        n = lat.shape[1]
        diverged = np.asarray(res.diverged, dtype=bool).reshape(n)
        with np.errstate(all="ignore"):
            off = ~np.isfinite(lat) | (np.abs(lat) > self.scenario.sim.diverge_distance)
            first = np.where(off.any(axis=0), np.argmax(off, axis=0), len(t) - 1)
            t_div = t[first] if len(t) else np.zeros(n)
            w = self.weights
            J = np.full(n, np.nan)
            if len(t) >= 2:
                u_v, u_w = channel_commands(u_l, u_r)                  # eq. 10
                tv = np.sum(np.abs(np.diff(u_v, axis=0)), axis=0) + np.sum(np.abs(np.diff(u_w, axis=0)), axis=0)
                e = lat if w.objective == "lateral" else np.hypot(lat, lon)
                J = (_trapezoid_itae(t, e) + w.heading * _trapezoid_itae(t, hdg)
                     + w.control_tv * tv)
            out = np.where(diverged | off.any(axis=0), self.penalty * (2.0 - t_div / self.horizon), J)
        return np.where(np.isfinite(out), out, 2.0 * self.penalty)

    def __call__(self, X, stop=None) -> np.ndarray:
        """J of every particle of X (P, D). ``stop``: the early-stopping hook of each seed's batch
        (:func:`simulate.run_batch`; :mod:`.early` gives it for one term, a single seed)."""
        X = np.asarray(X, dtype=float)
        linear, angular = self.space.arrays(X)
        if X.shape[0] == 0:
            return np.zeros(0)
        parts = []
        for seed in self.seeds:
            res = simulate.run_batch(self.scenario, linear, angular, X.shape[0],
                                     terrain_seed=seed, sensor_seed=seed, record=SCORED_SERIES,
                                     engine=self.engine, stop=stop)
            parts.append(self.score(res))
        return _mean_in_order(parts)

    def combine(self, parts: Sequence[np.ndarray]) -> np.ndarray:
        """The fitness from the terms' arrays (:meth:`terms` order): their mean."""
        return _mean_in_order(parts)

    def bounded(self, X, threshold):
        """The fitness of X under exact early stopping against ``threshold`` (P,), the particles'
        personal bests: an :class:`.early.Evaluation` (a value above its threshold may be a lower
        bound; every other value is the one of ``self(X)``, bitwise)."""
        from .early import bounded

        return bounded(self, X, threshold)

    def single(self, x, seed: int | None = None) -> float:
        """J of one particle by single-robot runs (floats): the reference the batch must equal."""
        linear, angular = self.space.gains(x)
        parts = []
        for s in (self.seeds if seed is None else (int(seed),)):
            res = simulate.run(self.scenario, linear, angular, terrain_seed=s, sensor_seed=s)
            parts.append(self.score(res))
        return float(_mean_in_order(parts)[0])
