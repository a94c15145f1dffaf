"""Reference paths: waypoints -> uniform arc-length samples, U/V generators, files, nearest point.

A :class:`Path` resamples a polyline of waypoints at a uniform arc-length spacing ``h`` and keeps,
per sample, the position, the tangent angle alpha (unwrapped, so interpolating it never passes
through a +-pi jump) and the curvature kappa (positive = turning left). Between samples the path
is the straight chord, parametrised linearly in ``s``.

:func:`project` is the nearest point the guidance needs (paper §3.1, P in eq. 14). It searches
only the arc-length window ``[s_hint - back, s_hint + ahead]`` around the previous progress, so
it never jumps to the other leg of a U (or of a V near its tip) when the robot deviates, and its
cost depends on the window, not on the path's length. It takes one robot (floats) or many
(arrays of the same shape, each robot with its own ``s_hint``) and gives the same numbers.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
from pathlib import Path as _FsPath
from typing import NamedTuple

import numpy as np
import yaml

from . import xp as _xp
from .xp import clip as _clip
from .params import positive, validate

# Waypoints closer than this to the previous kept one are the same point (duplicates).
_DUPLICATE_TOLERANCE = 1e-9  # m
# A path resamples to at most this many samples (20 km at 1 cm, about 260 MB): a far-off waypoint
# (a typo, a wrong unit) is refused instead of stalling or exhausting the robot's computer.
_MAX_SAMPLES = 2_000_000


@dataclasses.dataclass(frozen=True)
class PathParams:
    """How waypoints become a path (the one home of these defaults)."""

    spacing: float = positive(0.01, unit="m", doc="arc-length spacing of the resampled path (upper bound; "
                              "the actual spacing is length / ceil(length / spacing))")
    smooth: float = positive(0.1, unit="m", doc="curvature smoothing (a moving average of this width, "
                             "applied three times): spreads the turn of a polyline corner over about "
                             "3 x this length instead of a spike; keep waypoints closer than smooth / 2")


class Projection(NamedTuple):
    """Nearest path point to a robot. Floats for one robot, arrays for many."""

    s: object        # arc length of the nearest point (m), in [0, length]
    index: object    # index of the nearest resampled point (int)
    x_p: object      # nearest point (m)
    y_p: object
    alpha: object    # path tangent angle there (rad, unwrapped along the path)
    kappa: object    # path curvature there (1/m, > 0 turning left)
    y_e: object      # signed lateral error (m, > 0: robot left of the path)


def _as_waypoints(waypoints) -> np.ndarray:
    """Check and clean waypoints: (K, 2) finite numbers, consecutive duplicates dropped."""
    try:
        pts = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"waypoints must be a (K, 2) array of numbers: {exc}") from None
    if pts.size == 0:
        raise ValueError("waypoints are empty: a path needs at least two distinct points")
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"waypoints must have shape (K, 2) (x, y per row), got shape {pts.shape}")
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"waypoint {k} is not finite: ({pts[k, 0]}, {pts[k, 1]})"
                         + (f" (and {bad.size - 1} more)" if bad.size > 1 else ""))
    if len(pts) < 2:
        raise ValueError(f"a path needs at least two distinct points, got 1 waypoint "
                         f"({pts[0, 0]}, {pts[0, 1]})")
    keep = [0]
    for k in range(1, len(pts)):
        if math.hypot(pts[k, 0] - pts[keep[-1], 0], pts[k, 1] - pts[keep[-1], 1]) > _DUPLICATE_TOLERANCE:
            keep.append(k)
    if len(keep) < 2:
        raise ValueError(f"all {len(pts)} waypoints are the same point ({pts[0, 0]}, {pts[0, 1]}): "
                         "a path needs at least two distinct points")
    return pts[keep]


def _moving_average(values: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` (odd) samples, truncated at the ends."""
    if width <= 1:
        return values.copy()
    half = width // 2
    c = np.concatenate(([0.0], np.cumsum(values)))
    n = len(values)
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


