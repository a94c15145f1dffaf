"""Simulation-error identification of the plant: the core's own plant, run on the recorded commands.

The criterion: every training segment is simulated by :class:`CrawlerPlant` (one batched plant,
a robot per segment, flat ground) from its measured initial speeds under the commands that were
recorded, and the simulated body speeds v, omega are compared with the measured ones after a
short burn-in (the driver's lag and the delay buffer fill from the segment's own commands).
``scipy.optimize.least_squares`` moves the log of each fitted parameter relative to the base
preset; the command delay, an integer number of control periods, is searched around the base's.

What the data cannot fix is kept from the base preset, with the reason (:attr:`FitResult.kept`):
mass is never separable from the drive gains by speeds alone (the fit scales the drives, and J
with them: the per-mass dynamics are what is identified); turning parameters need turning;
a parameter whose fitted uncertainty stays large is put back to the base value and the fit rerun.
The ground under each segment resists more or less than the mean (soft ground, ``resist_var`` of
the terrain): each segment gets its own scale of the Coulomb resistances (a nuisance parameter,
``CrawlerPlant.resist_scale``, with a prior of ±30 % that pins their mean to the preset's f, mu).
Uncertainty: the cluster-robust (sandwich) covariance of the fit, clusters = segments, since
simulation-error residuals within a segment are strongly correlated.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from ..core.params import ParameterError
from ..core.plant import CrawlerPlant, PlantParams, derived
from .segments import Segment


class IdentifyError(ParameterError):
    """The data cannot identify the plant (the message says what is missing)."""


#: Parameters fitted per model and driver mode (when the data covers them), in this order.
FITTED = {
    ("motor", "voltage"): ("drive_left", "drive_right", "kb", "f", "mu", "b", "J", "tau"),
    ("motor", "speed"): ("drive_left", "drive_right", "speed_tau", "speed_ti", "f", "mu", "b", "J", "tau"),
    ("first_order", "voltage"): ("a1", "b1", "a2", "b2", "f", "mu", "tau"),
}
TURNING = ("mu", "b", "J", "a2", "b2")          # need turning in the data
TURN_RATE = 0.2                                 # rad/s: "turning"
SPEED = 0.15                                    # m/s: "driving"
BURN_IN = 0.25                                  # s not scored at a segment's start
MAX_REL_STD = 0.3                               # a fitted parameter this uncertain is kept
SPAN = math.log(4.0)                            # a fit moves a parameter at most 4x from base
#: Absolute search ranges (s) where the base's value says little about the robot's: a driver's
#: lag is not in the paper (the base's 20 ms is a guess) and a slow motor board's is 100 ms or more
RANGE = {"tau": (0.002, 0.5), "speed_tau": (0.005, 1.0)}
AT_BOUND = 1e-3                                 # log distance from a bound that counts as on it
GROUND_SPAN = math.log(2.0)                     # a segment's ground resists 1/2 to 2x the mean
GROUND_PRIOR = np.array([0.3, 1.0, 1.0])        # prior std of a segment's ground values
GROUND_SLOPE = 0.05                             # ground force unit: a 5 % slope (torque: 5 % of M_mu)
NUISANCE = 3                                    # per segment: resistance scale, force, yaw torque
MAX_FIT_SEGMENTS = 40                           # training segments the fit uses at most
DELAY_SEGMENTS = 12                             # segments the delay search uses at most
DELAY_WINDOW = 2.5                              # s of each that it simulates
_SIGNED = ("a1", "a2")                          # negative: fitted as log(-value)


@dataclasses.dataclass
class FitResult:
    """What :func:`identify` found."""

    params: PlantParams                   # the identified plant (as simulated by the fit)
    estimated: dict[str, float]           # fitted parameter -> value
    rel_std: dict[str, float]             # fitted parameter -> relative standard deviation
    kept: dict[str, str]                  # base parameter kept -> why
    measured: dict[str, float]            # parameters measured directly (skid, i_max)
    delay_costs: dict[int, float]         # delay_steps -> training cost (short problem, or full fit)
    delay_full_fits: list[int]            # the delays fitted on the full problem
    fit_train: dict[str, float]           # NRMSE fit in % per channel
    fit_held_out: dict[str, float]        # each held-out segment's ground resistance fitted to it
    fit_held_out_mean_ground: dict[str, float]   # ... and on the mean ground
    residual_std: dict[str, float]
    segments: list[Segment]
    sim: dict[str, list[np.ndarray]]      # per segment: simulated v, omega (and the scored mask)
    limits: list[str]                     # what limited the fit
    notes: list[str]
    nfev: int
    input_mode: str
    caveats: list = dataclasses.field(default_factory=list)   # notes the console summary repeats


def simulate_segments(params: PlantParams, segments: Sequence[Segment], input_mode: str,
                      ground_speed: bool = True, resist=None, external=None):
    """Simulated (v, omega) of each segment, ``(L, S)`` arrays, padded past each segment's end:
    the body's ground speeds, or (``ground_speed`` False) what the encoders see (eq. 3 inverted
    on the track surface speeds, the skid included), as odom and wheel_odom report them."""
    S, L = len(segments), max(len(s) for s in segments)
    dt = segments[0].dt
    ul, ur = np.zeros((L, S)), np.zeros((L, S))
    for j, s in enumerate(segments):
        ul[:len(s), j], ur[:len(s), j] = s.u_left, s.u_right
    plant = CrawlerPlant(params, None, dt, shape=S, input_mode=input_mode)
    plant.resist_scale, plant.external = resist, external
    plant.reset(0.0, 0.0, 0.0, v=np.array([s.v[0] for s in segments]),
                omega=np.array([s.omega[0] for s in segments]))
    v, w = np.empty((L, S)), np.empty((L, S))
    inv_b = 1.0 / params.b
    for k in range(L):
        if ground_speed:
            v[k], w[k] = plant.v, plant.omega
        else:
            v[k], w[k] = 0.5 * (plant.v_left + plant.v_right), (plant.v_right - plant.v_left) * inv_b
        plant.step(ul[k], ur[k])
    return v, w


def nrmse_fit(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Fit in % (100: exact; 0: no better than the mean): 100 (1 - |y - ŷ| / |y - mean y|)."""
    y, e = np.asarray(measured, float), np.asarray(measured, float) - np.asarray(simulated, float)
    spread = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - np.linalg.norm(e) / spread)) if spread > 0 else float("nan")


