"""Exact early stopping of the swarm's fitness: stop simulating a particle once its result is settled.

A particle's fitness enters the swarm only through ``fitness < personal best`` (the global best
is the least of the personal bests; the similarity of eq. 43 uses positions). Every term of J
(:mod:`.fitness`) is a sum of non-negative parts along the horizon (ITAE's trapezoids, the
commands' total variation), so the sum of the parts so far, accumulated in the order the final
score sums them, is a lower bound of the term, bitwise: adding a non-negative number never lowers
a floating-point sum. A fitness over several terrain seeds or plants combines its terms by a mean
or a worst case, both non-decreasing in every term, so the combination of the terms known so far,
with zero for those not yet run, is a lower bound of the particle's fitness. Once that bound
passes the particle's personal best, finishing the simulation cannot change the run; the
particle's simulation stops there (the compiled engine skips its robot, :func:`simulate.run_batch`
``stop``; a batch whose robots have all stopped ends) and the later terms run without it.
A particle that leaves the path is stopped too: its score (the off-path penalty) is then known
exactly. So the run gives bitwise the same gains, history and best fitness as without stopping;
only a stopped particle's own value is a lower bound (``Evaluation.lower_bound``).

The terms run one after another in this process (the bound then knows every earlier term); over
a pool each worker runs a contiguous group of terms with the other groups taken as zero
(:func:`pool_bounded`), which is exact too, with a weaker bound. A term that is not a path run
(a plant family's step penalty, non-negative: :mod:`.family`) runs whole on the particles not
yet stopped; its periods are not counted in ``robot_steps``.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from ..core.kinematics import channel_commands
from ..core.metrics import itae_areas

#: The running fitness is brought up to date (and stops decided) every this many control periods.
#: When it runs changes what is saved, never the result: every 10 periods saved 6.5 % of the
#: robot-steps of a U swarm and cost 9 % more time in the fold than it saved; every 50, 6.0 % and
#: no cost (docs/tuning.md).
CHECK_EVERY = 50


class Evaluation(NamedTuple):
    """A swarm's fitness under early stopping.

    ``values`` (P,): the fitness, a lower bound where ``lower_bound``; ``robot_steps``: control
    periods simulated (one robot, one period each); ``full_robot_steps``: what the same fitness
    costs without stopping.
    """

    values: np.ndarray
    lower_bound: np.ndarray
    robot_steps: int
    full_robot_steps: int

    @property
    def saved(self) -> float:
        """The fraction of robot-steps not simulated."""
        return 1.0 - self.robot_steps / self.full_robot_steps if self.full_robot_steps else 0.0


class TermStop:
    """The ``stop`` hook of one term's batch (:func:`simulate.run_batch`): its running J per robot.

    ``bound(partial)``: the particles' fitness lower bound given this term's partial J (N,);
    a robot stops once that exceeds its ``threshold`` (its personal best), or once it has left
    the path (its score is then exact). After the run, ``lower_bound`` marks the first kind, and
    ``partial`` holds their term's J at the stop.
    """

    def __init__(self, term, bound, threshold: np.ndarray, steps: int):
        n = threshold.shape[0]
        self.term, self.bound, self.threshold, self.steps = term, bound, threshold, steps
        w = term.weights
        self.lateral_only, self.w_heading, self.w_tv = w.objective == "lateral", w.heading, w.control_tv
        self.diverge = term.scenario.sim.diverge_distance
        self.dt = term.scenario.controller.dt
        self.sums = np.zeros((4, n))         # ITAE(e), ITAE(heading), TV(u_v), TV(u_w) so far
        self.seen = 0                        # rows folded into the sums
        self.stopped_at = np.full(n, steps)  # the step count at which each robot stopped
        self.lower_bound = np.zeros(n, dtype=bool)
        self.partial = np.zeros(n)
        self.last = 0

    def running(self) -> np.ndarray:
        """This term's J so far per robot, in the final score's arithmetic (fitness.score)."""
        s = self.sums
        return s[0] + self.w_heading * s[1] + self.w_tv * (s[2] + s[3])

    def _fold(self, rows, steps: int) -> None:
        a = max(self.seen - 1, 0)            # the interval from the last row folded
        block = {k: np.asarray(rows[k][a:steps], dtype=float) for k in
                 ("lateral", "longitudinal", "heading", "u_left", "u_right")}
        t = np.arange(a, steps) * self.dt    # the run's own times (SimResult.t), from 0
        lat = block["lateral"]
        e = lat if self.lateral_only else np.hypot(lat, block["longitudinal"])
        u_l, u_r = block["u_left"], block["u_right"]
        u_v, u_w = channel_commands(u_l, u_r)                  # eq. 10, as fitness.score
        parts = (itae_areas(t, e, 0.0), itae_areas(t, block["heading"], 0.0),
                 np.abs(np.diff(u_v, axis=0)), np.abs(np.diff(u_w, axis=0)))
        for j, p in enumerate(parts):
            # the running sum first, then the new parts in time order: the final sum's own order
            self.sums[j] = np.sum(np.concatenate((self.sums[j][None], p)), axis=0)
        self.seen = steps
        return ~(np.abs(lat) <= self.diverge)             # off the path (or not finite)

    def __call__(self, rows, steps: int):
        self.last = steps
        if steps % CHECK_EVERY or steps >= self.steps:
            return None
        with np.errstate(all="ignore"):
            off = self._fold(rows, steps).any(axis=0)
            going = self.stopped_at == self.steps
            partial = self.running()
            beyond = going & ~off & (self.bound(partial) > self.threshold)
        ended = going & (off | beyond)
        if ended.any():
            self.stopped_at[ended] = steps
            self.lower_bound |= beyond
            self.partial[beyond] = partial[beyond]
        return ended

    def robot_steps(self, rows: int, start: int = 0) -> int:
        """Periods simulated for robots start..start + rows (the compiled engine skips stopped
        robots; numpy runs the whole batch until its last robot stops)."""
        if self.term.engine == "compiled":
            return int(np.minimum(self.stopped_at[start:start + rows], self.last).sum())
        return rows * self.last


def horizon_steps(term) -> int:
    return int(round(term.scenario.sim.t_max / term.scenario.controller.dt))


def _groups(fitness) -> list[list[int]]:
    """The terms run as one batch each (``fitness.term_groups()``, else each term alone)."""
    groups = getattr(fitness, "term_groups", None)
    return groups() if groups is not None else [[j] for j in range(len(fitness.terms()))]


def evaluate_bounded(fitness, X, threshold, only: Sequence[int] | None = None):
    """The terms' fitness arrays of particles X (P, D) under early stopping against ``threshold``
    (P,): ``(parts, lower_bound, robot_steps, full_robot_steps)``, ``parts`` one (P,) array per
    term of ``fitness.terms()`` (zeros for a term not in ``only`` or not run for a stopped
    particle), so ``fitness.combine(parts)`` is the fitness (a lower bound where ``lower_bound``).
    The terms run in batches of ``fitness.term_groups()`` (several plants in one batch: their
    robots are blocks of X; the bound then has their running values together).
    """
    X = np.asarray(X, dtype=float)
    threshold = np.asarray(threshold, dtype=float)
    terms = fitness.terms()
    n = X.shape[0]
    parts = [np.zeros(n) for _ in terms]
    lower = np.zeros(n, dtype=bool)
    todo = np.arange(n)
    done_steps = full_steps = 0
    chosen = None if only is None else set(only)
    for group in _groups(fitness):
        group = [j for j in group if chosen is None or j in chosen]
        if not group:
            continue
        if len(group) == 1 and not hasattr(terms[group[0]], "scenario"):
            # not a path run (a family's step penalty, non-negative): whole, on the particles
            # still going; a stopped particle's bound holds without it
            if todo.size:
                parts[group[0]][todo] = terms[group[0]](X[todo])
            continue
        steps = horizon_steps(terms[group[0]])
        full_steps += n * steps * len(group)
        if todo.size == 0:
            continue
        # a batch of one robot sums its series in another order (numpy's pairwise sum): two rows
        rows = todo if todo.size >= 2 else np.concatenate((todo, todo))
        m, r = todo.size, rows.size
        known = [p[rows] for p in parts]

        def bound(partial, group=group, known=known, r=r):
            trial = list(known)
            for b, j in enumerate(group):
                trial[j] = partial[b * r:(b + 1) * r]
            return np.tile(fitness.combine(trial), len(group))

        stop = TermStop(terms[group[0]], bound, np.tile(threshold[rows], len(group)), steps)
        if len(group) == 1:
            results = [terms[group[0]](X[rows], stop=stop)]
        else:
            results = fitness.run_terms(group, X[rows], stop=stop)
        for b, (j, values) in enumerate(zip(group, results)):
            block = slice(b * r, (b + 1) * r)
            parts[j][todo] = np.where(stop.lower_bound[block], stop.partial[block], values)[:m]
            done_steps += stop.robot_steps(m, b * r)
        # a particle's robots stop together on its bound (but one that left the path before)
        out = stop.lower_bound.reshape(len(group), r).any(axis=0)[:m]
        lower[todo[out]] = True
        todo = todo[~out]
    return parts, lower, done_steps, full_steps


def bounded(fitness, X, threshold) -> Evaluation:
    """:class:`Evaluation` of particles X against their personal bests, in this process."""
    parts, lower, done, full = evaluate_bounded(fitness, X, threshold)
    return Evaluation(np.asarray(fitness.combine(parts), dtype=float), lower, done, full)


def _group_task(task):
    fitness, X, threshold, group = task
    return evaluate_bounded(fitness, X, threshold, group)


def term_groups(count: int, workers: int) -> list[list[int]]:
    """Contiguous groups of term indices, one per worker (at most ``count``)."""
    size = math.ceil(count / max(1, min(workers, count)))
    return [list(range(a, min(a + size, count))) for a in range(0, count, size)]


def pool_bounded(fitness, executor, workers: int, X, threshold) -> Evaluation:
    """:class:`Evaluation` with the terms in ``workers`` groups over ``executor`` (its ``map``):
    each group stops against a bound that takes the other groups as zero."""
    X = np.asarray(X, dtype=float)
    groups = term_groups(len(fitness.terms()), workers)
    results = list(executor.map(_group_task, [(fitness, X, threshold, g) for g in groups]))
    parts = [np.zeros(X.shape[0]) for _ in fitness.terms()]
    lower = np.zeros(X.shape[0], dtype=bool)
    done = full = 0
    for g, (p, low, d, f) in zip(groups, results):
        for j in g:
            parts[j] = p[j]
        lower |= low
        done, full = done + d, full + f
    return Evaluation(np.asarray(fitness.combine(parts), dtype=float), lower, done, full)
