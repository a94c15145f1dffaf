"""Standard optimiser test functions, vectorised over a swarm: (P, D) -> (P,).

Bounds are the usual ones of the PSO literature (e.g. Shi and Eberhart 1999, Clerc and Kennedy
2002); every minimum is 0. ``threshold`` is the "goal" value used to count iterations to success
(Sphere 0.01, Rosenbrock 100, Rastrigin 100, Griewank 0.05 as in Kennedy and Mendes 2002;
Ackley 0.1, our choice).
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np


def _rows(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"test functions take (P, D) positions, got shape {x.shape}")
    return x


def sphere(x):
    """sum x_i^2; minimum 0 at 0."""
    x = _rows(x)
    return np.sum(x * x, axis=1)


def rosenbrock(x):
    """sum 100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2; minimum 0 at (1, ..., 1); needs D >= 2."""
    x = _rows(x)
    if x.shape[1] < 2:
        raise ValueError("Rosenbrock needs at least 2 dimensions")
    a, b = x[:, :-1], x[:, 1:]
    return np.sum(100.0 * (b - a * a) ** 2 + (1.0 - a) ** 2, axis=1)


def rastrigin(x):
    """10 D + sum (x_i^2 - 10 cos 2 pi x_i); minimum 0 at 0; about 10^D local minima."""
    x = _rows(x)
    return 10.0 * x.shape[1] + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x), axis=1)


def ackley(x):
    """-20 exp(-0.2 sqrt(mean x^2)) - exp(mean cos 2 pi x) + 20 + e; minimum 0 at 0."""
    x = _rows(x)
    return (-20.0 * np.exp(-0.2 * np.sqrt(np.mean(x * x, axis=1)))
            - np.exp(np.mean(np.cos(2.0 * np.pi * x), axis=1)) + 20.0 + np.e)


def griewank(x):
    """1 + sum x_i^2 / 4000 - prod cos(x_i / sqrt(i)); minimum 0 at 0."""
    x = _rows(x)
    i = np.arange(1, x.shape[1] + 1)
    return 1.0 + np.sum(x * x, axis=1) / 4000.0 - np.prod(np.cos(x / np.sqrt(i)), axis=1)


@dataclasses.dataclass(frozen=True)
class Problem:
    """A test function with its search box, minimiser and success threshold."""

    name: str
    function: Callable[[np.ndarray], np.ndarray]
    lower: float
    upper: float
    argmin: float
    threshold: float

    def __call__(self, x):
        return self.function(x)

    def minimiser(self, dim: int) -> np.ndarray:
        return np.full(dim, self.argmin)


PROBLEMS = {
    "sphere": Problem("sphere", sphere, -100.0, 100.0, 0.0, 0.01),
    "rosenbrock": Problem("rosenbrock", rosenbrock, -30.0, 30.0, 1.0, 100.0),
    "rastrigin": Problem("rastrigin", rastrigin, -5.12, 5.12, 0.0, 100.0),
    "ackley": Problem("ackley", ackley, -32.768, 32.768, 0.0, 0.1),
    "griewank": Problem("griewank", griewank, -600.0, 600.0, 0.0, 0.05),
}