class _Problem:
    """The least-squares problem over a set of fitted names at a fixed delay.

    With ``ground`` (the default) every segment also gets its own scale of the Coulomb
    resistances (``CrawlerPlant.resist_scale``, log-bounded to [1/2, 2]): the ground under a
    segment resists more or less than the mean (the terrain's ``resist_var``), and left unfitted
    that difference biases the drive estimates. Its columns touch only their segment's rows
    (``jac_sparsity``: all of them cost two simulations per Jacobian).
    """

    def __init__(self, base: PlantParams, names: Sequence[str], segments: Sequence[Segment],
                 input_mode: str, scale: tuple[float, float], ground_speed: bool = True,
                 ground: bool = True):
        self.base, self.names, self.segments, self.mode = base, tuple(names), list(segments), input_mode
        self.ground_speed, self.ground = ground_speed, ground
        L, S = max(len(s) for s in segments), len(segments)
        burn = int(round(BURN_IN / segments[0].dt))
        self.mask = np.zeros((L, S), dtype=bool)
        self.v, self.w = np.zeros((L, S)), np.zeros((L, S))
        for j, s in enumerate(segments):
            self.mask[burn:len(s), j] = True
            self.v[:len(s), j], self.w[:len(s), j] = s.v, s.omega
        self.sv, self.sw = scale
        self.G, self.S, self.K = len(self.names), S, (NUISANCE if ground else 0)
        self.x0 = np.array([self._log(n, getattr(base, n)) for n in self.names] + [0.0] * (S * self.K))
        seg_of = np.concatenate([np.nonzero(self.mask)[1]] * 2)
        rows = np.arange(len(seg_of))
        r_idx, c_idx = np.repeat(rows, self.G), np.tile(np.arange(self.G), len(rows))
        if ground:
            # data rows touch their segment's ground; one prior row per ground value keeps it
            # near the mean ground (else their mean and the global resistances are one direction)
            for q in range(self.K):
                r_idx = np.concatenate([r_idx, rows])
                c_idx = np.concatenate([c_idx, self.G + seg_of * self.K + q])
            prior = len(rows) + np.arange(S * self.K)
            r_idx = np.concatenate([r_idx, prior])
            c_idx = np.concatenate([c_idx, self.G + np.arange(S * self.K)])
            seg_of = np.concatenate([seg_of, np.repeat(np.arange(S), self.K)])
        self.seg_of = seg_of
        self.sparsity = sparse.csr_matrix((np.ones(len(r_idx)), (r_idx, c_idx)), shape=(len(seg_of), len(self.x0)))
        c = derived(base)
        self.force_unit = GROUND_SLOPE * base.m * base.g                    # N per unit of x
        self.torque_unit = GROUND_SLOPE * c["M_mu"] / max(base.mu, 1e-3)   # N m per unit of x

    @staticmethod
    def _log(name, value):
        value = -value if name in _SIGNED else value
        return math.log(max(value, 1e-6))

    def params(self, x, **fixed) -> PlantParams:
        values = {n: (-math.exp(xi) if n in _SIGNED else math.exp(xi)) for n, xi in zip(self.names, x)}
        return dataclasses.replace(self.base, **values, **fixed)

    def grounds(self, x):
        """(resistance scale, (force N, torque N m)) per segment, or (None, None)."""
        if not self.ground:
            return None, None
        g = np.asarray(x[self.G:]).reshape(self.S, self.K)
        return np.exp(g[:, 0]), (self.force_unit * g[:, 1], self.torque_unit * g[:, 2])

    def columns(self, x, **fixed):
        resist, external = self.grounds(x)
        v, w = simulate_segments(self.params(x[:self.G], **fixed), self.segments, self.mode,
                                 self.ground_speed, resist, external)
        return (v - self.v) / self.sv, (w - self.w) / self.sw

    def residuals(self, x, **fixed) -> np.ndarray:
        rv, rw = self.columns(x, **fixed)
        prior = (np.asarray(x[self.G:]).reshape(self.S, self.K) / GROUND_PRIOR).ravel() if self.ground else ()
        return np.concatenate([rv[self.mask], rw[self.mask], prior])

    def bounds(self):
        lo, hi = [], []
        for n, x0 in zip(self.names, self.x0):
            top = PlantParams.__dataclass_fields__[n].metadata.get("hi")
            a, b = (math.log(RANGE[n][0]), math.log(RANGE[n][1])) if n in RANGE else (x0 - SPAN, x0 + SPAN)
            if top is not None and n not in _SIGNED:
                b = min(b, math.log(top))
            lo.append(a)
            hi.append(max(b, a + 1e-6))
        span = [GROUND_SPAN, 5.0, 5.0] * self.S
        return np.array(lo + [-x for x in span]), np.array(hi + span)

    def solve(self, x0, delay, max_nfev=None):
        lo, hi = self.bounds()
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        return least_squares(self.residuals, x0, bounds=(lo, hi), method="trf", diff_step=1e-3,
                             x_scale=1.0, max_nfev=max_nfev, ftol=1e-6, xtol=1e-6, jac_sparsity=self.sparsity,
                             tr_solver="lsmr", kwargs={"delay_steps": delay})

    def with_x(self, x_globals):
        """x for these globals, each segment's ground at the mean (1)."""
        return np.concatenate([x_globals, np.zeros(len(self.x0) - self.G)])

    def covariance(self, sol) -> np.ndarray:
        """Cluster-robust covariance of the global log-parameters (clusters: segments)."""
        J = sparse.csr_matrix(sol.jac)
        r = sol.fun
        S = len(self.segments)
        A = sparse.csr_matrix((np.ones(len(r)), (self.seg_of, np.arange(len(r)))), shape=(S, len(r)))
        scores = (A @ J.multiply(r[:, None])).toarray()      # (S, P): each segment's gradient
        bread = np.linalg.pinv((J.T @ J).toarray())
        cov = bread @ (scores.T @ scores) @ bread
        return cov[:self.G, :self.G]


