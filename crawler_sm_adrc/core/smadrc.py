"""SM-ADRC velocity controller (paper §3.2): fal/sfal (eq. 31-33), NLESO (eq. 30), integral
terminal sliding surface (eq. 25) and NLSEF (eq. 34-35), for one robot (floats) or a swarm.

Each equation is one plain function below, in the paper's form, with its number, written against
the ``xp`` namespace (:mod:`.xp`): the same function runs on Python floats (one robot) and on
arrays ``(N,)`` (a swarm). One :class:`Channel` regulates one velocity (v or omega) with them;
:class:`VelocityController` runs the linear and angular channels and mixes them into the two
track commands. Decisions against the paper (signs, ESO order, sub-steps, anti-windup, bumpless
gain change) are explained in ``docs/smadrc.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from . import params, xp as _xp
from .xp import clip as _clip, every_or_mask as _every_or_mask
from .params import ParameterError, positive, spec

SCALAR = _xp.SCALAR


# ------------------------------------------------------------------------- the paper's equations

def fal(xp, x, a, delta):
    """Han's fal (eq. 31): ``|x|^a sgn(x)`` for ``|x| > delta``, ``x / delta^(1-a)`` inside."""
    return x * xp.maximum(xp.abs(x), delta) ** (a - 1.0)   # both branches in one expression


def smooth_sign(xp, x, eps0):
    """The smoothed sign of eq. 32, corrected (docs/smadrc.md): ``2/(1+exp(-x/eps0)) - 1``,
    evaluated as the equal ``tanh(x/(2 eps0))``, which never overflows."""
    return xp.tanh(x / (2.0 * eps0))


def sfal(xp, x, a, delta, eps0):
    """eq. 33, fal with sgn -> smooth_sign: ``|x|^a ssign(x)`` for ``|x| > delta``,
    ``delta^a ssign(x)`` inside (the branch made continuous at ``|x| = delta``); odd."""
    return xp.maximum(xp.abs(x), delta) ** a * smooth_sign(xp, x, eps0)


def nleso(xp, z1, z2, z3, y0, y, bu, n, h, beta1, beta2, beta3, alpha1, alpha2, delta,
          active=None):
    """Han's third-order NLESO (eq. 30) over one period: n explicit Euler sub-steps of h, with y
    interpolated linearly from ``y0`` (Euler needs y at each sub-step's start); ``bu`` =
    b0 u held over the period. ``active[k]``: the robots that take sub-step k (None: all)."""
    dy, y_k = (y - y0) / n, y0
    for k in range(len(active) if active is not None else int(n)):
        e1 = z1 - y_k                                                   # eq. 30
        new = (z1 + h * (z2 - beta1 * e1),                                 # eq. 30
               z2 + h * (z3 - beta2 * fal(xp, e1, alpha1, delta) + bu),    # eq. 30
               z3 - h * (beta3 * fal(xp, e1, alpha2, delta)))              # eq. 30
        z1, z2, z3 = new if active is None else _where(xp, active[k], new, (z1, z2, z3))
        y_k = y_k + dy
    return z1, z2, z3


def eso2(xp, z1, z3, y0, y, bu, n, h, beta1, beta2, alpha1, delta, active=None):
    """The second-order ESO (eso_order 2, for a first-order loop) over one period, as
    :func:`nleso`: eq. 30 with the rate state dropped, ``dz1/dt = z3 - beta1 e1 + b0 u``,
    ``dz3/dt = -beta2 fal(e1, alpha1)``; returns (z1, z3)."""
    dy, y_k = (y - y0) / n, y0
    for k in range(len(active) if active is not None else int(n)):
        e1 = z1 - y_k                                                   # eq. 30, reduced
        new = (z1 + h * (z3 - beta1 * e1 + bu),                            # eq. 30, reduced
               z3 - h * (beta2 * fal(xp, e1, alpha1, delta)))              # eq. 30, reduced
        z1, z3 = new if active is None else _where(xp, active[k], new, (z1, z3))
        y_k = y_k + dy
    return z1, z3


def _where(xp, mask, new, old):
    """Per robot: the tuple ``new`` where ``mask``, ``old`` elsewhere."""
    return tuple(xp.where(mask, n, o) for n, o in zip(new, old))


def sliding_rate(xp, e, c_s, gamma):
    """The integrand of the sliding surface (eq. 25), ``c_s |e|^gamma sgn(e)``."""
    return c_s * xp.abs(e) ** gamma * xp.sign(e)


def nlsef(xp, S, e1, de1, k1, k2, k3, a3, a4, a5, delta, eps0):
    """eq. 34, ``u0 = -k1 sfal(S, a3) + k2 sfal(e1', a4) + k3 sfal(de1', a5)`` with
    ``e1' = y_d - z1``, ``de1' = dy_d/dt - z2``. The S term enters with a minus sign (S grows
    with y - y_d): the closed-loop tests fixed the signs, the paper's print is inconsistent."""
    return (-k1 * sfal(xp, S, a3, delta, eps0) + k2 * sfal(xp, e1, a4, delta, eps0)
            + k3 * sfal(xp, de1, a5, delta, eps0))


