"""Swarm optimisers for the controller gains: classic PSO and the paper's SPSO (eq. 42-45).

Pure numpy, no rclpy. ``optimise`` minimises any vectorised objective (P, D) -> (P,) over a
``Bounds`` box; the coefficient strategy (``SPSO``, ``PSO``) is the only difference between the
algorithms; ``ChunkedPoolEvaluator`` spreads each iteration's evaluations over processes.
"""

from .parallel import ChunkedPoolEvaluator
from .strategies import (ALGORITHMS, PSO, SPSO, Coefficients, epsilon, inertia,
                         learning_factors, make_strategy, normalised_distance, similarity)
from .swarm import (PENALTY, V_MAX_FRACTION, Bounds, Result, State, StopOnInterrupt, advance,
                    evaluate_swarm, optimise)

__all__ = [
    "ALGORITHMS", "PENALTY", "PSO", "SPSO", "V_MAX_FRACTION", "Bounds", "ChunkedPoolEvaluator",
    "Coefficients", "Result", "State", "StopOnInterrupt", "advance", "epsilon", "evaluate_swarm",
    "inertia", "learning_factors", "make_strategy", "normalised_distance", "optimise",
    "similarity",
]