_RANGE_ADVICE = "the robot's value may lie beyond it; a --base preset nearer the robot moves the range"


def _pinned(prob: _Problem, x) -> dict[str, str]:
    """The fitted parameters that ended on a bound of their search range: name -> 'top'/'bottom'."""
    lo, hi = prob.bounds()
    return {n: "top" if x[i] >= hi[i] - AT_BOUND else "bottom" for i, n in enumerate(prob.names)
            if x[i] >= hi[i] - AT_BOUND or x[i] <= lo[i] + AT_BOUND}


def _head(s: Segment, n: int) -> Segment:
    """The first ``n`` samples of a segment."""
    return dataclasses.replace(s, **{f.name: getattr(s, f.name)[:n] for f in dataclasses.fields(s)
                                     if isinstance(getattr(s, f.name), np.ndarray)})


def _coverage(segments: Sequence[Segment]) -> dict[str, float]:
    v = np.concatenate([s.v for s in segments])
    w = np.concatenate([s.omega for s in segments])
    return dict(v_max=float(np.max(np.abs(v))), w_max=float(np.max(np.abs(w))),
                v_std=float(np.std(v)), w_std=float(np.std(w)),
                w_pos=float(np.max(w)), w_neg=float(-np.min(w)))


def _skid(segments: Sequence[Segment], ground_speed: bool):
    """Total track skid from the encoders' mean surface speed over the ground speed (eq. 3)."""
    if not ground_speed:
        return None, ("the body speeds came from the encoders (odom, wheel_odom), not from the "
                      "ground: skid not measurable; the fit compares encoder speeds with the model's")
    vt = np.concatenate([0.5 * (s.vt_left + s.vt_right) for s in segments])
    v = np.concatenate([s.v for s in segments])
    ok = np.isfinite(vt) & (np.abs(v) > SPEED)
    if ok.sum() < 50:
        return None, f"fewer than 50 samples with encoder speeds and |v| > {SPEED} m/s"
    return float(np.sum(vt[ok] * v[ok]) / np.sum(v[ok] ** 2) - 1.0), None