def nlsef_first_order(xp, S, e1, ydot_ref, rate, k1, k2, a3, a4, delta, eps0):
    """eq. 34 for a first-order loop (eso_order 2, dy/dt ~ u0): the k3 term gives way to the
    equivalent control of eq. 25-27, ``dy_d/dt - rate`` (``rate``: :func:`sliding_rate`), which
    makes ``dS/dt = -k1 sfal(S) + k2 sfal(e1')`` under a converged ESO."""
    return (-k1 * sfal(xp, S, a3, delta, eps0) + k2 * sfal(xp, e1, a4, delta, eps0)
            + ydot_ref - rate)


def control(u0, z3, b0):
    """eq. 35: the NLSEF output with the disturbance estimate removed, ``u = (u0 - z3) / b0``."""
    return (u0 - z3) / b0


def sfal_inverse(xp, t, a, delta, eps0):
    """The S with sfal(S) = t (sfal is odd and strictly increasing), by bisection on |S|."""
    target = xp.abs(t)
    hi = xp.maximum(delta, target ** (1.0 / a))   # sfal(S) <= |S|^a: the root is above this...
    for _ in range(1100):                         # ...so doubling brackets it within a factor 2
        short = sfal(xp, hi, a, delta, eps0) < target
        if not np.any(short):
            break
        hi = xp.where(short, 2.0 * hi, hi)
    lo = xp.zeros_like(target)
    for _ in range(100):                      # 2^-100 of the bracket: below rounding
        mid = 0.5 * (lo + hi)
        above = sfal(xp, mid, a, delta, eps0) > target
        lo, hi = xp.where(above, lo, mid), xp.where(above, mid, hi)
    return xp.sign(t) * 0.5 * (lo + hi)


# ------------------------------------------------------------ one channel's period, as functions
# The channel's control flow (fresh start, prefilter, rejection, anti-windup) and the two-track
# clamp, written once against ``xp`` like the equations above: :class:`Channel` and
# :class:`VelocityController` call them on floats or arrays, and the compiled swarm
# (core/compiled.py) calls the same functions on one robot's floats. Flags that are uniform over
# a swarm come as Python bools so the masks are skipped: ``fresh`` is False (no observer starts),
# ``have_ref`` True (every robot has a previous reference), ``ok`` True (no robot rejected).

def channel_u0(xp, S, z1, z2, y_ref, ydot_ref, rate, g, order3):
    """eq. 34 with the gains ``g`` (a tuple in :data:`GAIN_NAMES` order), in the form of the ESO
    order."""
    k1, k2, k3, b0, beta1, beta2, beta3, c_s, gamma, alpha1, alpha2, delta, a3, a4, a5, eps0 = g
    if order3:
        return nlsef(xp, S, y_ref - z1, ydot_ref - z2, k1, k2, k3, a3, a4, a5, delta, eps0)
    return nlsef_first_order(xp, S, y_ref - z1, ydot_ref, rate, k1, k2, a3, a4, delta, eps0)


def channel_period(xp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, y_ref, g,
                   n_sub, h, active, order3, ref_a, dt):
    """One period's equations: the observer's new state (eq. 30), then the command for it
    (eq. 24, 25, 34, 35). Returns (z1, z2, z3, e, y_ref, ydot_ref, rate, u); changes nothing."""
    k1, k2, k3, b0, beta1, beta2, beta3, c_s, gamma, alpha1, alpha2, delta, a3, a4, a5, eps0 = g
    if fresh is not False:                      # start the observer at the measurement: no jump
        z1, y_prev = xp.where(fresh, y, z1), xp.where(fresh, y, y_prev)
    bu = b0 * u_prev                            # command held over the period (zero-order hold)
    if order3:
        z1, z2, z3 = nleso(xp, z1, z2, z3, y_prev, y, bu, n_sub, h, beta1, beta2, beta3, alpha1,
                           alpha2, delta, active)
    else:
        z1, z3 = eso2(xp, z1, z3, y_prev, y, bu, n_sub, h, beta1, beta2, alpha1, delta, active)
        z2 = z3 + bu                            # z2: the second-order ESO's model rate
    # The reference prefilter (ADRC's tracking differentiator in first-order form, not in the
    # paper) is backward Euler of tau dy_f/dt = y_ref - y_f; the reference's rate is its
    # difference, 0 on the first step and after a rejection.
    if ref_a < 1.0:
        y_f = y_ref_prev + ref_a * (y_ref - y_ref_prev)
        y_ref = y_f if have_ref is True else xp.where(have_ref, y_f, y_ref)
    ydot_ref = (y_ref - y_ref_prev) / dt
    if have_ref is not True:
        ydot_ref = xp.where(have_ref, ydot_ref, 0.0)
    e = y - y_ref                                               # eq. 24
    S = e + I                                                   # eq. 25 (commit integrates I)
    rate = sliding_rate(xp, e, c_s, gamma)                      # eq. 25
    u0 = channel_u0(xp, S, z1, z2, y_ref, ydot_ref, rate, g, order3)   # eq. 34
    return z1, z2, z3, e, y_ref, ydot_ref, rate, control(u0, z3, b0)   # eq. 35