#: The chord table of a path of up to this many samples (1.3 km at 1 cm) is listed as tuples of
#: floats for one robot's step (Path.float_tables: 45 MB at most).
_LISTED_ROWS = 1 << 17


class _RowsAsFloats:
    """A long path's chord table, read as floats row by row (what a list of tuples gives)."""

    __slots__ = ("_rows",)

    def __init__(self, rows: np.ndarray):
        self._rows = rows

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, index):
        return self._rows[index].tolist()


#: Window tables up to this many samples are kept as contiguous copies (8 MB each), longer ones
#: as views of the path (a 10^6-sample path would need 150 MB per table).
_CONTIGUOUS_WINDOWS = 1 << 20


class Path:
    """A polyline resampled at uniform arc length, with tangent angle and curvature.

    Attributes (read-only numpy arrays of the same length ``n``): ``s``, ``x``, ``y``, ``alpha``,
    ``kappa``; floats ``length`` and ``spacing`` (the actual, uniform ``h``); ``waypoints`` is
    the cleaned input.
    """

    def __init__(self, waypoints, *, spacing: float | None = None, smooth: float | None = None):
        given = {k: v for k, v in (("spacing", spacing), ("smooth", smooth)) if v is not None}
        self.params = validate(PathParams, given, where="Path")
        pts = _as_waypoints(waypoints)
        seg = np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1]))
        s_wp = np.concatenate(([0.0], np.cumsum(seg)))
        total = float(s_wp[-1])
        if not math.isfinite(total):
            raise ValueError("path length overflows (waypoints too far apart to measure)")
        # At least 3 samples, so a robot's nearest sample always has a chord on each side.
        n = total / self.params.spacing + 1
        if n > _MAX_SAMPLES:
            raise ValueError(f"path length {total:.6g} m at spacing {self.params.spacing:g} m needs "
                             f"{n:.3g} samples, more than {_MAX_SAMPLES}: a far-off waypoint, or "
                             f"choose a larger spacing")
        n = max(3, math.ceil(total / self.params.spacing - 1e-9) + 1)
        h = total / (n - 1)
        s = np.arange(n) * h
        s[-1] = total
        x = np.interp(s, s_wp, pts[:, 0])
        y = np.interp(s, s_wp, pts[:, 1])
        # Tangent by central differences of the samples (one-sided at the ends), unwrapped so
        # that interpolation between neighbours is always the short way round.
        alpha = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
        # Curvature d(alpha)/ds. A polyline corner is a spike of area = turn angle, and a polygon
        # sampling of an arc a comb of such spikes: a moving average of width `smooth`, applied
        # three times (close to a Gaussian of sigma = smooth / 2), spreads each spike into a bump
        # and leaves a ripple of 0.1 % for waypoints smooth / 3 apart (1.4 % at 0.7 smooth). The
        # area (the total turn) is preserved away from the path's ends.
        width = 2 * round(self.params.smooth / (2 * h)) + 1
        kappa = np.gradient(alpha, h)
        for _ in range(3):
            kappa = _moving_average(kappa, width)

        self.waypoints = pts
        self.length = total
        self.spacing = h
        self.s, self.x, self.y, self.alpha, self.kappa = s, x, y, alpha, kappa
        for a in (pts, s, x, y, alpha, kappa):
            a.setflags(write=False)
        # Search and refinement tables: complex positions for locate's global argmin, and one
        # row per chord c (its start point, the chord vector to sample c+1, 1/|chord|^2, alpha,
        # d alpha, kappa, d kappa), so one gather of two rows gives a robot its projection.
        self._z = x + 1j * y
        self._window_views: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        dx, dy = np.diff(x), np.diff(y)
        l2 = dx * dx + dy * dy
        inv = np.where(l2 > 0.0, 1.0 / np.where(l2 > 0.0, l2, 1.0), 0.0)
        self._rows = np.ascontiguousarray(np.stack(
            [x[:-1], y[:-1], dx, dy, inv, alpha[:-1], np.diff(alpha), kappa[:-1], np.diff(kappa)], axis=1))
        # row c - 1: chords c - 1 and c side by side, so a swarm's projection is one gather
        self._chord_pairs = np.ascontiguousarray(np.concatenate([self._rows[:-1], self._rows[1:]], axis=1))
        consts = dict(zero=0.0, one=1.0, spacing=self.spacing, length=self.length)
        self._k, self._k_scalar = _xp.step_constants(True, **consts), _xp.step_constants(False, **consts)

    @functools.cached_property
    def float_tables(self) -> tuple[list, list, "list | _RowsAsFloats"]:
        """x, y and the chord table as Python floats, the tables of one robot's step (made at its
        first step): element by element, a list is read at a tenth of the cost of an array. About
        400 bytes a sample; a path longer than ``_LISTED_ROWS`` samples keeps its chord table as
        an array, read as floats row by row."""
        rows = (list(map(tuple, self._rows.tolist())) if len(self._rows) <= _LISTED_ROWS
                else _RowsAsFloats(self._rows))
        return self.x.tolist(), self.y.tolist(), rows

    def _windows(self, w: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Read-only views of x and y: row k holds the samples k, k + stride, ... of the window
        of ``w`` samples starting at k (rows 0 .. n - w)."""
        w = min(w, len(self))
        key = (w, stride)
        if key not in self._window_views:
            span = (w - 1) // stride * stride + 1          # first to last sample taken
            view = np.lib.stride_tricks.sliding_window_view
            xs = view(self.x, span)[: len(self) - w + 1, ::stride]
            ys = view(self.y, span)[: len(self) - w + 1, ::stride]
            if xs.size <= _CONTIGUOUS_WINDOWS:   # a contiguous copy: take() gathers its rows
                xs, ys = np.ascontiguousarray(xs), np.ascontiguousarray(ys)   # 2x faster
            self._window_views[key] = (xs, ys)
        return self._window_views[key]

    def __len__(self) -> int:
        return len(self.s)

    def __repr__(self) -> str:
        return (f"Path(length={self.length:.3f} m, {len(self)} samples at {self.spacing * 100:.2f} cm, "
                f"from ({self.x[0]:.3f}, {self.y[0]:.3f}) to ({self.x[-1]:.3f}, {self.y[-1]:.3f}))")

    def state_at(self, s):
        """(x, y, alpha, kappa) at arc length ``s`` (clipped to [0, length]); float or array."""
        xp = _xp.namespace(s)
        if xp is np:
            s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
            j = np.minimum(np.floor(s / self.spacing).astype(int), len(self) - 2)
            x, y, dx, dy, _, a, da, k, dk = np.moveaxis(self._rows[j], -1, 0)
        else:
            s = min(max(float(s), 0.0), self.length)
            j = min(int(s / self.spacing), len(self) - 2)
            x, y, dx, dy, _, a, da, k, dk = self._rows[j].tolist()
        u = xp.clip(s / self.spacing - j, 0.0, 1.0)
        return x + u * dx, y + u * dy, a + u * da, k + u * dk

    def point_at(self, s):
        """(x, y) at arc length ``s`` (clipped to [0, length]); float or array."""
        x, y, _, _ = self.state_at(s)
        return x, y


def window_size(path: Path, back: float, ahead: float) -> int:
    """Number of samples the nearest-point search examines per robot."""
    return math.floor((back + ahead) / path.spacing) + 1


def _check_window(back, ahead):
    if not (math.isfinite(back) and back >= 0.0):
        raise ValueError(f"search window 'back' must be a finite number >= 0, got {back!r}")
    if not (math.isfinite(ahead) and ahead > 0.0):
        raise ValueError(f"search window 'ahead' must be a finite number > 0, got {ahead!r}")


# A batched closed-loop step costs numpy's per-call overhead, not arithmetic: the helper below
# does what np.broadcast_arrays does, without its Python wrapper's cost (and xp.clip, np.clip's).

def _arrays(*values):
    """Float arrays of one shape: broadcast only if the shapes differ (as np.broadcast_arrays)."""
    arrays = [np.asarray(v, dtype=float) for v in values]
    shape = arrays[0].shape
    if any(a.shape != shape for a in arrays):
        arrays = np.broadcast_arrays(*arrays)
    return arrays


#: Stride (samples) of the coarse pass of the nearest-sample search; the fine pass looks at
#: the 2 * stride + 1 samples around the coarse winner.
COARSE_STRIDE = 8


def _nearest_index(path: Path, x, y, s_hint, back: float, w: int):
    """Index of the sample nearest to (x, y) among the ``w`` samples from ``s_hint - back`` on.

    Two passes: every ``COARSE_STRIDE``-th sample of the window, then the samples within one
    stride of the coarse winner. Where the distance along the window has one minimum (a robot
    closer to the path than the path's radius of curvature) this is the exhaustive search's
    answer, from about a quarter of the distances: in a swarm the search is the guidance's
    largest arithmetic. Near an end of the path the window slides inwards rather than
    shrinking, so every robot examines the same samples: a batch is one gather per pass, and
    ties resolve to the lowest index for floats and arrays alike.
    """
    h, w = path.spacing, min(w, len(path))
    last_first = len(path) - w
    k = COARSE_STRIDE
    fine = 2 * k + 1
    if isinstance(x, np.ndarray):
        first = _xp.clip(np, np.floor((_xp.clip(np, s_hint, 0.0, path.length) - back) / h).astype(int), 0, last_first)
        if w <= 2 * fine:                       # a short window: every sample
            return first + _nearest_in(path._windows(w), first, x, y)
        c = first + k * _nearest_in(path._windows(w, k), first, x, y)
        lo = _xp.clip(np, c - k, first, first + (w - fine))
        return lo + _nearest_in(path._windows(fine), lo, x, y)
    px, py, _ = path.float_tables
    return nearest_index_one(px, py, h, x, y, s_hint, back, w)


def nearest_index_one(px, py, h, x, y, s_hint, back, w):
    """:func:`_nearest_index` for one robot (floats) on the samples ``px``, ``py`` of spacing h."""
    w = min(w, len(px))
    last_first = len(px) - w
    k = COARSE_STRIDE
    fine = 2 * k + 1
    first = min(max(math.floor((s_hint - back) / h), 0), last_first)
    if w <= 2 * fine:
        return first + _nearest_in_slice(px, py, first, w, 1, x, y)
    c = first + k * _nearest_in_slice(px, py, first, w, k, x, y)
    lo = min(max(c - k, first), first + (w - fine))
    return lo + _nearest_in_slice(px, py, lo, fine, 1, x, y)


def _nearest_in(windows, rows, x, y):
    """Per robot, the position of the smallest squared distance in its row of ``windows``.

    Squared distances dx*dx + dy*dy, not |dx + i dy| (a hypot per sample): the same ordering up
    to rounding, and the same arithmetic as :func:`_nearest_in_slice`, so one robot and a swarm
    pick the same sample."""
    xs, ys = windows
    contiguous = xs.flags.c_contiguous
    dx = xs.take(rows, axis=0) if contiguous else xs[rows]  # (..., w) copy of each robot's
    dx -= x[..., None]  # window, then updated in place: more temporaries would cost page faults
    dx *= dx
    dy = ys.take(rows, axis=0) if contiguous else ys[rows]
    dy -= y[..., None]
    dy *= dy
    dx += dy
    return dx.argmin(axis=-1)


def _nearest_in_slice(px, py, start: int, w: int, stride: int, x: float, y: float) -> int:
    """:func:`_nearest_in` for one robot: samples start, start + stride, ... below start + w.

    Sample by sample on lists of floats (:attr:`Path.float_tables`; compiled: on the arrays), at
    half the cost of numpy's calls on a slice of twenty; the first smallest, as argmin. No NaN
    can occur (finite inputs: a distance overflows to inf at most). A sample whose dx*dx alone
    is not below the best is passed over: adding dy*dy >= 0 cannot round below it."""
    dx, dy = px[start] - x, py[start] - y
    best, at = dx * dx + dy * dy, start
    for j in range(start + stride, start + w, stride):
        dx = px[j] - x
        d = dx * dx
        if d < best:
            dy = py[j] - y
            d = d + dy * dy
            if d < best:
                best, at = d, j
    return (at - start) // stride


def _chords(path: Path, i):
    """Index c and the rows of chords c-1 and c around nearest sample i (c in [1, n-2])."""
    if isinstance(i, np.ndarray):
        c = _xp.clip(np, i, 1, len(path) - 2)
        if c.ndim == 1:   # rows (N, 18) -> (18, N): the transpose is np.moveaxis(-1, 0), cheaper
            both = path._chord_pairs.take(c - 1, axis=0).T
            return c, both[:9], both[9:]
        return c, np.moveaxis(path._rows[c - 1], -1, 0), np.moveaxis(path._rows[c], -1, 0)
    return chords_one(path.float_tables[2], i)


def chords_one(rows, i):
    """:func:`_chords` for one robot: (c, row c - 1, row c) of the chord table ``rows``."""
    c = min(max(i, 1), len(rows) - 1)
    before, after = _two_rows(rows, c - 1)
    return c, before, after


def _two_rows(rows, j):
    """Rows j and j + 1 of the chord table (:attr:`Path.float_tables`) as sequences of floats."""
    return rows[j:j + 2]


def _refine(xp, path: Path, i, x, y) -> Projection:
    """From the nearest sample i to the nearest point on the chord before or after it."""
    c, before, after = _chords(path, i)
    k = path._k if xp is np else path._k_scalar
    return chord_projection(xp, i, c, before, after, x, y, k.zero, k.one, k.spacing, k.length)


def chord_projection(xp, i, c, before, after, x, y, zero, one, spacing, length) -> Projection:
    """The nearest point on chord c - 1 (``before``) or c (``after``) of nearest sample i."""
    ahead = (x - after[0]) * after[2] + (y - after[1]) * after[3] >= 0.0  # past sample c along chord c
    xj, yj, dxj, dyj, inv, aj, daj, kj, dkj = xp.where(ahead, after, before)
    j = xp.where(ahead, c, c - 1)
    u = _clip(xp, ((x - xj) * dxj + (y - yj) * dyj) * inv, zero, one)
    s = xp.minimum((j + u) * spacing, length)
    x_p = xj + u * dxj
    y_p = yj + u * dyj
    alpha = aj + u * daj
    kappa = kj + u * dkj
    y_e = -xp.sin(alpha) * (x - x_p) + xp.cos(alpha) * (y - y_p)  # notes §2, signed lateral error
    return Projection(s, i, x_p, y_p, alpha, kappa, y_e)


def project(path: Path, x, y, s_hint, back: float, ahead: float) -> Projection:
    """Nearest point of ``path`` to (x, y) with arc length in [s_hint - back, s_hint + ahead].

    Near the path's ends the window keeps its length and slides inwards (at the start it reaches
    ``back + ahead`` ahead). ``x``, ``y``, ``s_hint``: floats (one robot) or arrays
    broadcastable to one shape (a swarm), all finite.
    Cost: O((back + ahead) / spacing) per robot, independent of the path's length.
    """
    _check_window(back, ahead)
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray) or isinstance(s_hint, np.ndarray):
        finite = np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(s_hint).all()
    else:
        finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(s_hint)
    if not finite:
        raise ValueError("project: x, y and s_hint must be finite")
    return _project(path, x, y, s_hint, back, window_size(path, back, ahead))


def _project(path: Path, x, y, s_hint, back: float, w: int) -> Projection:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray) or isinstance(s_hint, np.ndarray):
        x, y, s_hint = _arrays(x, y, s_hint)
        return _refine(np, path, _nearest_index(path, x, y, s_hint, back, w), x, y)
    x, y = float(x), float(y)
    px, py, rows = path.float_tables
    return project_one(px, py, rows, path._k_scalar.spacing, path._k_scalar.length,
                       x, y, float(s_hint), back, w)


def project_one(px, py, rows, spacing, length, x, y, s_hint, back, w) -> Projection:
    """:func:`project` for one robot (floats), on the path's samples and chord table."""
    i = nearest_index_one(px, py, spacing, x, y, s_hint, back, w)
    c, before, after = chords_one(rows, i)
    return chord_projection(_xp.SCALAR, i, c, before, after, x, y, 0.0, 1.0, spacing, length)


def locate(path: Path, x: float, y: float) -> float:
    """Arc length of the globally nearest sample: O(length), for a one-off start-up only.

    On a path that comes close to itself (a U) the global nearest point can be on the wrong leg:
    prefer starting the guidance from the path's start unless the robot is known to be mid-way.
    """
    return float(path.s[int(np.abs(path._z - complex(float(x), float(y))).argmin())])


# --- generators -------------------------------------------------------------------------------

def _arc(cx, cy, radius, start, sweep, step):
    """Points on a circle from angle ``start`` through ``sweep`` (signed), about ``step`` apart."""
    m = max(2, math.ceil(abs(sweep) * radius / step) + 1)
    phi = start + np.linspace(0.0, sweep, m)
    return np.stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)], axis=1)