def _current_limit(segments: Sequence[Segment], base: PlantParams):
    i = np.concatenate([np.concatenate([s.i_left, s.i_right]) for s in segments])
    i = np.abs(i[np.isfinite(i)])
    if i.size == 0:
        return None, "no motor currents recorded"
    top = float(i.max())
    near = int(np.sum(i >= 0.98 * top))
    if top < 0.9 * base.i_max or near * segments[0].dt < 0.2:
        return None, f"current limit not reached (max |i| {top:.1f} A, base limit {base.i_max:g} A)"
    return top, None


@dataclasses.dataclass
class _Split:
    """The segments the fit uses and those it is scored on."""

    train: list
    held: list
    held_is_train: bool


@dataclasses.dataclass
class _Plan:
    """What the fit moves (``names``), what it keeps and why."""

    names: list
    kept: dict


@dataclasses.dataclass
class _Direct:
    """Parameters measured directly (reported) and the values the fit holds fixed for them."""

    measured: dict
    fixed: dict


@dataclasses.dataclass
class _Solution:
    """A full fit: its problem, its solution, the delay it is at and the delay search."""

    prob: "_Problem"
    sol: object
    delay: int
    delay_costs: dict
    full: dict
    candidates: list
    names: list
    rel: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class _Scores:
    """NRMSE fits per group, the held-out residual std and every segment's simulation."""

    fits: dict
    resid: dict
    sim: dict