def _guarded_period(xp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, y_ref, g,
                    n_sub, h, active, order3, ref_a, dt):
    """:func:`channel_period`, or no step (the old observer, a NaN command) where a float
    overflowed: Python's floats raise; arrays, and compiled floats, give inf instead."""
    try:
        return channel_period(xp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y,
                              y_ref, g, n_sub, h, active, order3, ref_a, dt)
    except ArithmeticError:
        return z1, z2, z3, 0.0, 0.0, 0.0, 0.0, math.nan


def channel_propose(xp, ok, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, y_ref,
                    g, n_sub, h, active, order3, ref_a, dt):
    """A period proposed: ``ok`` (True, or the robots whose inputs are finite) becomes the robots
    whose command is finite too; a rejected robot keeps its observer and gets a zero command.
    Returns (ok, z1, z2, z3, y, e, y_ref, ydot_ref, rate, u): the new observer and a _Period."""
    if ok is not True:                          # stand-ins for the rejected robots' inputs
        y, y_ref = xp.where(ok, y, z1), xp.where(ok, y_ref, 0.0)
    n1, n2, n3, e, y_ref, ydot_ref, rate, u = _guarded_period(
        xp, z1, z2, z3, I, u_prev, y_prev, y_ref_prev, fresh, have_ref, y, y_ref, g, n_sub, h,
        active, order3, ref_a, dt)
    finite = _every_or_mask(xp.isfinite(u))
    ok = finite if ok is True else xp.logical_and(ok, finite)   # a rejected input stays so
    if ok is not True:                          # the rejected robots keep their state
        n1, n2, n3 = xp.where(ok, n1, z1), xp.where(ok, n2, z2), xp.where(ok, n3, z3)
        u = xp.where(ok, u, 0.0)
    return ok, n1, n2, n3, y, e, y_ref, ydot_ref, rate, u


def channel_commit(xp, ok, y, y_ref, rate, u, applied, I, u_prev, y_prev, y_ref_prev, dt, zero):
    """The applied command committed: eq. 25's integral, one Euler step, with conditional
    integration (anti-windup): while the command is clamped, an increment that would push it
    further past the clamp is dropped (a larger I lowers u, so winding means
    ``(u - applied) dI < 0``). A rejected robot sent a zero command. Returns
    (I, u_prev, y_prev, y_ref_prev)."""
    dI = dt * rate
    dI = xp.where((u - applied) * dI < zero, zero, dI)
    if ok is True:
        return I + dI, applied, y, y_ref
    return (xp.where(ok, I + dI, I), xp.where(ok, applied, 0.0), xp.where(ok, y, y_prev),
            xp.where(ok, y_ref, y_ref_prev))


def track_commands(xp, u_v, u_w, rejected, U, neg_U):
    """The two-track clamp and mix: ``|u_v| + |u_w| <= U`` keeps both tracks within ``±U``; the
    angular share is kept first (steering authority), the linear share gets what is left;
    ``rejected`` (False: none) get zero. Returns (u_left, u_right, u_v, u_w, saturated)."""
    u_w_a = _clip(xp, u_w, neg_U, U)                            # angular share first
    if rejected is not False:
        u_w_a = xp.where(rejected, 0.0, u_w_a)
    room = U - xp.abs(u_w_a)
    u_v_a = _clip(xp, u_v, -room, room)
    if rejected is not False:
        u_v_a = xp.where(rejected, 0.0, u_v_a)
        saturated = xp.logical_and(xp.logical_not(rejected),
                                   xp.logical_or(u_v_a != u_v, u_w_a != u_w))
    else:
        saturated = (u_v_a != u_v) | (u_w_a != u_w)
    return u_v_a - u_w_a, u_v_a + u_w_a, u_v_a, u_w_a, saturated


# ---------------------------------------------------------------------------- parameter sets

def _check_fields(instance) -> None:
    """Range-check every field of a parameter dataclass, also when built directly (not via
    params.validate), so a bad gain can never reach the equations."""
    problems = []
    for f in dataclasses.fields(instance):
        _, problem = params._check(f, getattr(instance, f.name))
        if problem:
            problems.append(f"'{f.name}' {problem}")
    if problems:
        raise ParameterError(f"{type(instance).__name__}: " + "; ".join(problems))


