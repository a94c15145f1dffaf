"""One SM-ADRC velocity channel (paper §3.2): the period of the equations of :mod:`.eso` and
:mod:`.sliding_mode` for one velocity (v or omega), with the reference prefilter (ADRC's
tracking differentiator in first-order form), the rejection of non-finite inputs, anti-windup
and the bumpless gain change, for one robot (floats) or a swarm (arrays).

The period is a set of plain functions against ``xp`` (:func:`channel_propose`,
:func:`channel_commit`) that :class:`Channel` calls and core/compiled.py compiles; the
decisions against the paper are explained in ``docs/smadrc.md``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from . import xp as _xp
from .channel_params import ChannelGains, ControllerConfig, GAIN_NAMES, validated_gains
from .eso import eso2, nleso
from .sliding_mode import control, nlsef, nlsef_first_order, sfal_inverse, sliding_rate
from .xp import every_or_mask as _every_or_mask

SCALAR = _xp.SCALAR


# ------------------------------------------------------------ one channel's period, as functions
# The channel's control flow (fresh start, prefilter, rejection, anti-windup), written once
# against ``xp`` like the equations: :class:`Channel` calls them on floats or arrays, and the
# compiled swarm (core/compiled.py) calls the same functions on one robot's floats. Flags that are uniform over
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



def _all_equal(xp, old: dict, new: dict):
    """Per robot: every gain of ``new`` equals the one in ``old`` (a bool, or a bool array)."""
    same = True
    for name in GAIN_NAMES:
        same = xp.logical_and(same, old[name] == new[name])
    return same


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
        #: ``last_step_rejected`` is this very object (False, or a read-only all-False mask) when
        #: the last step rejected no robot: a caller tests ``is`` instead of scanning the mask.
        self.none_rejected = self._none
        self._set(validated_gains(gains, shape))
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
        new = validated_gains(gains, self.shape)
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
            return self.propose_checked(y, y_ref, math.isfinite(y) and math.isfinite(y_ref), timing)
        y, y_ref = self._batch(y, "y"), self._batch(y_ref, "y_ref")
        with np.errstate(all="ignore"):
            return self.propose_checked(y, y_ref, _xp.every_or_mask(np.isfinite(y) & np.isfinite(y_ref)),
                                 timing)

    def _batch(self, value, name):
        value = np.array(value, dtype=float)      # a copy: the state must not alias a caller's array
        if value.shape != self.shape:
            value = np.broadcast_to(value, self.shape) if value.ndim == 0 else None
            if value is None:
                raise ValueError(f"{name} must have shape {self.shape}")
        return value

    def propose_checked(self, y, y_ref, ok, timing):
        """:meth:`propose` on inputs already made the channel's own (floats, or fresh arrays of its
        shape) whose finiteness is known: ``ok`` True if all are finite, else the mask;
        ``timing``: :meth:`step_timing`'s constants. A caller that checks inputs for several
        channels at once (:class:`~.smadrc.VelocityController`) calls this."""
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