class _Counter:
    """Function evaluations of the fit, passed on to a progress bar (tqdm-like: ``update``)."""

    def __init__(self, progress=None):
        self.n, self.progress = 0, progress

    def add(self, nfev: int, stage: str = "") -> None:
        self.n += nfev
        if self.progress is not None:
            if stage and hasattr(self.progress, "set_postfix_str"):
                self.progress.set_postfix_str(stage, refresh=False)
            self.progress.update(nfev)


def _split(segments: Sequence[Segment], notes: list, caveats: list) -> _Split:
    train = [s for s in segments if not s.held_out]
    held = [s for s in segments if s.held_out]
    if len(train) > MAX_FIT_SEGMENTS:   # a long recording: an even spread is as informative
        keep = np.linspace(0, len(train) - 1, MAX_FIT_SEGMENTS).round().astype(int)
        notes.append(f"the fit uses {MAX_FIT_SEGMENTS} of the {len(train)} training segments, evenly "
                     "spread (a simulation per Jacobian column costs the longest segment's steps)")
        train = [train[i] for i in sorted(set(keep))]
    if not train:
        raise IdentifyError("no usable segment: every stretch was skipped (see the notes)")
    if not held:
        note = "too few segments to hold any out: the held-out fit is the training fit"
        notes.append(note)
        caveats.append(note)
        return _Split(train, train, True)
    return _Split(train, held, False)


def _plan(train: Sequence[Segment], base: PlantParams, key) -> _Plan:
    cov = _coverage(train)
    if cov["v_std"] < 0.02 and cov["w_std"] < 0.02:
        raise IdentifyError(f"constant speed: v varies by {cov['v_std']:.3f} m/s and omega by "
                            f"{cov['w_std']:.3f} rad/s (std): nothing to identify; run crawler_excite")
    kept: dict[str, str] = {"m": "mass is not separable from the drive gains by speeds: the drives "
                                 "(drive_left, drive_right) and J carry the per-mass dynamics"}
    names = list(FITTED[key])
    if cov["v_max"] < SPEED:
        raise IdentifyError(f"no driving: |v| stays below {SPEED} m/s (max {cov['v_max']:.3f}): "
                            "the drive cannot be identified")
    if cov["w_max"] < TURN_RATE or min(cov["w_pos"], cov["w_neg"]) < 0.5 * TURN_RATE:
        for n in TURNING:
            if n in names:
                names.remove(n)
                kept[n] = (f"no turning above {TURN_RATE} rad/s both ways in these bags "
                           f"(max {cov['w_pos']:.2f} / -{cov['w_neg']:.2f} rad/s)")
    return _Plan(names, kept)


def _direct(train: Sequence[Segment], base: PlantParams, ground_speed: bool, terrain_skid: float,
            kept: dict, notes: list) -> _Direct:
    measured: dict[str, float] = {}
    fixed: dict[str, float] = {}
    if base.model == "motor":
        k_total, why = _skid(train, ground_speed)
        if k_total is None:
            kept["skid"] = why
            fixed["skid"] = base.skid + terrain_skid     # what the encoders see on this terrain
        else:
            measured["skid"] = max(0.0, k_total - terrain_skid)
            fixed["skid"] = max(0.0, k_total)
            if k_total < terrain_skid:
                notes.append(f"measured skid {k_total:.3f} is below the terrain's {terrain_skid:.3f}")
        i_max, why = _current_limit(train, base)
        if i_max is None:
            kept["i_max"] = why
        else:
            measured["i_max"] = fixed["i_max"] = i_max
    return _Direct(measured, fixed)


