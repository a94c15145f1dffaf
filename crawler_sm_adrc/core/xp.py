"""One set of equations for one robot (Python floats) and for a swarm (numpy arrays).

The control step of a single robot must run in tens of microseconds, where numpy's per-call
overhead on tiny arrays dominates; the tuner needs the same equations over arrays of particles.
So every equation in the core is written once against a small namespace ``xp`` and evaluated
either with :data:`SCALAR` (``math`` on floats) or with numpy (arrays of any shape).
``namespace(*values)`` picks the right one.

:data:`SCALAR` gives numpy's values, NaN, infinities and signed zeros included, so a robot
alone and the same robot in a swarm take the same branches: ``minimum`` and ``maximum``
propagate NaN whichever side it is on, ``sin(inf)`` is NaN rather than an exception, ``ceil``
returns a float. The transcendental functions round as libm does, which is within a few ulp
of numpy's own SIMD loops (test/core/test_xp.py states the bound).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np


def _nan_for_infinity(f):
    """``math``'s f with numpy's NaN where math raises (f(+-inf) for sin, cos)."""
    def f_or_nan(x):
        try:
            return f(x)
        except ValueError:
            return math.nan
    return staticmethod(f_or_nan)


class _ScalarNamespace:
    """The subset of numpy's functions the core uses, on Python floats."""

    pi = math.pi
    abs = staticmethod(abs)
    tanh = staticmethod(math.tanh)
    arctan = staticmethod(math.atan)
    isfinite = staticmethod(math.isfinite)
    sin = _nan_for_infinity(math.sin)
    cos = _nan_for_infinity(math.cos)

    @staticmethod
    def ceil(x):
        try:
            return math.copysign(math.ceil(x), x)     # a float; ceil(-0.5) is -0.0
        except (ValueError, OverflowError):           # NaN, +-inf are their own ceiling
            return x

    @staticmethod
    def sign(x):
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else x))  # NaN: NaN

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    # numpy's rule: the first argument if it wins or is NaN, else the second (so NaN on either
    # side gives NaN, and of two equal zeros the second)
    @staticmethod
    def minimum(a, b):
        return a if (a < b or a != a) else b

    @staticmethod
    def maximum(a, b):
        return a if (a > b or a != a) else b

    @staticmethod
    def clip(x, lo, hi):
        x = x if (x > lo or x != x) else lo      # maximum(x, lo)
        return x if (x < hi or x != x) else hi   # then minimum(., hi), as np.clip

    @staticmethod
    def zeros_like(x):
        return 0.0

    @staticmethod
    def logical_and(a, b):
        return bool(a and b)

    @staticmethod
    def logical_or(a, b):
        return bool(a or b)

    @staticmethod
    def logical_not(a):
        return not a


SCALAR = _ScalarNamespace()


def namespace(*values):
    """``numpy`` if any value is an ndarray, else the scalar namespace."""
    for value in values:
        if isinstance(value, np.ndarray):
            return np
    return SCALAR


def clip(xp, x, lo, hi):
    """``xp.clip``; on arrays as ``np.minimum(np.maximum(x, lo), hi)``, which is what np.clip
    computes (NaN propagates through both) at half the cost of np.clip's Python wrapper."""
    if xp is np:
        return np.minimum(np.maximum(x, lo), hi)
    return xp.clip(x, lo, hi)


_TWO_PI = 2.0 * math.pi
_PI_0D, _TWO_PI_0D = np.array(math.pi), np.array(_TWO_PI)   # 0-d: see step_constants


def wrap_angle(xp, angle):
    """Wrap an angle to (-pi, pi]: ``angle - 2 pi k`` with the one integer k that lands there
    (exact to rounding of the subtraction; arctan2(sin, cos) costs three transcendental calls)."""
    if xp is np:
        return angle - _TWO_PI_0D * np.ceil((angle - _PI_0D) / _TWO_PI_0D)
    return angle - _TWO_PI * xp.ceil((angle - math.pi) / _TWO_PI)


def true_like(xp, x):
    """True, or an all-True bool array of x's shape."""
    return True if xp is SCALAR else np.ones(np.shape(x), dtype=bool)


def all_true(mask) -> bool:
    """``bool(mask.all())`` for a bool array, at a third of the cost (no Python wrapper)."""
    return np.count_nonzero(mask) == np.size(mask)


def any_true(mask) -> bool:
    """``bool(mask.any())`` for a bool array, at a third of the cost."""
    return np.count_nonzero(mask) > 0


def step_constants(batched: bool, **values) -> SimpleNamespace:
    """A step's constants: floats for one robot; 0-d arrays for a swarm, because numpy combines an
    array with a 0-d array in about 70 % of the work it takes with a Python float (no weak-scalar
    promotion), to the same values."""
    if batched:
        return SimpleNamespace(**{k: np.array(float(v)) for k, v in values.items()})
    return SimpleNamespace(**{k: float(v) for k, v in values.items()})


def every_or_mask(mask):
    """True if every element of ``mask`` (a bool or a bool array) is true, else ``mask``: code
    that tests ``ok is True`` then skips its masks in the common case, for one robot or many."""
    if not isinstance(mask, np.ndarray):
        return bool(mask)
    return True if all_true(mask) else mask
