"""Robust gain fitness: one set of gains scored on several plants (presets and samples of one).

Gains tuned on one model hold on that model; the robot is only known to within its
identification's uncertainty. :class:`RobustFitness` scores every particle on each plant (each
over the same terrain seeds, their mean as in :class:`~.fitness.GainFitness`) and combines the
plants' scores by their mean or their worst (largest). :func:`plant_set` builds the plants:
the presets given, and ``samples`` draws from an identified preset's uncertainty (the
``rel_std`` lines crawler_identify writes in its header), log-normal around the preset's value.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from typing import Sequence

import numpy as np

from ..core.params import ParameterError
from ..core.plant import PlantParams, load_plant_params
from ..core.terrain import preset_path
from .fitness import GainFitness
from .parallel import _call, _ignore_sigint

COMBINE = ("mean", "worst")


def plant_set(presets: Sequence[str], samples: int = 0, seed: int = 1) -> list[tuple[str, PlantParams]]:
    """(label, plant) pairs: each preset; with ``samples`` N >= 1, N plants per preset instead, its
    nominal first, then N - 1 draws of the parameters its header gives a ``rel_std`` for."""
    from ..identify.preset import read_uncertainty

    if not presets:
        raise ParameterError("no plant preset given")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ParameterError(f"plant samples must be a non-negative integer, got {samples!r}")
    rng = np.random.default_rng(seed)
    out = []
    for name in presets:
        base = load_plant_params(name)
        if samples == 0:
            out.append((str(name), base))
            continue
        rel = read_uncertainty(preset_path(name, "plant"))
        if not rel:
            raise ParameterError(f"--plant-samples: '{name}' has no uncertainty (rel_std header lines, "
                                 "written by crawler_identify): nothing to sample from")
        out.append((f"{name} (nominal)", base))
        for k in range(1, samples):
            values = {}
            for field, r in sorted(rel.items()):
                value = getattr(base, field) * math.exp(r * rng.standard_normal())
                top = PlantParams.__dataclass_fields__[field].metadata.get("hi")
                values[field] = min(value, top) if top is not None else value
            out.append((f"{name} (sample {k})", dataclasses.replace(base, **values)))
    return out


class RobustFitness:
    """Fitness over plants: callable (P, D) -> (P,), picklable; ``terms()`` for a pool."""

    def __init__(self, fitnesses: Sequence[GainFitness], labels: Sequence[str], combine: str = "mean"):
        if combine not in COMBINE:
            raise ParameterError(f"plant fitness must be one of {COMBINE}, got {combine!r}")
        if not fitnesses or len(fitnesses) != len(labels):
            raise ValueError("RobustFitness: one label per plant's fitness, at least one")
        self.fitnesses, self.labels, self.combine_mode = tuple(fitnesses), tuple(labels), combine
        first = fitnesses[0]
        self.space, self.seeds, self.horizon = first.space, first.seeds, first.horizon
        self.scenario, self.weights, self.engine = first.scenario, first.weights, first.engine
        self.penalty = max(f.penalty for f in fitnesses)

    def terms(self) -> list[GainFitness]:
        """Every (plant, seed) fitness, plant by plant: :meth:`combine` joins their results."""
        return [t for f in self.fitnesses for t in f.terms()]

    def combine(self, parts: Sequence[np.ndarray]) -> np.ndarray:
        per = len(self.seeds)
        plants = []
        for i in range(len(self.fitnesses)):
            total = np.asarray(parts[i * per], dtype=float)
            for p in parts[i * per + 1:(i + 1) * per]:
                total = total + p
            plants.append(total / per)
        stack = np.stack(plants)
        return stack.mean(axis=0) if self.combine_mode == "mean" else stack.max(axis=0)

    def __call__(self, X) -> np.ndarray:
        return self.combine([t(X) for t in self.terms()])

    def bounded(self, X, threshold):
        """As :meth:`GainFitness.bounded`, over every (plant, seed) term."""
        from .early import bounded

        return bounded(self, X, threshold)

    def per_plant(self, x) -> list[float]:
        """Each plant's fitness of one particle (its mean over the seeds)."""
        X = np.asarray(x, dtype=float)[None, :]
        return [float(f(X)[0]) for f in self.fitnesses]

    def describe(self) -> str:
        return (f"{self.combine_mode} over {len(self.fitnesses)} plants of: "
                + self.fitnesses[0].describe().replace(f"; off the path: {self.fitnesses[0].penalty:.3g}",
                                                       f"; off the path: {self.penalty:.3g}"))


class RobustPoolEvaluator:
    """(term, chunk) tasks of a :class:`RobustFitness` over a process pool, joined by its combine."""

    def __init__(self, fitness: RobustFitness, workers: int, chunk_size: int):
        self.fitness, self.workers, self.chunk_size = fitness, workers, chunk_size
        self.terms = fitness.terms()
        self._executor = None

    def __call__(self, positions) -> np.ndarray:
        positions = np.asarray(positions, dtype=float)
        self._start()
        chunks = [positions[i:i + self.chunk_size] for i in range(0, len(positions), self.chunk_size)]
        results = list(self._executor.map(_call, [(t, c) for t in self.terms for c in chunks]))
        n = len(chunks)
        parts = [np.concatenate(results[j * n:(j + 1) * n]) for j in range(len(self.terms))]
        return self.fitness.combine(parts)

    def bounded(self, positions, threshold):
        """Exact early stopping over the pool: each worker runs a group of the terms."""
        from .early import pool_bounded

        self._start()
        return pool_bounded(self.fitness, self._executor, self.workers, positions, threshold)

    def _start(self):
        if self._executor is None:
            self._executor = ProcessPoolExecutor(max_workers=self.workers,
                                                 mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_ignore_sigint)

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None


def plant_lines(labels: Sequence[str]) -> list[str]:
    """Header lines naming the plants tuned on (files shown as given)."""
    return [f"plants tuned on ({len(labels)}): " + "; ".join(labels)]