def _fit_delay(make, train: Sequence[Segment], names: Sequence[str], base: PlantParams,
               delays: Sequence[int] | None, count: _Counter) -> _Solution:
    """The full fit at the best delay.

    The delay (an integer) trades against the lag. It is searched on a short problem (at most
    DELAY_SEGMENTS segments, each cut to its first DELAY_WINDOW s: a simulation costs its
    steps, not its robots): a fit to convergence at the base delay, a two-iteration refit at
    every candidate, then the full fit at the cheapest from the short fit's plant (and at
    the second cheapest too when close: a short refit still leans toward the first delay).
    Then full fits at the neighbours of the best, warm from it, while one is cheaper: two
    iterations from the base's delay misrank a delay far from it (a slow board's 5 periods
    against the base's 1), where the lag and the drive first have to move a long way.
    """
    prob = make(names, train)
    d0 = base.delay_steps if delays is None else min(delays, key=lambda d: abs(d - base.delay_steps))
    G = len(names)
    pick = list(range(0, len(train), max(1, math.ceil(len(train) / DELAY_SEGMENTS))))
    window = int(round(DELAY_WINDOW / train[0].dt))
    short = make(names, [_head(train[i], window) for i in pick])
    first = short.solve(short.x0, d0)
    count.add(first.nfev, "delay search")
    candidates = list(delays) if delays is not None else list(range(0, max(d0, 2) + 7))
    delay_costs = {}
    for d in candidates:
        trial = first if d == d0 else short.solve(first.x, d, max_nfev=2)
        count.add(0 if trial is first else trial.nfev, f"delay search: {d} periods")
        delay_costs[d] = float(trial.cost)
    best, full = None, {}
    ranked = sorted(delay_costs, key=delay_costs.get)
    for d in ranked[:2] if len(ranked) > 1 and delay_costs[ranked[1]] < 2.0 * delay_costs[ranked[0]] else ranked[:1]:
        trial = prob.solve(prob.with_x(first.x[:G]), d)
        count.add(trial.nfev, f"full fit: delay {d}")
        full[d] = float(trial.cost)
        if best is None or trial.cost < best.cost:
            best_d, best = d, trial
    while True:
        step = [d for d in (best_d - 1, best_d + 1) if d in delay_costs and d not in full]
        if not step:
            break
        for d in step:
            trial = prob.solve(best.x, d)
            count.add(trial.nfev, f"full fit: delay {d}")
            full[d] = float(trial.cost)
            if trial.cost < best.cost:
                best_d, best = d, trial
        if best_d not in step:
            break
    delay_costs.update(full)
    return _Solution(prob, best, best_d, delay_costs, full, candidates, list(names))


def _drop_loose(make, fit: _Solution, kept: dict, count: _Counter) -> _Solution:
    """Put back to the base every parameter the fit leaves too uncertain, and refit without it."""
    prob, best, names = fit.prob, fit.sol, list(fit.names)
    while True:
        cov_x = prob.covariance(best)
        rel = {n: float(math.sqrt(max(cov_x[i, i], 0.0))) for i, n in enumerate(names)}
        loose = [n for n in names if not rel[n] < MAX_REL_STD]
        if not loose:
            break
        pinned = _pinned(prob, best.x)
        for n in loose:
            kept[n] = f"poorly determined by these bags (relative std {rel[n]:.0%} > {MAX_REL_STD:.0%})" + (
                f", stopped at the {pinned[n]} of its search range: {_RANGE_ADVICE}" if n in pinned else "")
        if len(loose) == len(names):
            raise IdentifyError("no parameter is determined by these bags: " +
                                "; ".join(f"{n}: {kept[n]}" for n in loose))
        x = np.concatenate([[xi for n, xi in zip(names, best.x) if n not in loose], best.x[len(names):]])
        names = [n for n in names if n not in loose]
        prob = make(names, fit.prob.segments)
        best = prob.solve(x, fit.delay)
        count.add(best.nfev, "refit without the undetermined")
    return dataclasses.replace(fit, prob=prob, sol=best, names=names, rel=rel)


