"""Localisation for guidance: the pose between fixes, predicted from the odometry twist.

Real localisation (RTK GNSS, a LiDAR localiser) gives a fix 5-20 times a second, with 1-3 cm of
noise, some tens of milliseconds late; its ``odom`` often holds the last fix until the next.
Fed to guidance as it is, the pose stands still between fixes and then jumps, and each jump of
the lateral error becomes a heading command. :class:`Localiser` gives guidance a pose at the
time of each guidance step instead:

- predict: the estimate moves with the odometry twist (eq. 1, :func:`kinematics.unicycle_step`);
- update: a new fix, taken ``fix_latency`` before its odometry stamp, is weighted against the
  prediction *at the time it was taken* (a Kalman filter on x, y, theta; the prediction at
  that time is kept in a short history), and the correction is carried to the present
  (latency compensation: the motion since then is kept, moved as a rigid body).

The filter follows filterpy's names (x, P, Q, R, K, y, S; Labbe, "Kalman and Bayesian Filters in
Python", ch. 6 and 11). The measurement is the pose itself (H = I); the covariance is kept
diagonal in the robot's frame (along and across its heading, and theta). The prediction errs
mostly along the heading (track skid reads as speed), much less across it (slip angle), so the
two get their own process noise; a round fix noise (R the same in x and y) stays round in any
frame. A heading error turns into a position error only through the distance travelled between
two fixes (a few cm at 0.5 m/s and 10 Hz); dropping that coupling, and the few hundredths of a
radian the robot turns between two fixes, makes P the same for every robot of a swarm (fixes
arrive at once for all), so one P serves the whole batch.

``mode`` 'direct' passes odom's pose through unchanged (for a localiser that already fuses
odometry: ``pose_hold`` false in the sensor presets). Floats for one robot, arrays for a swarm.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from .fix_noise import FixNoiseEstimate
from .kinematics import unicycle_step
from .params import as_dict, positive, spec, validate
from .xp import namespace, wrap_angle


@dataclasses.dataclass(frozen=True)
class LocalisationParams:
    """How guidance turns odom into a pose (the one home of these defaults)."""

    mode: str = spec("filter", choices=("filter", "direct"), doc="filter: predict between fixes "
                     "from the twist and weight each fix (Kalman); direct: odom's pose as it comes")
    fix_noise: float = positive(0.02, unit="m", doc="R: expected std of x and y of a fix (until "
                                "the fixes have shown theirs: noise_window)")
    fix_heading_noise: float = positive(0.02, unit="rad", doc="R: expected std of theta of a fix "
                                        "(likewise)")
    noise_window: float = spec(20.0, unit="s", lo=0.0, hi=600.0, doc="R estimated from the fixes "
                               "of the last this many seconds (the innovations' lag-1 "
                               "autocovariance); 0: R is fix_noise and fix_heading_noise")
    drift_along: float = positive(0.01, unit="m/sqrt(s)", doc="Q: growth of the std of the "
                                  "prediction along the robot's heading, std after 1 s (track "
                                  "skid reads as speed, encoder noise)")
    drift_cross: float = positive(0.01, unit="m/sqrt(s)", doc="Q: growth of its std across the "
                                  "heading, std after 1 s (slip angle; chosen in closed loop, "
                                  "docs/localisation.md)")
    heading_drift: float = positive(0.03, unit="rad/sqrt(s)", doc="Q: growth of the heading std "
                                    "of the prediction, std after 1 s")
    fix_latency: float = spec(0.0, unit="s", lo=0.0, hi=1.0, doc="a new fix was taken this long "
                              "before the stamp of the odom that first carries it (0: odom is "
                              "stamped when the fix was taken)")
    history: float = positive(0.5, unit="s", hi=10.0, doc="how far back predictions are kept: an "
                              "older fix is refused (counted)")
    max_prediction: float = positive(1.0, unit="s", doc="predict at most this long past the last "
                                     "odom (then the pose is held)")
    fix_timeout: float = positive(2.0, unit="s", doc="no new fix for this long: no pose (NaN; "
                                  "guidance commands zero) until the next fix")

    def __post_init__(self):
        if self.history <= self.fix_latency:
            raise ValueError(f"'history' ({self.history} s) must exceed 'fix_latency' "
                             f"({self.fix_latency} s): every fix would be older than the history")


def _sq(value):
    return value * value


class Localiser:
    """``odometry(stamp, x, y, theta, v, omega)`` for each odom message; ``pose(t)`` for guidance.

    State: the estimate (x, y, theta) at ``self.t``, its covariance (diagonal in the robot's
    frame: ``P_along``, ``P_cross``, ``P_theta``), the last twist, and the predictions of the
    last ``history`` seconds. Before the first fix :meth:`pose` returns NaN (guidance then
    commands zero). One robot's input must be finite (a ValueError names it); the caller
    screens a swarm's.
    """

    def __init__(self, params: LocalisationParams | None = None, motion=unicycle_step):
        self.params = params if params is not None else LocalisationParams()
        #: the prediction's motion, :func:`kinematics.unicycle_step` (or the same compiled over
        #: a swarm: core/compiled.py)
        self.motion = motion
        self.reset()

    @property
    def params(self) -> LocalisationParams:
        return self._params

    @params.setter
    def params(self, params: LocalisationParams) -> None:
        """New parameters from the next message on (the estimate is kept)."""
        self._params = validate(LocalisationParams, as_dict(params), where="LocalisationParams")
        if hasattr(self, "noise"):
            self.noise.window = self._params.noise_window

    @property
    def fix_variances(self):
        """R in use: (variance of x and y, variance of theta) of a fix, the configured
        ``fix_noise``/``fix_heading_noise`` squared, or blended with what the fixes of the
        last ``noise_window`` showed (core/fix_noise.py)."""
        p = self._params
        R, R_th = _sq(p.fix_noise), _sq(p.fix_heading_noise)
        if p.noise_window > 0.0:
            R, R_th = self.noise.variances(R, R_th)
        return R, R_th

    def reset(self) -> None:
        """Forget the estimate, its history and the counters."""
        self.x = None                 # (x, y, theta) at self.t, None before the first fix
        self.t = -math.inf
        self.twist = (0.0, 0.0)       # v, omega of the last odom
        self.twist_t = -math.inf      # stamp of the last odom
        self.P_along = self.P_cross = self.P_theta = math.inf
        self.P_cross_fix = math.inf   # P_cross just after the last fix
        self._last_fix = None         # odom's pose of the last message (new fix = it changed)
        self._history: deque = deque()   # (t, x, y, theta) of past predictions, oldest first
        self.fix_t = -math.inf        # when the last fix was taken
        self.fixes = 0
        self.old_fixes = 0            # refused: taken before the kept history
        self.noise = FixNoiseEstimate(self._params.noise_window)   # R from the fixes

    # ---- outputs -------------------------------------------------------------------------
    @property
    def position_std(self) -> float:
        """Expected std of the lateral position guidance is given (m): the filter's across the
        heading after its last fix, or the fix's own in 'direct' mode."""
        if self._params.mode == "direct":
            return self._params.fix_noise
        if not math.isfinite(self.P_cross_fix):
            return math.sqrt(self.fix_variances[0])
        return math.sqrt(self.P_cross_fix)

    def fix_age(self, t: float) -> float:
        """Seconds since the last fix was taken (inf before the first)."""
        return float(t) - self.fix_t

    def pose(self, t: float):
        """The estimate at time ``t`` (s, the clock of the odom stamps): (x, y, theta); NaN
        before the first fix and when the last is older than ``fix_timeout``."""
        if self.x is None or self.fix_age(t) > self._params.fix_timeout:
            return math.nan, math.nan, math.nan
        if self._params.mode == "direct":
            return self.x
        self._predict(min(float(t), self.twist_t + self._params.max_prediction))
        return self.x

    # ---- input ---------------------------------------------------------------------------
    def odometry(self, stamp: float, x, y, theta, v, omega) -> bool:
        """One odom message stamped ``stamp`` (s): its twist drives the prediction from now on;
        its pose, if it differs from the last message's, is a new fix. True for a new fix."""
        stamp = float(stamp)
        fix = (x, y, theta)
        if not isinstance(x, np.ndarray) and not all(math.isfinite(a) for a in (stamp, x, y, theta, v, omega)):
            raise ValueError(f"Localiser.odometry: non-finite input stamp={stamp}, x={x}, y={y}, "
                             f"theta={theta}, v={v}, omega={omega}")
        if self._params.mode == "direct":
            self.x, self.t, self.twist, self.twist_t = fix, stamp, (v, omega), stamp
            self.fix_t = stamp - self._params.fix_latency
            self.fixes += 1
            return True
        if self.x is not None:
            self._predict(stamp)           # with the twist that held until this message
        self.twist, self.twist_t = (v, omega), max(stamp, self.twist_t)
        last, self._last_fix = self._last_fix, fix
        new = last is None or _changed(last, fix)
        if new is False:
            return False
        if self.x is None:
            self._start(stamp, fix)
        else:
            self._update(stamp - self._params.fix_latency, fix, new)
        return True

    # ---- the filter --------------------------------------------------------------------------
    def _start(self, stamp, z) -> None:
        """The first fix: the estimate, taken ``fix_latency`` before ``stamp``, moved to it."""
        p = self._params
        t = stamp - p.fix_latency
        self.x, self.t, self.fix_t = z, t, t
        R, R_th = self.fix_variances
        self.P_along = self.P_cross = R                                       # P = R
        self.P_theta = R_th
        self.noise.break_chain()
        self.P_cross_fix = self.P_cross
        self._history.append((t, *z))
        self._predict(stamp)
        self.fixes += 1

    def _predict(self, t) -> None:
        """x = f(x, u) (eq. 1) and P = P + Q dt, from self.t to ``t`` (never backwards)."""
        dt = t - self.t
        if not dt > 0.0:
            return
        p = self._params
        self.x = self.motion(*self.x, *self.twist, dt)          # x = f(x, u)
        self.P_along += _sq(p.drift_along) * dt                 # P = F P F' + Q, F = I
        self.P_cross += _sq(p.drift_cross) * dt
        self.P_theta += _sq(p.heading_drift) * dt
        self.t = t
        h = self._history
        h.append((t, *self.x))
        while len(h) > 2 and h[1][0] < t - p.history:
            h.popleft()

    def _prediction_at(self, t_fix):
        """The prediction at ``t_fix``, between the two kept predictions around it (None: older
        than the history)."""
        if t_fix >= self.t:
            return self.x
        h = self._history
        for i in range(len(h) - 2, -1, -1):
            t0, *a = h[i]
            if t0 <= t_fix:
                t1, *b = h[i + 1]
                f = (t_fix - t0) / (t1 - t0)     # t1 > t_fix >= t0
                return tuple(ai + f * (bi - ai) for ai, bi in zip(a, b))
        return None

    def _update(self, t_fix, z, new) -> None:
        """Weight fix ``z`` taken at ``t_fix`` against the prediction then; carry it to now."""
        p = self._params
        x_f = self._prediction_at(t_fix)
        if x_f is None:
            self.old_fixes += 1
            return
        R, R_th = self.fix_variances
        S_a, S_c, S_th = self.P_along + R, self.P_cross + R, self.P_theta + R_th   # S = H P H' + R
        K_a, K_c, K_th = self.P_along / S_a, self.P_cross / S_c, self.P_theta / S_th  # K = P H' S^-1
        xp = namespace(z[0], z[1], z[2], x_f[2])
        y_x, y_y = z[0] - x_f[0], z[1] - x_f[1]                              # y = z - H x
        y_th = wrap_angle(xp, z[2] - x_f[2])
        c, s = xp.cos(x_f[2]), xp.sin(x_f[2])
        y_a, y_c = c * y_x + s * y_y, c * y_y - s * y_x     # y in the robot's frame (R is round)
        if new is not True:                                 # a swarm: only robots with a new fix
            y_a, y_c, y_th = (np.where(new, e, 0.0) for e in (y_a, y_c, y_th))
        d_a, d_c = K_a * y_a, K_c * y_c                     # x = x + K y
        corrected = (x_f[0] + c * d_a - s * d_c, x_f[1] + s * d_a + c * d_c, x_f[2] + K_th * y_th)
        self.P_along, self.P_cross, self.P_theta = ((1.0 - K_a) * self.P_along, (1.0 - K_c) * self.P_cross,
                                                    (1.0 - K_th) * self.P_theta)  # P = (I - K H) P
        self.P_cross_fix = self.P_cross
        if new is True:
            self.noise.add(t_fix, (y_x, y_y, y_th),
                           (z[0] - corrected[0], z[1] - corrected[1], wrap_angle(xp, z[2] - corrected[2])),
                           x_f[2])
        else:
            self.noise.break_chain()
        # Latency compensation: the motion predicted since t_fix, moved with the corrected pose.
        move = _rigid(x_f, corrected)
        self.x = move(self.x)
        h = self._history
        for i in range(len(h) - 1, -1, -1):       # the predictions after t_fix, newest first
            t_i, *pose = h[i]
            if t_i <= t_fix:
                break
            h[i] = (t_i, *move(pose))
        self.fix_t = max(self.fix_t, t_fix)
        self.fixes += 1


def _is_array(a) -> bool:
    return isinstance(a, np.ndarray)


def _changed(last, fix):
    """True/False for one robot; for a swarm a mask (or False when no robot's pose changed)."""
    if not any(_is_array(a) for a in fix):
        return last != fix
    mask = (np.asarray(last[0]) != fix[0]) | (np.asarray(last[1]) != fix[1]) | (np.asarray(last[2]) != fix[2])
    if not mask.any():
        return False
    return True if mask.all() else mask


def _rigid(frm, to):
    """The planar rigid motion that takes pose ``frm`` onto pose ``to``, as a function of a pose."""
    d_theta = to[2] - frm[2]
    if _is_array(d_theta):
        c, s = np.cos(d_theta), np.sin(d_theta)
    else:
        c, s = math.cos(d_theta), math.sin(d_theta)

    def move(pose):
        dx, dy = pose[0] - frm[0], pose[1] - frm[1]
        return to[0] + c * dx - s * dy, to[1] + s * dx + c * dy, pose[2] + d_theta
    return move
