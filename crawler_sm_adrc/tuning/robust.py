"""Robust gain fitness: one set of gains scored on several plants (presets and samples of one).

Gains tuned on one model hold on that model; the robot is only known to within its
identification's uncertainty. :class:`RobustFitness` scores every particle on each plant (each
over the same terrain seeds, their mean as in :class:`~.fitness.GainFitness`) and combines the
plants' scores by their mean or their worst (largest). :func:`plant_set` builds the plants:
the presets given, and ``samples`` draws from an identified preset's uncertainty (the
``rel_std`` lines crawler_identify writes in its header), log-normal around the preset's value.

A fit sees the robot only as its bags show it: the delay is an integer it may miss by one period,
the driver lag is poorly determined behind a long delay, and the drives move with the battery,
the load and the ground. :class:`Widening` adds that on top of the identified uncertainty, and
:func:`widened_plants` draws a plant set from both: the nominal, one plant at each edge of the
widening (delay -1 / +1 period, lag x low / x high, both drives -d / +d), then draws of the
uncertainty each with a widening drawn on top (delay uniform in -1..+1 periods, lag
log-uniform in [low, high], each track's drive uniform in [1 - d, 1 + d], independently).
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
from ..core import simulate
from .fitness import SCORED_SERIES, GainFitness
from .parallel import _call, _ignore_sigint

COMBINE = ("mean", "worst")


def plant_set(presets: Sequence[str], samples: int = 0, seed: int = 1,
              widening: Widening | None = None) -> list[tuple[str, PlantParams]]:
    """(label, plant) pairs: each preset; with ``samples`` N >= 1, N plants per preset instead, its
    nominal first, then N - 1 draws of the parameters its header gives a ``rel_std`` for; with a
    ``widening``, :func:`widened_plants` of each preset instead."""
    from ..identify.preset import read_uncertainty

    if not presets:
        raise ParameterError("no plant preset given")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise ParameterError(f"plant samples must be a non-negative integer, got {samples!r}")
    rng = np.random.default_rng(seed)
    out = []
    for name in presets:
        if widening is not None and samples:
            out += widened_plants(name, samples, seed, widening)
            continue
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
            out.append((f"{name} (sample {k})", _draw_uncertainty(base, rel, rng)))
    return out


@dataclasses.dataclass(frozen=True)
class Widening:
    """What a fit cannot see, added to an identified preset's uncertainty (the defaults: a delay
    one period either way, a driver lag half to twice the fitted one, each drive ±20 %)."""

    delay_steps: int = 1              # ± control periods
    lag: tuple[float, float] = (0.5, 2.0)   # factor range on tau
    drive: float = 0.2                # ± relative, each track on its own

    def __post_init__(self):
        lo, hi = self.lag
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, int) or self.delay_steps < 0:
            raise ParameterError(f"widening: delay_steps must be a non-negative integer, got {self.delay_steps!r}")
        if not (0.0 < lo <= 1.0 <= hi and math.isfinite(hi)):
            raise ParameterError(f"widening: the lag range must hold 1 within (0, inf), got {self.lag!r}")
        if not 0.0 <= self.drive < 1.0:
            raise ParameterError(f"widening: drive must be in [0, 1), got {self.drive!r}")

    def describe(self) -> str:
        return (f"delay ±{self.delay_steps} period(s), lag x{self.lag[0]:g}-{self.lag[1]:g}, "
                f"drives ±{self.drive:.0%}")

    def apply(self, p: PlantParams, delay: int, lag: float, left: float, right: float) -> PlantParams:
        """``p`` with the delay moved by ``delay`` periods (never below 0), tau scaled by ``lag``
        and the drives by ``left`` and ``right`` (within the preset's bounds)."""
        top = PlantParams.__dataclass_fields__["drive_left"].metadata.get("hi", math.inf)
        return dataclasses.replace(p, delay_steps=max(0, int(p.delay_steps) + int(delay)), tau=p.tau * lag,
                                   drive_left=min(p.drive_left * left, top),
                                   drive_right=min(p.drive_right * right, top))

    def edges(self) -> list[tuple[str, tuple[int, float, float, float]]]:
        """(label, (delay, lag, left, right)) at each edge of the widening, one at a time."""
        d, (lo, hi), w = self.delay_steps, self.lag, self.drive
        out = [(f"delay {-d:+d}", (-d, 1.0, 1.0, 1.0)), (f"delay {d:+d}", (d, 1.0, 1.0, 1.0)),
               (f"lag x{lo:g}", (0, lo, 1.0, 1.0)), (f"lag x{hi:g}", (0, hi, 1.0, 1.0)),
               (f"drives {-w:+.0%}", (0, 1.0, 1 - w, 1 - w)), (f"drives {w:+.0%}", (0, 1.0, 1 + w, 1 + w))]
        seen, unique = set(), []
        for label, change in out:          # a zero widening has no edges of its own
            if change != (0, 1.0, 1.0, 1.0) and change not in seen:
                seen.add(change)
                unique.append((label, change))
        return unique

    def draw(self, rng) -> tuple[int, float, float, float]:
        lo, hi = self.lag
        return (int(rng.integers(-self.delay_steps, self.delay_steps + 1)),
                float(math.exp(rng.uniform(math.log(lo), math.log(hi)))),
                float(rng.uniform(1 - self.drive, 1 + self.drive)), float(rng.uniform(1 - self.drive, 1 + self.drive)))


def widened_plants(preset: str, samples: int, seed: int = 1, widening: Widening = Widening()
                   ) -> list[tuple[str, PlantParams]]:
    """``samples`` (label, plant) pairs: the nominal, each edge of ``widening``, then draws of the
    preset's uncertainty (its ``rel_std`` header; none: the nominal) with a widening drawn on
    each (fewer samples than 1 + the edges: the first of those)."""
    from ..identify.preset import read_uncertainty

    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ParameterError(f"widened plants: samples must be a positive integer, got {samples!r}")
    base = load_plant_params(preset)
    rel = read_uncertainty(preset_path(preset, "plant"))
    rng = np.random.default_rng(seed)
    out = [(f"{preset} (nominal)", base)]
    out += [(f"{preset} ({label})", widening.apply(base, *change)) for label, change in widening.edges()]
    k = 0
    while len(out) < samples:
        k += 1
        drawn = _draw_uncertainty(base, rel, rng)
        out.append((f"{preset} (widened draw {k})", widening.apply(drawn, *widening.draw(rng))))
    return out[:samples]


def _draw_uncertainty(base: PlantParams, rel: dict[str, float], rng) -> PlantParams:
    """One log-normal draw of the parameters ``rel`` gives a relative std for."""
    values = {}
    for field, r in sorted(rel.items()):
        value = getattr(base, field) * math.exp(r * rng.standard_normal())
        top = PlantParams.__dataclass_fields__[field].metadata.get("hi")
        values[field] = min(value, top) if top is not None else value
    return dataclasses.replace(base, **values)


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
        X = np.asarray(X, dtype=float)
        groups = self.term_groups()
        if len(groups) == len(self.terms()):
            return self.combine([t(X) for t in self.terms()])
        parts = [None] * len(self.terms())
        for group in groups:
            for j, values in zip(group, self.run_terms(group, X)):
                parts[j] = values
        return self.combine(parts)

    def stacked(self) -> bool:
        """True when one batch runs every plant of a terrain seed: the compiled engine, and the
        plants' scenarios alike but for the plant (sub-steps and delay too)."""
        if self.engine != "compiled" or len(self.fitnesses) < 2:
            return False
        if getattr(self, "_stacked", None) is None:
            self._stacked = self._alike()
        return self._stacked

    def _alike(self) -> bool:
        first = self.fitnesses[0]
        a = first.scenario
        for f in self.fitnesses:
            b = f.scenario
            if (f.seeds != first.seeds or f.horizon != first.horizon or f.weights != first.weights
                    or f.penalty != first.penalty or f.space is not first.space and f.space.dims != first.space.dims
                    or any(getattr(a, k) != getattr(b, k) for k in ("controller", "guidance", "sim", "sensors",
                                                                    "localisation", "terrain"))
                    or not (np.array_equal(a.path.x, b.path.x) and np.array_equal(a.path.y, b.path.y))
                    or compiled_plant_unsupported(b)
                    or (b.plant.delay_steps, b.plant.substeps) != (a.plant.delay_steps, a.plant.substeps)):
                return False
        return True

    def term_groups(self) -> list[list[int]]:
        """The terms (indices of :meth:`terms`) run as one batch: every plant of a seed when
        :meth:`stacked` (the per-period cost is then shared by the plants), else each alone."""
        per, plants = len(self.seeds), len(self.fitnesses)
        if not self.stacked():
            return [[j] for j in range(per * plants)]
        return [[p * per + s for p in range(plants)] for s in range(per)]

    def run_terms(self, group: Sequence[int], X, stop=None) -> list[np.ndarray]:
        """Each term's fitness of X for a group of :meth:`term_groups`; ``stop``: the early
        stopping hook of the group's batch (its robots are the group's terms' blocks of X)."""
        terms = self.terms()
        if len(group) == 1:
            return [terms[group[0]](X, stop=stop)]
        per = len(self.seeds)
        first = self.fitnesses[0]
        seed = terms[group[0]].seeds[0]
        n = X.shape[0]
        linear, angular = self.space.arrays(np.tile(X, (len(group), 1)))
        res = simulate.run_batch(first.scenario, linear, angular, n * len(group), terrain_seed=seed,
                                 sensor_seed=seed, record=SCORED_SERIES, engine="compiled", stop=stop,
                                 plants=[self.fitnesses[j // per].scenario.plant for j in group])
        return [self.fitnesses[j // per].score(_block(res, b * n, (b + 1) * n))
                for b, j in enumerate(group)]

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


def _block(res: simulate.SimResult, a: int, b: int) -> simulate.SimResult:
    """Robots a..b of a batch's result, laid out as a batch of their own."""
    return simulate.SimResult(t=res.t, series={k: np.ascontiguousarray(v[:, a:b]) for k, v in res.series.items()},
                              done=res.done[a:b], diverged=res.diverged[a:b],
                              goal_time=None if res.goal_time is None else res.goal_time[a:b])


def compiled_plant_unsupported(scenario) -> bool:
    """True unless the compiled plant runs this scenario's plant (core.compiled.plant_supported)."""
    from ..core import compiled
    from ..core.plant import CrawlerPlant
    from ..core.terrain import Terrain

    plant = CrawlerPlant(scenario.plant, Terrain(scenario.terrain, seed=0), scenario.controller.dt,
                         shape=(1,), input_mode=scenario.controller.output_mode)
    return compiled.plant_supported(plant) is not None


def plant_lines(labels: Sequence[str]) -> list[str]:
    """Header lines naming the plants tuned on (files shown as given)."""
    return [f"plants tuned on ({len(labels)}): " + "; ".join(labels)]