def _pose(x0, y0, heading, pts):
    c, s = math.cos(heading), math.sin(heading)
    return np.stack([x0 + c * pts[:, 0] - s * pts[:, 1], y0 + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def u_waypoints(leg: float = 5.0, radius: float = 1.0, *, left: bool = True, step: float = 0.01,
                x0: float = 0.0, y0: float = 0.0, heading: float = 0.0) -> np.ndarray:
    """U: a straight ``leg``, a half-turn of ``radius``, the same straight back (legs 2 radius apart).

    Starts at (x0, y0) heading ``heading`` (rad), turns left unless ``left`` is False; the arc is
    sampled every ``step`` metres (straights are two points each).
    """
    for name, v in (("leg", leg), ("radius", radius), ("step", step)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"u_waypoints: '{name}' must be a finite number > 0, got {v!r}")
    side = 1.0 if left else -1.0
    arc = _arc(leg, side * radius, radius, -side * math.pi / 2, side * math.pi, step)
    pts = np.vstack([[[0.0, 0.0]], arc, [[0.0, side * 2.0 * radius]]])
    return _pose(x0, y0, heading, pts)


def v_waypoints(leg: float = 5.0, included_angle: float = math.radians(60.0), fillet: float = 0.3, *,
                left: bool = True, step: float = 0.01, x0: float = 0.0, y0: float = 0.0,
                heading: float = 0.0) -> np.ndarray:
    """V: two straight legs of ``leg`` metres (start to vertex, vertex to end) meeting at
    ``included_angle`` (rad), the corner rounded by an arc of radius ``fillet`` (0 = sharp)."""
    for name, v in (("leg", leg), ("step", step)):
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"v_waypoints: '{name}' must be a finite number > 0, got {v!r}")
    if not (math.isfinite(included_angle) and 0.0 < included_angle < math.pi):
        raise ValueError(f"v_waypoints: 'included_angle' must be in (0, pi) rad, got {included_angle!r}")
    if not (math.isfinite(fillet) and fillet >= 0.0):
        raise ValueError(f"v_waypoints: 'fillet' must be a finite number >= 0, got {fillet!r}")
    side = 1.0 if left else -1.0
    turn = math.pi - included_angle  # heading change at the vertex
    cut = fillet * math.tan(turn / 2)  # vertex to the fillet's tangent points
    if cut >= leg:
        raise ValueError(f"v_waypoints: a fillet of {fillet} m at {math.degrees(included_angle):.1f} deg "
                         f"needs legs longer than {cut:.3f} m, got {leg} m")
    end = np.array([[leg + leg * math.cos(side * turn), leg * math.sin(side * turn)]])
    if fillet > 0.0:
        corner = _arc(leg - cut, side * fillet, fillet, -side * math.pi / 2, side * turn, step)
    else:
        corner = np.array([[leg, 0.0]])
    pts = np.vstack([[[0.0, 0.0]], corner, end])
    return _pose(x0, y0, heading, pts)


def u_path(leg: float = 5.0, radius: float = 1.0, *, spacing: float | None = None,
           smooth: float | None = None, **kwargs) -> Path:
    """The U path as a :class:`Path` (see :func:`u_waypoints` for the geometry arguments)."""
    return Path(u_waypoints(leg, radius, **kwargs), spacing=spacing, smooth=smooth)


def v_path(leg: float = 5.0, included_angle: float = math.radians(60.0), fillet: float = 0.3, *,
           spacing: float | None = None, smooth: float | None = None, **kwargs) -> Path:
    """The V path as a :class:`Path` (see :func:`v_waypoints` for the geometry arguments)."""
    return Path(v_waypoints(leg, included_angle, fillet, **kwargs), spacing=spacing, smooth=smooth)


# --- files ------------------------------------------------------------------------------------

def _read_csv(text: str, where: str) -> np.ndarray:
    rows = [(k + 1, r) for k, r in enumerate(csv.reader(io.StringIO(text)))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{where}: no waypoints")
    cols = (0, 1)
    first = [c.strip() for c in rows[0][1]]
    try:
        [float(c) for c in first[:2]]
    except ValueError:  # a header: find the x and y columns by name
        names = [c.lower() for c in first]
        if "x" not in names or "y" not in names:
            raise ValueError(f"{where}: line {rows[0][0]}: header {first} has no 'x' and 'y' columns") from None
        cols = (names.index("x"), names.index("y"))
        rows = rows[1:]
    out = []
    for line, r in rows:
        try:
            out.append((float(r[cols[0]]), float(r[cols[1]])))
        except (IndexError, ValueError):
            raise ValueError(f"{where}: line {line}: expected numbers in columns x, y, got {r}") from None
    return np.array(out, dtype=float).reshape(-1, 2)


def _read_yaml(text: str, where: str) -> np.ndarray:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{where}: not valid YAML: {exc}") from None
    if isinstance(doc, dict) and "waypoints" in doc:
        doc = doc["waypoints"]
    if not isinstance(doc, list):  # bad file content, not a caller's type error
        raise ValueError(f"{where}: expected a list of [x, y] or {{x: , y: }} (or a mapping with "  # noqa: TRY004
                         f"'waypoints'), got {type(doc).__name__}")
    out = []
    for k, item in enumerate(doc):
        if isinstance(item, dict) and "x" in item and "y" in item:
            item = (item["x"], item["y"])
        if (not isinstance(item, (list, tuple)) or len(item) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in item)):
            raise ValueError(f"{where}: waypoint {k} must be [x, y] or {{x: , y: }} numbers, got {item!r}")
        out.append((float(item[0]), float(item[1])))
    return np.array(out, dtype=float).reshape(-1, 2)


def load_waypoints(file) -> np.ndarray:
    """Waypoints (K, 2) from a CSV (x, y columns, header optional) or YAML file.

    The file is read as given (relative to the current directory): a node resolves parameter
    paths with :func:`crawler_sm_adrc.core.resources.resolve` first. Only the format is checked
    here; :class:`Path` checks the geometry.
    """
    p = _FsPath(file)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read waypoint file '{p}': {exc.strerror or exc}") from None
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return _read_csv(text, f"'{p}'")
    if suffix in (".yaml", ".yml"):
        return _read_yaml(text, f"'{p}'")
    raise ValueError(f"waypoint file '{p}': unknown format '{suffix}' (use .csv, .yaml or .yml)")


def save_waypoints(file, waypoints, *, comment: str = "") -> None:
    """Write waypoints (K, 2), or a Path's waypoints, as CSV (header x,y) or YAML ([x, y] list)."""
    pts = waypoints.waypoints if isinstance(waypoints, Path) else _as_waypoints(waypoints)
    p = _FsPath(file)
    suffix = p.suffix.lower()
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    if suffix == ".csv":
        body = "x,y\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in pts)
    elif suffix in (".yaml", ".yml"):
        body = "".join(f"- [{x:.6f}, {y:.6f}]\n" for x, y in pts)
    else:
        raise ValueError(f"waypoint file '{p}': unknown format '{suffix}' (use .csv, .yaml or .yml)")
    p.write_text(head + body)