def _score(params: PlantParams, fit: _Solution, split: _Split, segments: Sequence[Segment], make_fixed,
           input_mode: str, ground_speed: bool, count: _Counter) -> _Scores:
    """Held out: the identified plant on segments the fit never saw, on the mean ground, and with
    each segment's ground (one resistance scale each, the plant fixed) fitted to it."""
    G = len(fit.names)
    train, held = split.train, split.held
    held_prob = make_fixed(params, held)
    held_sol = held_prob.solve(held_prob.x0, fit.delay)
    count.add(held_sol.nfev, "held-out grounds")
    ground_train, ground_held = fit.sol.x[G:].reshape(-1, NUISANCE), held_sol.x.reshape(-1, NUISANCE)
    ground = {id(s): g for s, g in zip(train, ground_train)}
    ground.update({id(s): g for s, g in zip(held, ground_held)} if held is not train else {})
    fits, resid = {}, {}
    for group, segs, gx in (("train", train, fit.sol.x), ("held_out", held, held_sol.x),
                            ("held_out_mean_ground", held, None)):
        if gx is None:
            rs = ext = None
        else:
            rs, ext = (fit.prob if group == "train" else held_prob).grounds(gx)
        v, w = simulate_segments(params, segs, input_mode, ground_speed, rs, ext)
        burn = int(round(BURN_IN / segs[0].dt))
        mv = np.concatenate([s.v[burn:] for s in segs])
        mw = np.concatenate([s.omega[burn:] for s in segs])
        pv = np.concatenate([v[burn:len(s), j] for j, s in enumerate(segs)])
        pw = np.concatenate([w[burn:len(s), j] for j, s in enumerate(segs)])
        fits[group] = {"v": nrmse_fit(mv, pv), "omega": nrmse_fit(mw, pw)}
        if group == "held_out":
            resid = {"v": float(np.std(mv - pv)), "omega": float(np.std(mw - pw))}
    all_prob = make_fixed(params, segments)
    gx = np.concatenate([ground.get(id(s), np.zeros(NUISANCE)) for s in segments])
    scales, ext = all_prob.grounds(gx)
    v_all, w_all = simulate_segments(params, segments, input_mode, ground_speed, scales, ext)
    sim = {"v": [v_all[:len(s), j] for j, s in enumerate(segments)],
           "omega": [w_all[:len(s), j] for j, s in enumerate(segments)], "ground": scales,
           "force": ext[0], "torque": ext[1]}
    return _Scores(fits, resid, sim)


def _limits(fit: _Solution, estimated: dict, kept: dict, scores: _Scores, delays, caveats: list) -> list[str]:
    """What limited the fit; the estimates at a range's edge are caveats too."""
    limits = []
    if "mu" in kept or "J" in kept:
        limits.append("little turning: the steering parameters are the base preset's")
    if kept.get("i_max", "").startswith("current limit not reached"):
        limits.append("the current limit was never reached: i_max is the base preset's")
    for n, r in fit.rel.items():
        if n != "delay_steps" and r > 0.1:
            limits.append(f"{n} is determined to ±{r:.0%} only")
    for n, side in _pinned(fit.prob, fit.sol.x).items():     # the robot's value may lie beyond the range
        span = (f"{RANGE[n][0]:g} to {RANGE[n][1]:g} s" if n in RANGE
                else "the base preset's value times or divided by 4")
        limits.append(f"{n} = {estimated[n]:.4g} is at the {side} of its search range ({span}): {_RANGE_ADVICE}")
        caveats.append(limits[-1])
    if delays is None and fit.delay == max(fit.candidates):
        limits.append(f"the delay is at the top of the searched range ({fit.delay} periods): the "
                      "robot's may be longer; a --base preset with a longer delay moves the range")
        caveats.append(limits[-1])
    g = scores.sim["ground"]
    if g.max() / g.min() > 1.3:
        limits.append(f"the ground's resistance varies between segments ({g.min():.2f} to {g.max():.2f} "
                      "of the mean): fitted per segment; on the mean ground the fit is lower "
                      f"(v {scores.fits['held_out_mean_ground']['v']:.0f} %, omega "
                      f"{scores.fits['held_out_mean_ground']['omega']:.0f} %)")
    if scores.fits["held_out"]["v"] < 90 or scores.fits["held_out"]["omega"] < 90:
        limits.append("held-out fit below 90 %: terrain, noise or unmodelled dynamics dominate the "
                      "residuals (see the residual figure)")
    if not limits:
        limits.append("residuals are at the level of the terrain's disturbance and the sensor noise")
    return limits


