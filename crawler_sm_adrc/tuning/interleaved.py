"""Several swarm runs interleaved: each iteration, all their swarms are evaluated in ONE call.

A batched simulation costs nearly the same for 20 or 200 particles (numpy's per-call overhead
dominates at these sizes), so repeated tuning runs (PSO and SPSO, several seeds: Fig. 6's band)
are much cheaper stacked than one after the other. Each run is an ordinary :func:`optimise` in
its own thread with its own seed; their ``evaluate`` calls meet at a rendezvous, the rows are
stacked, evaluated once, and handed back. With a row-independent objective every run gives
exactly what it gives alone.
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .swarm import Result, State, optimise


class _Rendezvous:
    """Collects one (P_i, D) block from every active run, evaluates the stack, returns slices."""

    def __init__(self, evaluate: Callable[[np.ndarray], np.ndarray], runs: int):
        self.evaluate = evaluate
        self.active = runs
        self.pending: dict[int, np.ndarray] = {}
        self.results: dict[int, np.ndarray] = {}
        self.generation = 0
        self.error: BaseException | None = None
        self.cond = threading.Condition()

    def _run(self) -> None:
        order = sorted(self.pending)
        blocks = [self.pending[i] for i in order]
        try:
            fit = np.asarray(self.evaluate(np.vstack(blocks)), dtype=float)
            if fit.shape != (sum(b.shape[0] for b in blocks),):
                raise ValueError(f"evaluate returned shape {fit.shape} for {sum(len(b) for b in blocks)} rows")
        except BaseException as exc:  # every waiting run must see it, not hang
            self.error = exc
        else:
            start = 0
            for i, b in zip(order, blocks):
                self.results[i] = fit[start:start + b.shape[0]]
                start += b.shape[0]
        self.pending.clear()
        self.generation += 1
        self.cond.notify_all()

    def submit(self, index: int, x: np.ndarray) -> np.ndarray:
        with self.cond:
            if self.error is not None:
                raise self.error
            self.pending[index] = np.array(x)
            gen = self.generation
            if len(self.pending) == self.active:
                self._run()
            else:
                while self.generation == gen:
                    self.cond.wait()
            if self.error is not None:
                raise self.error
            return self.results.pop(index)

    def leave(self) -> None:
        """A run finished: the others no longer wait for it."""
        with self.cond:
            self.active -= 1
            if self.pending and len(self.pending) == self.active:
                self._run()


def optimise_interleaved(evaluate: Callable[[np.ndarray], np.ndarray], runs: Sequence[Mapping[str, Any]],
                         callback: Callable[[int, State], Any] | None = None) -> list[Result]:
    """Run ``optimise(None, evaluate=..., **runs[i])`` for every i, interleaved
    iteration by iteration (one ``evaluate`` call for all runs' rows).

    runs: keyword arguments of :func:`optimise` per run (bounds, algorithm, particles,
    iterations, seed, init, target, penalty; not objective/evaluate/callback).
    callback(i, state): called after each iteration of run i (from that run's thread); a true
    value stops run i. Returns the results in the order of ``runs``. An exception in any run
    or in ``evaluate`` is raised here after all threads have ended.
    """
    runs = [dict(r) for r in runs]
    if not runs:
        raise ValueError("optimise_interleaved: no runs")
    for i, r in enumerate(runs):
        clash = {"objective", "evaluate", "callback"} & set(r)
        if clash:
            raise ValueError(f"optimise_interleaved: run {i} sets {sorted(clash)}; give evaluate/callback here")
    meet = _Rendezvous(evaluate, len(runs))
    results: list[Result | None] = [None] * len(runs)
    errors: list[BaseException] = []

    def worker(i: int) -> None:
        cb = (lambda state: callback(i, state)) if callback is not None else None
        try:
            results[i] = optimise(None, evaluate=lambda x: meet.submit(i, x), callback=cb, **runs[i])
        except BaseException as exc:
            errors.append(exc)
            with meet.cond:       # release the others
                if meet.error is None:
                    meet.error = exc
                meet.generation += 1
                meet.cond.notify_all()
        finally:
            meet.leave()

    threads = [threading.Thread(target=worker, args=(i,), name=f"swarm-{i}", daemon=True)
               for i in range(len(runs))]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():   # a timed join keeps the main thread responsive to SIGINT handlers
            t.join(0.1)
    if errors:
        raise errors[0]
    return results  # type: ignore[return-value]
