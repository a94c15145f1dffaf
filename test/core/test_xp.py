"""The float/array namespace: the scalar path gives numpy's values (NaN, inf and signed zeros
included), wrap_angle and clip on both paths, and the mask reductions."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crawler_sm_adrc.core import xp

# Every float a measurement, a gain or an intermediate can be: NaN, +-inf, +-0, subnormals.
any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
# Arrays long enough for numpy's SIMD loops and their tails.
columns = st.integers(1, 40)

# Transcendental functions round as libm does on the scalar path and as numpy's SIMD loops do
# on arrays (measured here: tanh up to 3 ulp apart, arctan 1, sin and cos 0); everything else is
# exact. Either way, NaN and the infinities must be the same on both paths.
ULP = 4
TRANSCENDENTAL = {"tanh", "arctan", "sin", "cos"}
UNARY = {"abs", "tanh", "arctan", "sin", "cos", "ceil", "sign", "isfinite", "zeros_like",
         "logical_not"}
BINARY = {"minimum", "maximum", "logical_and", "logical_or"}
TERNARY = {"clip", "where"}


def scalar_functions():
    return {name for name in dir(xp.SCALAR)
            if not name.startswith("_") and callable(getattr(xp.SCALAR, name))}


def test_every_function_of_the_namespace_is_checked_against_numpy():
    assert scalar_functions() == UNARY | BINARY | TERNARY
    assert xp.SCALAR.pi == np.pi


def assert_same(name, scalar, array):
    """One scalar result against numpy's element: the same value, NaN for NaN, the sign of a
    zero; transcendental functions within ULP ulp."""
    want = array.item()
    assert type(scalar) in (bool, float), f"{name} returned a {type(scalar).__name__}"
    if isinstance(want, bool) or isinstance(scalar, bool):
        assert scalar is want, f"{name}: {scalar!r} != numpy's {want!r}"
        return
    if math.isnan(want) or math.isnan(scalar):
        assert math.isnan(want) and math.isnan(scalar), f"{name}: {scalar!r} != numpy's {want!r}"
        return
    if name in TRANSCENDENTAL and math.isfinite(want):
        tol = ULP * np.spacing(max(abs(want), abs(scalar)))
        assert abs(scalar - want) <= tol, f"{name}: {scalar!r} vs numpy's {want!r}"
    else:
        assert scalar == want, f"{name}: {scalar!r} != numpy's {want!r}"
    if scalar == 0.0:
        assert math.copysign(1.0, scalar) == math.copysign(1.0, want), \
            f"{name}: {scalar!r} != numpy's {want!r} (sign of zero)"


def columns_of(n_args):
    return columns.flatmap(lambda n: st.tuples(*[st.lists(any_float, min_size=n, max_size=n)] * n_args))


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(UNARY)), cols=columns_of(1))
def test_unary_functions_agree_with_numpy(name, cols):
    (x,) = cols
    with np.errstate(all="ignore"):
        array = getattr(np, name)(np.array(x))
    for i, v in enumerate(x):
        assert_same(name, getattr(xp.SCALAR, name)(v), array[i])


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(BINARY)), cols=columns_of(2))
def test_binary_functions_agree_with_numpy_in_either_order(name, cols):
    a, b = cols
    for first, second in ((a, b), (b, a)):
        array = getattr(np, name)(np.array(first), np.array(second))
        for i in range(len(a)):
            assert_same(name, getattr(xp.SCALAR, name)(first[i], second[i]), array[i])


@settings(max_examples=300, deadline=None)
@given(cols=columns_of(3))
def test_clip_agrees_with_numpy_and_with_the_array_path(cols):
    x, lo, hi = cols
    with np.errstate(all="ignore"):
        want = np.clip(np.array(x), np.array(lo), np.array(hi))
        fast = xp.clip(np, np.array(x), np.array(lo), np.array(hi))
    for i in range(len(x)):
        one = xp.clip(xp.SCALAR, x[i], lo[i], hi[i])
        assert_same("clip", xp.SCALAR.clip(x[i], lo[i], hi[i]), want[i])
        assert_same("clip", one, want[i])
        assert_same("clip", one, fast[i])


@settings(max_examples=300, deadline=None)
@given(cols=columns_of(3))
def test_where_agrees_with_numpy_for_any_condition(cols):
    cond, a, b = cols           # a float condition: numpy's truth (NaN is true, -0.0 false)
    want = np.where(np.array(cond), np.array(a), np.array(b))
    for i in range(len(a)):
        assert_same("where", xp.SCALAR.where(cond[i], a[i], b[i]), want[i])
        assert_same("where", xp.SCALAR.where(bool(cond[i]), a[i], b[i]), want[i])


def test_the_reported_disagreements_are_gone():
    S = xp.SCALAR
    assert math.isnan(S.minimum(math.nan, 1.0)) and math.isnan(S.minimum(1.0, math.nan))
    assert math.isnan(S.maximum(math.nan, 1.0)) and math.isnan(S.maximum(1.0, math.nan))
    assert math.isnan(S.clip(math.nan, 0.0, 1.0)) and math.isnan(S.sign(math.nan))
    assert math.isnan(S.sin(math.inf)) and math.isnan(S.cos(-math.inf))
    assert S.ceil(math.inf) == math.inf and type(S.ceil(2.5)) is float


@settings(max_examples=500, deadline=None)
@given(angle=st.floats(-50.0, 50.0))
def test_wrap_angle_lands_in_the_half_open_interval_and_keeps_the_direction(angle):
    w = xp.wrap_angle(xp.SCALAR, angle)
    assert -math.pi < w <= math.pi
    assert abs(math.cos(w) - math.cos(angle)) < 1e-12
    assert abs(math.sin(w) - math.sin(angle)) < 1e-12
    k = (angle - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9


@settings(max_examples=300, deadline=None)
@given(x=st.lists(any_float, min_size=1, max_size=40))
def test_wrap_angle_is_the_same_on_floats_and_arrays(x):
    with np.errstate(all="ignore"):
        arr = xp.wrap_angle(np, np.array(x))
    for i, v in enumerate(x):
        assert_same("wrap_angle", xp.wrap_angle(xp.SCALAR, v), arr[i])


def test_wrap_angle_ends_of_the_interval():
    assert xp.wrap_angle(xp.SCALAR, math.pi) == math.pi
    assert xp.wrap_angle(xp.SCALAR, -math.pi) == math.pi
    assert xp.wrap_angle(xp.SCALAR, 0.0) == 0.0
    assert xp.wrap_angle(xp.SCALAR, 3 * math.pi) == math.pi


def test_mask_reductions_agree_with_numpy():
    for mask in (np.zeros(0, bool), np.ones(5, bool), np.array([True, False]), np.zeros((2, 3), bool)):
        assert xp.all_true(mask) == bool(mask.all())
        assert xp.any_true(mask) == bool(mask.any())
    assert xp.true_like(np, np.zeros(3)).tolist() == [True] * 3 and xp.true_like(xp.SCALAR, 1.0) is True


@pytest.mark.parametrize("values", [(1.0, 2.0), (np.zeros(2), 1.0), (1.0, np.zeros(3))])
def test_namespace_is_numpy_when_any_value_is_an_array(values):
    want = np if any(isinstance(v, np.ndarray) for v in values) else xp.SCALAR
    assert xp.namespace(*values) is want
