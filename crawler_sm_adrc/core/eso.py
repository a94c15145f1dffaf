"""The extended state observers of the SM-ADRC channel (paper §3.2): Han's fal (eq. 31), the
third-order NLESO (eq. 30) and its second-order reduction (``eso_order`` 2, a first-order loop).

Each equation is one plain function, in the paper's form, with its number, written against the
``xp`` namespace (:mod:`.xp`): the same function runs on Python floats (one robot) and on arrays
``(N,)`` (a swarm), and core/compiled.py compiles it as it is. Decisions against the paper (ESO
order, sub-steps) are explained in ``docs/smadrc.md``.
"""

from __future__ import annotations


def fal(xp, x, a, delta):
    """Han's fal (eq. 31): ``|x|^a sgn(x)`` for ``|x| > delta``, ``x / delta^(1-a)`` inside."""
    return x * xp.maximum(xp.abs(x), delta) ** (a - 1.0)   # both branches in one expression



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
