"""SM-ADRC velocity controller (paper §3.2): the linear and angular channels mixed into the two
track commands (eq. 10), for one robot (floats) or a swarm (arrays).

The parts, one module each as the paper builds them:

- :mod:`.eso`: fal (eq. 31), the NLESO (eq. 30) and its second-order form;
- :mod:`.sliding_mode`: smooth sign and sfal (eq. 32-33), the sliding surface (eq. 25), NLSEF
  (eq. 34) and the control law (eq. 35);
- :mod:`.channel`: one :class:`Channel` regulating one velocity with them;
- :mod:`.channel_params`: :class:`ChannelGains` and :class:`ControllerConfig`;
- here: the two-track clamp (:func:`track_commands`) and :class:`VelocityController`.

Every name of those modules that callers use is importable from here too. Decisions against the
paper (signs, ESO order, sub-steps, anti-windup, bumpless gain change) are explained in
``docs/smadrc.md``.
"""

from __future__ import annotations

import math

import numpy as np

from . import xp as _xp
from .channel import (Channel, SCALAR, _guarded_period, channel_commit, channel_period,  # noqa: F401
                      channel_propose, channel_u0)
from .channel_params import (GAIN_NAMES, ChannelGains, ControllerConfig,  # noqa: F401
                             ValidatedGains, stack_gains, validated_gains)
from .eso import _where, eso2, fal, nleso  # noqa: F401
from .kinematics import track_commands as mix_tracks
from .params import ParameterError  # noqa: F401
from .sliding_mode import (control, nlsef, nlsef_first_order, sfal, sfal_inverse,  # noqa: F401
                           sliding_rate, smooth_sign)
from .xp import clip as _clip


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
    u_l, u_r = mix_tracks(u_v_a, u_w_a)                        # eq. 10
    return u_l, u_r, u_v_a, u_w_a, saturated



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
        return {k: v[self._rows] for k, v in self._ch.gains.items()}     # gains: copies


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
            halves = (validated_gains(linear, probe.shape), validated_gains(angular, probe.shape))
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
            u_v = self.linear.propose_checked(v, v_d, ok, self.linear.step_timing(dt))
            u_w = self.angular.propose_checked(omega, omega_d, ok, self.angular.step_timing(dt))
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
            u = self._stacked.propose_checked(y.copy(), y_ref.copy(), _xp.every_or_mask(ok),
                                       self._stacked.step_timing(dt))
        rej = self._stacked.last_step_rejected
        return u[:n], u[n:], self._none if rej is self._stacked.none_rejected else rej[:n] | rej[n:]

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
        new = [None if g is None else validated_gains(g, self.shape) for g in (linear, angular)]
        if self._stacked is not None:
            if new != [None, None]:
                n = self.shape[0]
                old = self._stacked.gains
                halves = [h if h is not None else ValidatedGains({k: v[rows] for k, v in old.items()})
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

    @property
    def stacked(self) -> Channel | None:
        """A batch's one :class:`Channel` of 2N rows (linear rows first); None for one robot."""
        return self._stacked


def _stack_halves(linear: dict, angular: dict) -> ValidatedGains:
    """Two channels' validated gain arrays (N,) -> one stacked set (2N,), linear rows first."""
    return ValidatedGains({k: np.concatenate((linear[k], angular[k])) for k in GAIN_NAMES})
