"""Evaluate a swarm in chunks over a pool of processes: the ``evaluate`` seam of ``optimise``.

The swarm's P positions are split into chunks of rows; each chunk goes to the objective in a
worker process; the fitness chunks are joined in order. Any object with ``map(fn, iterable)``
(a ``concurrent.futures`` executor, a cluster client's executor) can replace the local pool.
The objective must treat rows independently: then the result equals one serial call.

An objective that is a mean of several terms (the gain fitness over several terrain seeds) can be
given as the list of its terms: the tasks are then (term, chunk) pairs, so the work spreads over
the workers by term first (a batched simulation costs nearly the same for 50 or 100 particles:
splitting the seeds uses the cores better than splitting the swarm) and the terms' results are
averaged in the listed order (or combined by ``combine``: the worst case over scenarios, say).
A task is always one term and one chunk, and the chunks never have a single row when the swarm has
more (numpy may round a one-row batch differently in the last bit), so the result is bitwise the
same in this process, over a local pool or on a cluster (``tuning.cluster``).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import signal
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Sequence

import numpy as np

from ..core.params import ParameterError


def _call(task):
    fn, rows = task
    return fn(rows)


def mean_in_order(parts: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of the terms' fitness arrays, summed in the listed order (as GainFitness does)."""
    total = parts[0]
    for fit in parts[1:]:
        total = total + fit
    return total if len(parts) == 1 else total / len(parts)


def _ignore_sigint() -> None:
    # Ctrl-C goes to the whole process group; only the parent should react (and stop cleanly).
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class ChunkedPoolEvaluator:
    """Callable (P, D) -> (P,) that maps chunks of rows over an executor.

    workers: processes of the local pool (None: all cores). chunk_size: rows per task (None: the
    swarm divided evenly over the workers, at least ``min_chunk`` rows). executor: use this instead
    of a local pool (it is not shut down by :meth:`close`). combine: list of the terms' (P,)
    fitness arrays, in term order -> (P,) (default: their mean, :func:`mean_in_order`). The local
    pool uses the 'spawn' start method, so the objective must be picklable (a module-level
    function, or an instance of a module-level class), and is started on the first call. Use as a
    context manager, or call :meth:`close`.
    """

    def __init__(self, objective: Callable[[np.ndarray], np.ndarray] | Sequence[Callable],
                 workers: int | None = None, chunk_size: int | None = None, executor: Any = None, *,
                 min_chunk: int = 1, combine: Callable[[list], np.ndarray] | None = None):
        if isinstance(objective, (list, tuple)):
            if not objective or not all(callable(f) for f in objective):
                raise ValueError("ChunkedPoolEvaluator: a list of objective terms must be non-empty "
                                 "and every term callable")
            self.terms = tuple(objective)
        elif callable(objective):
            self.terms = (objective,)
        else:
            raise ValueError("ChunkedPoolEvaluator: objective must be callable (or a list of terms)")
        if combine is not None and not callable(combine):
            raise ValueError("ChunkedPoolEvaluator: combine must be callable (list of fitness arrays -> array)")
        for name, value in (("workers", workers), ("chunk_size", chunk_size), ("min_chunk", min_chunk)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ParameterError(f"ChunkedPoolEvaluator: '{name}' must be None or a positive "
                                     f"integer, got {value!r}")
        if executor is not None and not callable(getattr(executor, "map", None)):
            raise ValueError("ChunkedPoolEvaluator: executor must have a map(fn, iterable) method")
        if executor is None:
            try:
                pickle.dumps(objective)
            except Exception as exc:
                raise ValueError("ChunkedPoolEvaluator: the objective must be picklable to run in "
                                 f"worker processes (a module-level function or class): {exc}") from exc
        self.objective = objective if callable(objective) else self.terms
        self.workers = workers or os.cpu_count() or 1
        self.chunk_size = chunk_size
        self.min_chunk = min_chunk
        self.combine = combine or mean_in_order
        self._executor = executor
        self._owned = executor is None

    def _pool(self):
        if self._executor is None:
            self._executor = ProcessPoolExecutor(max_workers=self.workers,
                                                 mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_ignore_sigint)
        return self._executor

    def chunks(self, positions: np.ndarray) -> list[np.ndarray]:
        """The row chunks the swarm is split into, in order."""
        p = positions.shape[0]
        # default: enough chunks that terms x chunks keeps every worker busy
        size = self.chunk_size or max(self.min_chunk,
                                      math.ceil(p / max(1, math.ceil(self.workers / len(self.terms)))))
        starts = list(range(0, p, max(1, size)))
        if len(starts) > 1 and p - starts[-1] == 1:
            starts.pop()   # a last chunk of one row joins the one before it (bitwise results)
        return [positions[a:b] for a, b in zip(starts, starts[1:] + [p])]

    def tasks(self, positions: np.ndarray) -> tuple[list[np.ndarray], list[tuple[int, np.ndarray]]]:
        """The chunks, and the tasks (term index, chunk) in the order their results are joined."""
        parts = self.chunks(positions)
        return parts, [(j, part) for j in range(len(self.terms)) for part in parts]

    def run_tasks(self, tasks: list[tuple[int, np.ndarray]]) -> list:
        """Each task's fitness chunk, in task order (a cluster evaluator overrides this)."""
        if len(self.terms) == 1:
            return list(self._pool().map(self.terms[0], [part for _, part in tasks]))
        return list(self._pool().map(_call, [(self.terms[j], part) for j, part in tasks]))

    def __call__(self, positions: np.ndarray) -> np.ndarray:
        positions = np.asarray(positions, dtype=float)
        if positions.ndim != 2:
            raise ValueError(f"positions must be (P, D), got shape {positions.shape}")
        parts, tasks = self.tasks(positions)
        results = self.run_tasks(tasks)
        joined = []
        for j in range(len(self.terms)):
            out = []
            for part, fit in zip(parts, results[j * len(parts):(j + 1) * len(parts)]):
                fit = np.asarray(fit, dtype=float)
                if fit.shape != (part.shape[0],):
                    raise ValueError(f"the objective returned shape {fit.shape} for a chunk of shape "
                                     f"{part.shape}; expected ({part.shape[0]},)")
                out.append(fit)
            joined.append(np.concatenate(out))
        if len(joined) == 1:
            return joined[0]
        return np.asarray(self.combine(joined), dtype=float)   # in the listed order

    def close(self) -> None:
        """Shut the local pool down (an executor passed in is left to its owner)."""
        if self._owned and self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
