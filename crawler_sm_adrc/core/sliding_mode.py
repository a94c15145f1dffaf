"""The sliding-mode part of the SM-ADRC channel (paper §3.2): the smoothed sign and sfal
(eq. 32-33), the integral terminal sliding surface's integrand (eq. 25), the nonlinear state
error feedback NLSEF (eq. 34) and the control law with the disturbance estimate removed (eq. 35).

Written against the ``xp`` namespace like :mod:`.eso`: floats for one robot, arrays for a swarm,
compiled as they are by core/compiled.py. The signs chosen against the paper's print are
explained in ``docs/smadrc.md``.
"""

from __future__ import annotations

import numpy as np


def smooth_sign(xp, x, eps0):
    """The smoothed sign of eq. 32, corrected (docs/smadrc.md): ``2/(1+exp(-x/eps0)) - 1``,
    evaluated as the equal ``tanh(x/(2 eps0))``, which never overflows."""
    return xp.tanh(x / (2.0 * eps0))


def sfal(xp, x, a, delta, eps0):
    """eq. 33, fal with sgn -> smooth_sign: ``|x|^a ssign(x)`` for ``|x| > delta``,
    ``delta^a ssign(x)`` inside (the branch made continuous at ``|x| = delta``); odd."""
    return xp.maximum(xp.abs(x), delta) ** a * smooth_sign(xp, x, eps0)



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
