"""The noise of localisation fixes, estimated from what the filter sees of them (its R).

Between two fixes z_{k-1}, z_k the filter predicts with the odometry. Its innovation at fix k is
``y_k = z_k - x_pred_k`` and its residual after the update ``r_k = z_k - x_post_k``. Since
``x_pred_k = x_post_{k-1} + (odometry motion)``, the difference

    d_k = y_k - r_{k-1} = (z_k - z_{k-1}) - (odometry motion) = n_k - n_{k-1} - e_k

holds the fix noise n (white, variance R) and the odometry's error over one fix period e
(its skid bias changes slowly; its random part is far smaller than a fix's noise), whatever the
gain K was. Its lag-1 autocovariance is therefore ``-R`` (the n_{k-1} shared by d_{k-1} and
d_k), free of the odometry's bias (the window's mean is removed) and of how well Q was guessed:
the simplest case of autocovariance least squares (Odelson, Rajamani and Rawlings,
Automatica 42, 2006). The innovations' own covariance (``P + R``, Mehra 1970) would count the
odometry's bias as fix noise, and trust the fixes less exactly when the prediction drifts.

The configured noise is a prior worth ``PRIOR_FIXES`` differences: R is the blend
``(n0 R0 + N R_window) / (n0 + N)`` with N the differences seen since the start (the window's
estimate stands for all of them), n0 = ``PRIOR_FIXES``. With the right prior this keeps the
estimate's own scatter out of the filter (20 s at 10 Hz hold only 200 differences; their R
scatters by about 12 %); a wrong one fades: at 20 Hz it weighs 20 % after 20 s, 8 % after
1 min, 2 % after 4 min.

A swarm (arrays) pools its robots: they share one sensor model, and one R keeps one P for the
whole swarm (core/localisation.py).
"""

from __future__ import annotations

from collections import deque

import numpy as np

PRIOR_FIXES = 100     # the configured R weighs as much as this many fixes' differences
FLOOR = 1e-4 ** 2     # R stays > 0 (noiseless fixes: trusted almost fully), as simulate's floor


class FixNoiseEstimate:
    """:meth:`add` for each fix; :meth:`variances` gives (R of x and y, R of theta), blended
    with the configured ones.

    ``window`` (s): only the differences of the last this many seconds count.
    """

    def __init__(self, window: float):
        self.window = float(window)
        self.reset()

    def break_chain(self) -> None:
        """The next fix has no usable predecessor (the start, a reset, a fix not taken by all
        robots of a swarm): its difference is not formed."""
        self._last_residual = None

    def reset(self) -> None:
        self._d: deque = deque()       # (t, d along, d across, d theta) of the window, oldest first
        self._sum = 0.0                # sum of the window's d (per component)
        self._lag = 0.0                # sum of d_k d_(k-1) over its consecutive pairs
        self.seen = 0                  # differences since the start
        self.break_chain()

    def add(self, t: float, innovation, residual, heading) -> None:
        """One fix taken at ``t``: its innovation y and residual r (x, y, theta in the world
        frame; theta wrapped), and the robot's heading then. The difference is kept in the
        robot's frame, where the odometry's skid bias stays along the heading and the
        window's mean removes it (in the world frame it turns with the robot)."""
        last, self._last_residual = self._last_residual, residual
        if last is None:
            return
        dx, dy, dth = (np.asarray(y, dtype=float) - np.asarray(r, dtype=float)
                       for y, r in zip(innovation, last))
        c, s = np.cos(heading), np.sin(heading)
        d = np.stack([c * dx + s * dy, c * dy - s * dx, dth])       # (3,) or (3, N)
        if self._d:
            self._lag = self._lag + d * self._d[-1][1]
        self._d.append((t, d))
        self.seen += 1
        self._sum = self._sum + d
        while self._d[0][0] < t - self.window:        # running sums: no pass over the window
            _, old = self._d.popleft()
            self._sum = self._sum - old
            self._lag = self._lag - old * self._d[0][1]

    @property
    def count(self) -> int:
        """Differences in the window."""
        return len(self._d)

    def variances(self, R_pos: float, R_theta: float):
        """(R of x and y, R of theta): the window's estimate blended with the configured
        ``R_pos``, ``R_theta`` (weight ``PRIOR_FIXES`` against the differences seen)."""
        n = len(self._d) - 1                          # consecutive pairs
        if n < 2:
            return R_pos, R_theta
        m = self._sum / (n + 1)                       # the window's mean, removed
        first, last = self._d[0][1], self._d[-1][1]
        cov = (self._lag - m * (2.0 * self._sum - first - last)) / n + m * m
        lag1 = -cov                                   # R per component (and robot)
        if lag1.ndim > 1:
            lag1 = lag1.mean(axis=-1)                 # a swarm: pooled
        est_pos, est_th = 0.5 * (lag1[0] + lag1[1]), lag1[2]
        w = self.seen / (self.seen + PRIOR_FIXES)
        return (max(FLOOR, float((1 - w) * R_pos + w * est_pos)),
                max(FLOOR, float((1 - w) * R_theta + w * est_th)))