@dataclass(frozen=True)
class ChannelGains:
    """Gains of one SM-ADRC channel. Defaults: the paper's pre-optimisation values (Table 3)."""

    k1: float = positive(120.0, unit="1/s^2·(unit)", doc="NLSEF gain on the sliding surface S (eq. 34)")
    k2: float = positive(80.0, doc="NLSEF gain on the estimated error y_d - z1 (eq. 34)")
    k3: float = positive(50.0, doc="NLSEF gain on the estimated rate error dy_d/dt - z2 (eq. 34); "
                                   "unused with eso_order 2")
    b0: float = positive(20.0, doc="control gain estimate: u = (u0 - z3) / b0 (eq. 35)")
    beta1: float = positive(100.0, unit="1/s", doc="NLESO gain on e1 (eq. 30)")
    beta2: float = positive(450.0, unit="1/s^2", doc="NLESO gain on fal(e1, alpha1) (eq. 30)")
    beta3: float = positive(3000.0, unit="1/s^3", doc="NLESO gain on fal(e1, alpha2) (eq. 30); "
                                                      "unused with eso_order 2")
    c_s: float = positive(0.5, unit="(unit)^(1-gamma)/s",
                          doc="sliding surface integral gain (the paper's b1 in eq. 25)")
    gamma: float = spec(0.5, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                        doc="sliding surface exponent, 0 < gamma < 1 (the paper's b2, eq. 25)")
    alpha1: float = spec(0.5, lo=0.0, hi=1.0, lo_open=True,
                         doc="fal exponent on the NLESO's second state (paper prints '5': it is 0.5)")
    alpha2: float = spec(0.25, lo=0.0, hi=1.0, lo_open=True, doc="fal exponent on the NLESO's third state")
    delta: float = positive(0.1, doc="linear-region half width of fal/sfal (eq. 31-33)")
    a3: float = positive(0.75, doc="sfal exponent on S (eq. 34)")
    a4: float = positive(1.25, doc="sfal exponent on the estimated error (eq. 34)")
    a5: float = positive(1.5, doc="sfal exponent on the estimated rate error (eq. 34)")
    eps0: float = positive(1.0, doc="smooth-sign width (eq. 32); 1 is the paper's printed form, "
                                    "which has no width")

    def __post_init__(self):
        _check_fields(self)
        if self.alpha2 > self.alpha1:  # Han's ESO: the higher state gets the stronger nonlinearity
            raise ParameterError(f"ChannelGains: 'alpha2' ({self.alpha2}) must not exceed "
                                 f"'alpha1' ({self.alpha1})")


GAIN_NAMES = tuple(f.name for f in dataclasses.fields(ChannelGains))


@dataclass(frozen=True)
class ControllerConfig:
    """Timing, observer integration and output limits, shared by both channels."""

    dt: float = positive(0.01, unit="s", hi=1.0, doc="control period (the paper's loop ran at 100 Hz)")
    observer_substeps: int = spec(4, lo=1, hi=1000,
                                  doc="minimum NLESO Euler sub-steps per period; more are taken "
                                      "automatically so that beta1 * dt / substeps <= 1")
    eso_order: int = spec(2, choices=(2, 3), doc="3: Han's third-order NLESO (loop treated as second "
                                                 "order); 2: second-order ESO, first-order loop")
    u_max: float = positive(24.0, unit="V", hi=48.0,
                            doc="per-track voltage limit in voltage mode: 11 V holds the top speed "
                                "of 1.2 m/s, 24 V leaves 2x for acceleration and steering while a "
                                "runaway is capped near 2.5 m/s (the 48 V battery allows 5 m/s)")
    output_mode: str = spec("voltage", choices=("voltage", "speed"),
                            doc="'voltage': track commands in V; 'speed': in m/s (b0 then in m/s^2 per m/s)")
    speed_max: float = positive(1.2, unit="m/s", doc="per-track limit in speed mode")
    ref_tau: float = spec(0.03, unit="s", lo=0.0, hi=1.0,
                          doc="time constant of the reference prefilter (ADRC's tracking "
                              "differentiator in first-order form; not in the paper): the "
                              "reference's rate comes from the filter, not from a finite "
                              "difference of a stepping cmd_vel; 0 = off (the paper)")

    def __post_init__(self):
        _check_fields(self)

    @property
    def limit(self) -> float:
        """The per-track command limit in the output's unit."""
        return self.u_max if self.output_mode == "voltage" else self.speed_max


def stack_gains(gains: Sequence[ChannelGains]) -> dict[str, np.ndarray]:
    """[ChannelGains, ...] -> {field: array (N,)}, the batched form a Channel accepts."""
    if not gains or not all(isinstance(g, ChannelGains) for g in gains):
        raise ValueError("stack_gains needs a non-empty sequence of ChannelGains")
    return {name: np.array([getattr(g, name) for g in gains], dtype=float) for name in GAIN_NAMES}


def _all_equal(xp, old: dict, new: dict):
    """Per robot: every gain of ``new`` equals the one in ``old`` (a bool, or a bool array)."""
    same = True
    for name in GAIN_NAMES:
        same = xp.logical_and(same, old[name] == new[name])
    return same


class _Checked(dict):
    """Gain arrays already validated by :func:`_gain_values` (the stacked channels' halves)."""