def identify(segments: Sequence[Segment], base: PlantParams, *, input_mode: str = "voltage",
             ground_speed: bool = True, terrain_skid: float = 0.0,
             delays: Sequence[int] | None = None, notes: Sequence[str] = (), progress=None) -> FitResult:
    """Fit the base preset's parameters that the segments determine; raise IdentifyError if none.

    ``ground_speed``: the segments' v/omega are ground speeds (ground truth, GNSS), not the
    encoders' (then the skid can be measured from the encoders); ``terrain_skid``: the mean skid
    of the terrain the runs were on (the written ``skid`` is the robot's own, beyond it);
    ``progress``: a tqdm-like bar (``update(n)``) told of every simulation the fit runs.
    """
    notes, caveats = list(notes), []
    key = (base.model, input_mode)
    if key not in FITTED:
        raise IdentifyError(f"identification of a '{base.model}' plant in {input_mode} mode is not "
                            f"supported (supported: {sorted(FITTED)})")
    split = _split(segments, notes, caveats)
    plan = _plan(split.train, base, key)
    direct = _direct(split.train, base, ground_speed, terrain_skid, plan.kept, notes)
    base_fit = dataclasses.replace(base, **direct.fixed)
    sv = max(float(np.std(np.concatenate([s.v for s in split.train]))), 1e-3)
    sw = max(float(np.std(np.concatenate([s.omega for s in split.train]))), 1e-3)
    count = _Counter(progress)

    def make(names, segs):
        return _Problem(base_fit, names, segs, input_mode, (sv, sw), ground_speed)

    def make_fixed(params, segs):
        return _Problem(params, (), segs, input_mode, (sv, sw), ground_speed)

    fit = _drop_loose(make, _fit_delay(make, split.train, plan.names, base, delays, count), plan.kept, count)
    G = len(fit.names)
    params = fit.prob.params(fit.sol.x[:G], delay_steps=fit.delay)
    estimated = {n: float(getattr(params, n)) for n in fit.names}
    estimated["delay_steps"] = fit.delay
    fit.rel["delay_steps"] = 0.0
    scores = _score(params, fit, split, segments, make_fixed, input_mode, ground_speed, count)
    params_out = dataclasses.replace(params, skid=direct.measured.get("skid", base.skid))
    limits = _limits(fit, estimated, plan.kept, scores, delays, caveats)
    return FitResult(params=params_out, estimated=estimated, rel_std=fit.rel, kept=plan.kept,
                     measured=direct.measured, delay_costs=dict(sorted(fit.delay_costs.items())),
                     delay_full_fits=sorted(fit.full), fit_train=scores.fits["train"],
                     fit_held_out=scores.fits["held_out"],
                     fit_held_out_mean_ground=scores.fits["held_out_mean_ground"],
                     residual_std=scores.resid, segments=list(segments), sim=scores.sim, limits=limits,
                     notes=notes, nfev=count.n, input_mode=input_mode, caveats=caveats)


def per_mass(p: PlantParams, terrain_skid: float = 0.0) -> dict[str, float]:
    """What speeds determine, whatever the mass: per-track drive (m/s² per V) and back-EMF
    damping (1/s, per m/s of track surface speed), the total skid (the robot's and its
    terrain's), the resistances, the effective gauge, J per mass, the lag and the delay."""
    c = derived(p)
    out = {}
    for side, s in (("left", p.drive_left), ("right", p.drive_right)):
        out[f"drive_{side}_per_mass"] = s * c["force_per_volt"] / c["m_e"]
        out[f"damping_{side}_per_mass"] = s * c["force_per_volt"] * c["K_e"] / c["m_e"]
    out.update(skid_total=p.skid + terrain_skid, f=p.f, mu_per_J=p.mu * p.m / c["J_e"], b=p.b,
               J_per_mass=c["J_e"] / p.m, tau=p.tau, delay_steps=float(p.delay_steps))
    return out
