"""Coefficient strategies of the swarm: how w, c1, c2 are chosen each iteration (paper eq. 43-45).

The swarm loop (:mod:`.swarm`) is the same for every algorithm; a strategy only answers "which
inertia and learning factors does each particle use for the next move". Two are provided:

- :class:`SPSO`, the paper's improved PSO: the similarity ``s`` of each particle to the global best
  (eq. 43) drives the inertia (eq. 44) and the sine-cosine learning factors (eq. 45);
- :class:`PSO`, the classic swarm: constant Clerc coefficients, or linearly decreasing inertia.

A strategy is any object with ``name`` and ``coefficients(k, n, x, g, span, rng)``.
The equation functions below work on floats and on arrays alike (``core.xp``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ..core import xp as _xp
from ..core.params import ParameterError, describe, spec


class Coefficients(NamedTuple):
    """Per-particle coefficients for the next velocity update, each of shape (P,).

    ``s`` (similarity) and ``swapped`` (sine/cosine roles exchanged) are None for classic PSO.
    """

    w: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    s: np.ndarray | None = None
    swapped: np.ndarray | None = None


def _check_ranges(instance) -> None:
    """Range-check every field of a strategy dataclass from its spec() metadata.

    A field whose default is None may be None (an optional setting).
    """
    problems = []
    for row in describe(type(instance)):
        value = getattr(instance, row["name"])
        if value is None and row["default"] is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            problems.append(f"'{row['name']}' must be a finite number, got {value!r}")
            continue
        lo, hi = row["lo"], row["hi"]
        if lo is not None and (value <= lo if row["lo_open"] else value < lo):
            problems.append(f"'{row['name']}' must be {'>' if row['lo_open'] else '>='} {lo}, got {value!r}")
        if hi is not None and (value >= hi if row["hi_open"] else value > hi):
            problems.append(f"'{row['name']}' must be {'<' if row['hi_open'] else '<='} {hi}, got {value!r}")
    if problems:
        raise ParameterError(f"{type(instance).__name__}: " + "; ".join(problems))


# --- the paper's equations --------------------------------------------------------------------

def similarity(d, d_min, d_max):
    """s of a particle at distance d from the global best: 1 near it, 0 beyond d_max (eq. 43)."""
    xp = _xp.namespace(d)
    return xp.where(d < d_min, 1.0, xp.where(d <= d_max, 1.0 - d / d_max, 0.0))  # eq. 43


def epsilon(k, n):
    """The iteration-dependent offset ε(k) = 0.5 (1 − k/N) (eq. 44; printed as δ(k))."""
    return 0.5 * (1.0 - k / n)  # eq. 44


def inertia(s, eps, w_max, w_min):
    """w = w_max − (w_max − w_min)(1 + tanh(s − ε))/2: similar particles slow down (eq. 44)."""
    xp = _xp.namespace(s)
    return w_max - (w_max - w_min) * (1.0 + xp.tanh(s - eps)) / 2.0  # eq. 44


def learning_factors(s, c1_min, c1_max, c2_min, c2_max):
    """Sine-cosine learning factors (eq. 45): c1 peaks at s = 1/2, c2 grows with s."""
    xp = _xp.namespace(s)
    c1 = c1_min + (c1_max - c1_min) * (1.0 + xp.sin(xp.pi * s)) / 2.0  # eq. 45
    c2 = c2_min + (c2_max - c2_min) * (1.0 + xp.cos(xp.pi * (1.0 - s))) / 2.0  # eq. 45
    return c1, c2


def normalised_distance(x, g, span):
    """Euclidean distance of each row of x to g after dividing every axis by its span."""
    return np.sqrt(np.sum(((x - g) / span) ** 2, axis=-1))


# --- strategies -------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SPSO:
    """The paper's improved PSO (eq. 43-45) with the open points made parameters.

    ``d_min`` and ``d_max`` are fractions of sqrt(D), the diagonal of the normalised search box.
    ``p_switch``: probability, per particle and iteration, that the sine and cosine forms of
    eq. 45 exchange roles (c1 takes the cosine form, c2 the sine form) -- the paper's
    "probabilistic switching", which it gives no formula for.
    """

    w_max: float = spec(0.9, doc="largest inertia weight (eq. 44)", lo=0.0, hi=2.0)
    w_min: float = spec(0.4, doc="smallest inertia weight (eq. 44)", lo=0.0, hi=2.0)
    c1_min: float = spec(0.5, doc="lower end of the individual learning factor (eq. 45)", lo=0.0)
    c1_max: float = spec(2.5, doc="upper end of the individual learning factor (eq. 45)", lo=0.0)
    c2_min: float = spec(0.5, doc="lower end of the social learning factor (eq. 45)", lo=0.0)
    c2_max: float = spec(2.5, doc="upper end of the social learning factor (eq. 45)", lo=0.0)
    d_min: float = spec(0.01, doc="s = 1 below this distance, fraction of sqrt(D) (eq. 43)", lo=0.0)
    d_max: float = spec(0.5, doc="s = 0 beyond this distance, fraction of sqrt(D) (eq. 43)",
                        lo=0.0, lo_open=True)
    p_switch: float = spec(0.5, doc="probability of exchanging the sine/cosine roles of eq. 45",
                           lo=0.0, hi=1.0)

    name = "spso"

    def __post_init__(self):
        _check_ranges(self)
        for lo, hi in (("w_min", "w_max"), ("c1_min", "c1_max"), ("c2_min", "c2_max"),
                       ("d_min", "d_max")):
            if getattr(self, lo) > getattr(self, hi):
                raise ParameterError(f"SPSO: '{lo}' ({getattr(self, lo)}) must not exceed "
                                     f"'{hi}' ({getattr(self, hi)})")

    def coefficients(self, k: int, n: int, x: np.ndarray, g: np.ndarray, span: np.ndarray,
                     rng: np.random.Generator) -> Coefficients:
        """Coefficients after iteration k of n (1-based) for positions x (P, D), global best g."""
        root_d = np.sqrt(x.shape[1])
        d = normalised_distance(x, g, span)
        s = similarity(d, self.d_min * root_d, self.d_max * root_d)  # eq. 43
        w = inertia(s, epsilon(k, n), self.w_max, self.w_min)  # eq. 44
        c1_sin, c2_cos = learning_factors(s, self.c1_min, self.c1_max, self.c2_min, self.c2_max)
        # The swapped forms: c1 follows the cosine curve, c2 the sine curve, each in its own range.
        c1_cos = self.c1_min + (self.c1_max - self.c1_min) * (1.0 + np.cos(np.pi * (1.0 - s))) / 2.0
        c2_sin = self.c2_min + (self.c2_max - self.c2_min) * (1.0 + np.sin(np.pi * s)) / 2.0
        # Draw every iteration whatever p is, so the random stream does not depend on p_switch.
        swapped = rng.random(x.shape[0]) < self.p_switch
        c1 = np.where(swapped, c1_cos, c1_sin)
        c2 = np.where(swapped, c2_sin, c2_cos)
        return Coefficients(w, c1, c2, s, swapped)


@dataclasses.dataclass(frozen=True)
class PSO:
    """Classic global-best PSO with constant learning factors.

    Inertia is constant ``w`` (the default: Clerc's constriction-equivalent 0.729 with
    c1 = c2 = 1.494), or, if ``w_end`` is given, falls linearly from ``w`` to ``w_end`` over the
    run (Shi and Eberhart's 0.9 -> 0.4, usually with c1 = c2 = 2; see :func:`make_strategy`).
    """

    w: float = spec(0.729, doc="inertia weight (at the start, if w_end is set)", lo=0.0, hi=2.0)
    c1: float = spec(1.494, doc="individual learning factor", lo=0.0)
    c2: float = spec(1.494, doc="social learning factor", lo=0.0)
    w_end: float | None = spec(None, doc="inertia at the last iteration (None: constant w)",
                               lo=0.0, hi=2.0)

    def __post_init__(self):
        _check_ranges(self)

    @property
    def name(self) -> str:
        return "pso" if self.w_end is None else "pso-ldiw"

    def coefficients(self, k: int, n: int, x: np.ndarray, g: np.ndarray, span: np.ndarray,
                     rng: np.random.Generator) -> Coefficients:
        p = x.shape[0]
        w = self.w if self.w_end is None else self.w + (self.w_end - self.w) * k / n
        return Coefficients(np.full(p, float(w)), np.full(p, float(self.c1)),
                            np.full(p, float(self.c2)))


ALGORITHMS = ("spso", "pso", "pso-ldiw")


def make_strategy(algorithm, **overrides):
    """A strategy from its name ('spso', 'pso', 'pso-ldiw') and field overrides, or pass one through.

    'pso' is constant w = 0.729, c1 = c2 = 1.494 (Clerc); 'pso-ldiw' is w 0.9 -> 0.4 with
    c1 = c2 = 2.0 (Shi and Eberhart).
    """
    if not isinstance(algorithm, str):
        if overrides:
            raise ValueError("overrides apply to an algorithm given by name, not to a strategy object")
        if not (hasattr(algorithm, "coefficients") and hasattr(algorithm, "name")):
            raise ValueError(f"algorithm must be one of {ALGORITHMS} or a strategy with "
                             f"'name' and 'coefficients', got {algorithm!r}")
        return algorithm
    base = {"spso": (SPSO, {}), "pso": (PSO, {}),
            "pso-ldiw": (PSO, dict(w=0.9, w_end=0.4, c1=2.0, c2=2.0))}
    if algorithm not in base:
        raise ValueError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    cls, defaults = base[algorithm]
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ParameterError(f"{algorithm}: unknown parameter(s) {unknown}; known: {sorted(fields)}")
    return cls(**{**defaults, **overrides})