def _gain_values(gains, shape) -> dict:
    """Validated gains as floats (shape None) or arrays of ``shape``; names every bad field."""
    if isinstance(gains, _Checked):
        return gains
    if gains is None:
        gains = ChannelGains()
    if isinstance(gains, ChannelGains):
        values = params.as_dict(gains)
        return values if shape is None else {k: np.full(shape, v) for k, v in values.items()}
    if not isinstance(gains, Mapping):
        raise ParameterError(f"ChannelGains: expected a ChannelGains or a mapping, got {type(gains).__name__}")
    if shape is None:
        if any(isinstance(v, np.ndarray) and v.ndim > 0 for v in gains.values()):
            raise ValueError("array gains need a batched channel: pass shape=(N,)")
        return params.as_dict(params.validate(ChannelGains, gains, where="ChannelGains"))
    unknown = [k for k in gains if k not in GAIN_NAMES]
    if unknown:
        raise ParameterError(f"ChannelGains: unknown parameter(s) {unknown}")
    base = params.as_dict(ChannelGains())
    arrays = {}
    for name in GAIN_NAMES:
        try:
            arrays[name] = np.broadcast_to(np.asarray(gains.get(name, base[name]), dtype=float),
                                           shape).copy()
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"ChannelGains: '{name}' must be numbers broadcastable to "
                                 f"{shape}: {exc}") from exc
    problems = []
    for i in range(shape[0]):  # one validation path: every particle is a ChannelGains
        try:
            ChannelGains(**{k: float(v[i]) for k, v in arrays.items()})
        except ParameterError as exc:
            problems.append(f"particle {i}: {str(exc).removeprefix('ChannelGains: ')}")
    if problems:
        more = f" (and {len(problems) - 5} more particles)" if len(problems) > 5 else ""
        raise ParameterError("ChannelGains: " + "; ".join(problems[:5]) + more)
    return _Checked(arrays)


# ------------------------------------------------------------------------------------ channel

class _Period(NamedTuple):
    """One control period, from propose() to commit() (and kept for a bumpless gain change)."""

    ok: Any          # True: every robot; else False or a bool array: the rejected robots
    y: Any           # the measurement (a stand-in where rejected)
    e: Any           # eq. 24
    y_ref: Any       # the reference used (after the prefilter)
    ydot_ref: Any    # its rate
    rate: Any        # eq. 25's integrand at e
    u: Any           # eq. 35, unclamped; 0 where rejected


class Channel:
    """One SM-ADRC velocity channel: NLESO (eq. 30), sliding surface (eq. 25), NLSEF (eq. 34-35).

    ``step(y, y_ref)`` returns the command clamped to ``config.limit``. A caller that clamps the
    command itself (the two-track mixer) uses ``propose`` then ``commit(applied)`` instead, so the
    observer and the anti-windup see the command that was really applied.

    One robot (``shape=None``, floats) and a swarm (``shape=(N,)``, arrays) run the same code:
    ``ok`` is True when every robot's step is good (then no masks are needed), else False or a
    bool array, and a rejected robot keeps its state and gets a zero command.
    """

    def __init__(self, gains=None, config: ControllerConfig | None = None, shape=None):
        self.config = config if config is not None else ControllerConfig()
        if not isinstance(self.config, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {type(self.config).__name__}")
        if shape is not None:
            shape = tuple(int(n) for n in np.atleast_1d(shape))
            if len(shape) != 1 or shape[0] < 1:
                raise ValueError(f"shape must be None or (N,) with N >= 1, got {shape}")
        self.shape = shape
        self._xp = SCALAR if shape is None else np
        self._order3 = self.config.eso_order == 3
        self.dt = self.config.dt
        self.limit = self.config.limit
        self._ref_a = self.dt / (self.config.ref_tau + self.dt)
        self._k = _xp.step_constants(shape is not None, ref_a=self._ref_a, dt=self.dt, zero=0.0)
        if shape is None:
            self._every, self._none = True, False
        else:   # shared read-only masks: every robot / none
            self._every, self._none = np.ones(shape, dtype=bool), np.zeros(shape, dtype=bool)
            self._every.setflags(write=False)
            self._none.setflags(write=False)
        self._set(_gain_values(gains, shape))
        self.rejected_steps = 0 if shape is None else np.zeros(shape, dtype=int)
        self.reset()

    # -- gains
    def _set(self, g: dict) -> None:
        self._g = g
        for name in GAIN_NAMES:
            setattr(self, "_" + name, g[name])
        self._gt = tuple(g[name] for name in GAIN_NAMES)     # the functions' gains tuple
        # Euler on eq. 30 is stable and free of ringing of the fast mode for beta1 * h <= 1
        # (Han's discrete rule beta1 = 1/h); take more sub-steps when a tuner picks a larger beta1.
        # Each robot of a batch takes its own count, as it would alone: a particle's fitness must
        # not depend on its swarm mates' beta1.
        self.substeps, self._n_sub, self._sub_active, self._h = self._substeps(g, self.dt)
        self.substeps_each = self._n_sub if self.shape is None else np.broadcast_to(
            np.asarray(self._n_sub, dtype=float), self.shape).astype(int)
        self._timing = (self._n_sub, self._h, self._sub_active, self._k.ref_a, self._k.dt)
        self._timings = {}            # longer steps' timings (step(dt=...)), for these gains

    def _substeps(self, g: dict, dt: float):
        """(most sub-steps, n_sub, active masks or None, h) of the NLESO over a step of ``dt``."""
        n_min = self.config.observer_substeps
        if self.shape is None:
            n = max(n_min, math.ceil(g["beta1"] * dt - 1e-9))
            return n, n, None, dt / n
        n_each = np.maximum(float(n_min), np.ceil(g["beta1"] * dt - 1e-9))
        most = int(n_each.max())
        if np.all(n_each == most):                # uniform (the common case): no masks
            h = dt / most                         # 0-d: see xp.step_constants
            return most, np.array(float(most)), None, np.array(h)
        # robot i integrates only its first n_i sub-steps, each of dt / n_i (as it would alone)
        return most, n_each, [n_each > k for k in range(most)], dt / n_each

    def step_timing(self, dt: float | None):
        """The constants of one step of ``dt`` s: (n_sub, h, active, ref_a, dt). None: the
        configured period's. A longer step (a period the caller missed, integrated over the
        time that passed) takes as many NLESO sub-steps as keep ``beta1 h <= 1``, the prefilter's
        and the sliding integral's step is ``dt``."""
        if dt is None or dt == self.dt:
            return self._timing
        timing = self._timings.get(dt)
        if timing is None:
            dt = float(dt)
            if not (math.isfinite(dt) and 0.0 < dt <= 1.0):
                raise ValueError(f"a control step's dt must be in (0, 1] s, got {dt!r}")
            _, n_sub, active, h = self._substeps(self._g, dt)
            ref_a = dt / (self.config.ref_tau + dt)
            k = _xp.step_constants(self.shape is not None, ref_a=ref_a, dt=dt)
            timing = self._timings[dt] = (n_sub, h, active, k.ref_a, k.dt)
        return timing

    @property
    def gains(self):
        """The gains in use: a ChannelGains (floats) or a dict of arrays (batched)."""
        if self.shape is None:
            return ChannelGains(**self._g)
        return {k: v.copy() for k, v in self._g.items()}

    def set_gains(self, gains, bumpless: bool = True) -> None:
        """Replace the gains between two steps (validated first: all or nothing).

        Bumpless: the observer's model rate z3 + b0*u is kept (z3 shifted for the new b0), and the
        sliding integral is shifted so that the new gains give, for the last step's inputs, the
        same command as the old ones. The next command then moves only as the new inputs ask.
        """
        new = _gain_values(gains, self.shape)
        if not bumpless:
            self._set(new)
            return
        xp = self._xp
        z3 = self._z3 + (self._b0 - new["b0"]) * self._u_prev              # keep z3 + b0 u
        last = None if self._last is None else _Period(*self._last)
        # robots whose gains stay as they were keep their integral exactly (the inverse below
        # is exact only to rounding)
        changed = xp.logical_not(_all_equal(xp, self._g, new))
        self._set(new)
        self._z3 = z3
        if last is None:                  # no command yet
            return
        old_S = last.e + self._I_last
        u0_target = self._b0 * last.u + z3                # eq. 35 solved for u0 at the last command
        rate = sliding_rate(xp, last.e, self._c_s, self._gamma)
        others = self._u0(xp, 0.0, self._z1, self._z2, last.y_ref, last.ydot_ref, rate)  # eq. 34 less S
        S = sfal_inverse(xp, (others - u0_target) / self._k1, self._a3, self._delta, self._eps0)
        self._I = self._I + xp.where(xp.logical_and(last.ok, changed), S - old_S, 0.0)

    # -- state
    def reset(self) -> None:
        """Zero observer, sliding integral and held command; z1 restarts at the next measurement."""
        zero = 0.0 if self.shape is None else np.zeros(self.shape)
        self._z1 = self._z2 = self._z3 = self._I = self._I_last = self._u_prev = zero
        self._y_ref_prev = self._y_prev = zero
        self._fresh, self._have_ref = self._every, self._none
        self._any_fresh, self._all_ref = True, False      # Python bools: skip masks when uniform
        self._pending = None
        self._last = None
        self.last_step_rejected = self._none

    z1 = property(lambda self: self._z1, doc="NLESO estimate of y")
    z2 = property(lambda self: self._z2, doc="NLESO estimate of dy/dt (order 2: the model rate z3 + b0 u)")
    z3 = property(lambda self: self._z3, doc="NLESO total-disturbance estimate")
    disturbance = property(lambda self: self._z3, doc="the ESO's total-disturbance estimate (z3)")
    sliding_integral = property(lambda self: self._I, doc="the integral term of S (eq. 25)")

    # -- one control period
    def propose(self, y, y_ref, dt: float | None = None):
        """Advance the observer with measurement ``y`` over ``dt`` s (None: the configured
        period) and return the unclamped command for reference ``y_ref``; ``commit(applied)``
        must follow before the next ``propose``."""
        timing = self.step_timing(dt)
        if self.shape is None:
            y, y_ref = float(y), float(y_ref)
            return self._propose(y, y_ref, math.isfinite(y) and math.isfinite(y_ref), timing)
        y, y_ref = self._batch(y, "y"), self._batch(y_ref, "y_ref")
        with np.errstate(all="ignore"):
            return self._propose(y, y_ref, _xp.every_or_mask(np.isfinite(y) & np.isfinite(y_ref)),
                                 timing)

    def _batch(self, value, name):
        value = np.array(value, dtype=float)      # a copy: the state must not alias a caller's array
        if value.shape != self.shape:
            value = np.broadcast_to(value, self.shape) if value.ndim == 0 else None
            if value is None:
                raise ValueError(f"{name} must have shape {self.shape}")
        return value

    def _propose(self, y, y_ref, ok, timing):
        """propose() on inputs the channel owns; ``ok``: True if all are finite, else the mask;
        ``timing``: :meth:`step_timing`'s constants."""
        xp = self._xp
        n_sub, h, active, ref_a, dt = timing
        ok, self._z1, self._z2, self._z3, y, e, y_ref, ydot_ref, rate, u = channel_propose(
            xp, ok, self._z1, self._z2, self._z3, self._I, self._u_prev, self._y_prev,
            self._y_ref_prev, self._fresh if self._any_fresh else False,
            True if self._all_ref else self._have_ref, y, y_ref, self._gt, n_sub, h,
            active, self._order3, ref_a, dt)
        self._pending_dt = dt
        if ok is True:
            self.last_step_rejected = self._none
        else:
            self.last_step_rejected = xp.logical_not(ok)
            self.rejected_steps = self.rejected_steps + self.last_step_rejected
        self._pending = (ok, y, e, y_ref, ydot_ref, rate, u)     # a _Period
        return u

    def _u0(self, xp, S, z1, z2, y_ref, ydot_ref, rate):
        """eq. 34 with this channel's gains, in the form of its ESO order."""
        return channel_u0(xp, S, z1, z2, y_ref, ydot_ref, rate, self._gt, self._order3)

    def commit(self, applied) -> None:
        """Tell the channel the command really applied (after any external clamp)."""
        if self._pending is None:
            raise ValueError("commit() needs a preceding propose()")
        ok, y, e, y_ref, ydot_ref, rate, u = p = self._pending   # a _Period
        self._pending = None
        xp = self._xp
        self._I_last = self._I
        self._I, self._u_prev, self._y_prev, self._y_ref_prev = channel_commit(
            xp, ok, y, y_ref, rate, u, applied, self._I, self._u_prev, self._y_prev,
            self._y_ref_prev, self._pending_dt, self._k.zero)
        if ok is True:
            self._have_ref, self._all_ref = self._every, True
        else:
            self._have_ref, self._all_ref = ok, False
        if self._any_fresh:
            self._fresh = xp.logical_and(self._fresh, xp.logical_not(ok))
            self._any_fresh = _xp.any_true(self._fresh)
        self._last = p

    def step(self, y, y_ref, dt: float | None = None):
        """One control period: the command for measurement ``y`` and reference ``y_ref``,
        clamped to ``±config.limit``; a non-finite input gives a zero command and sets
        ``last_step_rejected``. ``dt``: the time the step integrates (None: ``config.dt``)."""
        u = self.propose(y, y_ref, dt)
        applied = self._xp.clip(u, -self.limit, self.limit)
        self.commit(applied)
        return applied


class _ChannelHalf:
    """The linear or the angular half of a batched controller's stacked channel (read-only):
    the same attributes as a :class:`Channel` of shape (N,), for the robots' rows of one channel."""

    def __init__(self, stacked: Channel, rows: slice):
        self._ch, self._rows = stacked, rows
        self.config, self.shape, self.dt, self.limit = stacked.config, (rows.stop - rows.start,), stacked.dt, stacked.limit

    def _part(self, value):
        return value[self._rows]

    z1 = property(lambda self: self._part(self._ch.z1), doc="NLESO estimate of y")
    z2 = property(lambda self: self._part(self._ch.z2), doc="NLESO estimate of dy/dt")
    z3 = property(lambda self: self._part(self._ch.z3), doc="NLESO total-disturbance estimate")
    disturbance = z3
    sliding_integral = property(lambda self: self._part(self._ch.sliding_integral),
                                doc="the integral term of S (eq. 25)")
    rejected_steps = property(lambda self: self._part(self._ch.rejected_steps))
    last_step_rejected = property(lambda self: self._part(self._ch.last_step_rejected))
    substeps_each = property(lambda self: self._part(self._ch.substeps_each),
                             doc="NLESO sub-steps per period of each robot")
    substeps = property(lambda self: int(self.substeps_each.max()), doc="the most sub-steps of any robot")

    @property
    def gains(self) -> dict:
        """The gains in use: a dict of arrays (N,)."""
        return {k: v[self._rows].copy() for k, v in self._ch._g.items()}


class VelocityController:
    """Linear and angular channels, mixed into ``u_l = u_v - u_w``, ``u_r = u_v + u_w``.

    Clamp: both tracks stay within ``±limit`` exactly when ``|u_v| + |u_w| <= limit``; the angular
    share is kept first (steering authority), the linear share gets what is left.

    A batch of N robots runs both channels as ONE :class:`Channel` of 2N rows (linear rows
    first): the equations are elementwise, so the numbers are those of two channels, at half
    the numpy calls (a batched step's cost is numpy's per-call overhead). ``linear`` and
    ``angular`` are then read-only views of the two halves.
    """

    def __init__(self, linear=None, angular=None, config: ControllerConfig | None = None,
                 shape=None):
        self.config = config if config is not None else ControllerConfig()
        if shape is None:
            self._stacked = None
            self.linear = Channel(linear, self.config)
            self.angular = Channel(angular, self.config)
            self._none = False                                          # no robot rejected
        else:
            probe = Channel(None, self.config, shape)      # checks config and shape
            n = probe.shape[0]
            halves = (_gain_values(linear, probe.shape), _gain_values(angular, probe.shape))
            self._stacked = Channel(_stack_halves(*halves), self.config, (2 * n,))
            self.linear = _ChannelHalf(self._stacked, slice(0, n))
            self.angular = _ChannelHalf(self._stacked, slice(n, 2 * n))
            self._y, self._y_ref = np.empty(2 * n), np.empty(2 * n)   # inputs, stacked
            self._none = np.zeros(self.linear.shape, dtype=bool)       # no robot rejected
            self._none.setflags(write=False)
        self.shape = self.linear.shape
        self._xp = SCALAR if shape is None else np
        self.limit = self.config.limit
        self._k = _xp.step_constants(shape is not None, U=self.limit, neg_U=-self.limit)
        self.last_step_saturated = False if self.shape is None else np.zeros(self.shape, dtype=bool)
        self.last_step_rejected = False if self.shape is None else np.zeros(self.shape, dtype=bool)
        self.rejected_steps = 0 if self.shape is None else np.zeros(self.shape, dtype=int)

    def step(self, v, omega, v_d, omega_d, dt: float | None = None):
        """Track commands ``(u_left, u_right)`` for measured and desired velocities; a non-finite
        input (or an overflow in either channel) gives zero on both tracks for that robot.

        ``dt`` is the time this step integrates: None (the default) is the configured period
        ``config.dt``; a caller that missed periods passes the time that passed (see
        :meth:`Channel.step_timing`)."""
        xp = self._xp
        u_v, u_w, rejected = self._propose(v, omega, v_d, omega_d, dt)
        # without a rejected robot (the common case) the masks are skipped: the same values
        masked = rejected is not self._none
        u_l, u_r, u_v_a, u_w_a, self.last_step_saturated = track_commands(
            xp, u_v, u_w, rejected if masked else False, self._k.U, self._k.neg_U)
        if masked:
            self.rejected_steps = self.rejected_steps + rejected
        self.last_step_rejected = rejected
        self._commit(u_v_a, u_w_a)            # anti-windup and observer see the final clamp
        return u_l, u_r

    def _propose(self, v, omega, v_d, omega_d, dt=None):
        """Both channels' proposals and the robots rejected (``self._none`` if none): a pair of
        float channels, or the stacked channel of a batch."""
        if self._stacked is None:
            v, omega, v_d, omega_d = float(v), float(omega), float(v_d), float(omega_d)
            ok = (math.isfinite(v) and math.isfinite(omega) and math.isfinite(v_d)
                  and math.isfinite(omega_d))    # both channels reject together
            u_v = self.linear._propose(v, v_d, ok, self.linear.step_timing(dt))
            u_w = self.angular._propose(omega, omega_d, ok, self.angular.step_timing(dt))
            return u_v, u_w, self.linear.last_step_rejected or self.angular.last_step_rejected
        n = self.shape[0]
        y, y_ref = self._y, self._y_ref
        try:
            y[:n], y[n:], y_ref[:n], y_ref[n:] = v, omega, v_d, omega_d
        except ValueError:
            raise ValueError(f"v, omega, v_d, omega_d must be floats or arrays of shape "
                             f"{self.shape}") from None
        ok = np.isfinite(y) & np.isfinite(y_ref)
        if not _xp.all_true(ok):                 # both channels reject together
            bad = ~(ok[:n] & ok[n:])
            y[:n][bad] = y[n:][bad] = np.nan
            ok = np.isfinite(y)
        with np.errstate(all="ignore"):          # the stacked channel's own copies, finiteness known
            u = self._stacked._propose(y.copy(), y_ref.copy(), _xp.every_or_mask(ok),
                                       self._stacked.step_timing(dt))
        rej = self._stacked.last_step_rejected
        return u[:n], u[n:], self._none if rej is self._stacked._none else rej[:n] | rej[n:]

    def _commit(self, u_v, u_w):
        if self._stacked is None:
            self.linear.commit(u_v)
            self.angular.commit(u_w)
        else:
            self._stacked.commit(np.concatenate((u_v, u_w)))

    def reset(self) -> None:
        """Zero both channels' observers and integrators."""
        if self._stacked is not None:
            self._stacked.reset()
            return
        self.linear.reset()
        self.angular.reset()

    def set_gains(self, linear=None, angular=None, bumpless: bool = True) -> None:
        """Change either channel's gains (both validated before either changes)."""
        new = [None if g is None else _gain_values(g, self.shape) for g in (linear, angular)]
        if self._stacked is not None:
            if new != [None, None]:
                n = self.shape[0]
                old = self._stacked._g
                halves = [h if h is not None else _Checked({k: v[rows] for k, v in old.items()})
                          for h, rows in zip(new, (slice(0, n), slice(n, 2 * n)))]
                self._stacked.set_gains(_stack_halves(*halves), bumpless)
            return
        for ch, values in zip((self.linear, self.angular), new):
            if values is not None:
                ch.set_gains(ChannelGains(**values), bumpless)

    @property
    def disturbance(self):
        """``(z3_v, z3_w)``: the two ESOs' total-disturbance estimates."""
        return self.linear.disturbance, self.angular.disturbance


def _stack_halves(linear: dict, angular: dict) -> _Checked:
    """Two channels' validated gain arrays (N,) -> one stacked set (2N,), linear rows first."""
    return _Checked({k: np.concatenate((linear[k], angular[k])) for k in GAIN_NAMES})
