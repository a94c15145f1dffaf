"""Seeded ground for the simulated crawler: a function of position only (paper §5: "dry grass,
poor ground flatness, irregular depressions and protrusions").

Every controller meets the same bumps at the same places, so a comparison between controllers is
fair: the ground is drawn once from ``(params, seed)`` and then only looked up at (x, y).

Two smooth fields, precomputed on a grid and interpolated bilinearly (one lookup costs the same
few numpy operations for 1 or 1000 robots; summing hundreds of bumps per robot per step would
not):

- height ``z``: Gaussian bumps and pits plus a gentle global slope. Its gradient, turned into the
  robot's frame, gives the grade along the heading (pitch) and across it (roll);
- softness ``σ`` in (-1, 1): soft ground skids, resists rolling and resists turning more. Each
  track reads it at its own contact line (from the centre value and the gradient across the
  body), so the two tracks meet different ground: uneven traction.

:meth:`Terrain.effects` turns them into what the plant needs (eq. 1, 5): force ``F_c`` along the
heading, yaw torque ``M_c``, scales of the rolling and steering resistances, slip angle ``ϕ``, and
each track's skid. Small-slope forms are used (sin(atan(s)) ≈ s: 1.2 % off at 9°, the steepest
this ground gets). Outside the grid only the global slope remains.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import xp as _xp
from .params import load_yaml, positive, spec, validate
from .resources import preset_path  # noqa: F401 (plant, sensors and tuning take it from here)


@dataclasses.dataclass(frozen=True)
class TerrainParams:
    """The ground's statistics; the defaults are the paper's uneven dry grass."""

    half_extent: float = positive(25.0, unit="m", doc="the field covers [-E, E] x [-E, E] around "
                                  "the origin; outside it only the global slope remains")
    cell: float = positive(0.125, unit="m", doc="grid spacing of the precomputed fields")
    bump_density: float = spec(0.12, unit="1/m^2", lo=0.0, doc="bumps and pits per square metre")
    bump_height: float = spec(0.05, unit="m", lo=0.0, doc="largest |height| of a bump or pit "
                              "(each draws 30-100 % of it)")
    bump_radius_min: float = positive(0.4, unit="m", doc="smallest Gaussian radius of a bump (keep "
                                      "it above ~L/2: a 0.7 m track bridges shorter bumps)")
    bump_radius_max: float = positive(1.2, unit="m", doc="largest Gaussian radius of a bump")
    pit_fraction: float = spec(0.5, lo=0.0, hi=1.0, doc="share of pits among the bumps")
    slope: float = spec(0.02, unit="rad", lo=0.0, hi=0.3, doc="global slope; its direction comes "
                        "from the seed")
    soft_scale: float = positive(1.0, unit="m", doc="correlation length of the softness field")
    skid_mean: float = spec(0.04, lo=0.0, hi=1.0, doc="mean track skid k: track surface speed = "
                            "(1 + k) x ground speed (slip ratio k / (1 + k))")
    skid_var: float = spec(0.03, lo=0.0, hi=1.0, doc="skid change per unit softness "
                           "(<= skid_mean, so skid stays >= 0)")
    resist_var: float = spec(0.3, lo=0.0, hi=1.0, doc="relative change of the rolling and the "
                             "steering resistance per unit softness; per track, so uneven ground "
                             "under the two tracks turns the robot")
    cross_slope_yaw: float = spec(0.1, lo=0.0, hi=1.0, doc="yaw torque on a side slope per "
                                  "m g d sin(roll): load moves to the downhill track, which lags")
    slip_angle_slope: float = spec(0.3, lo=0.0, hi=2.0, doc="slip angle per unit sin(roll): the "
                                   "robot creeps downhill")
    slip_angle_lateral: float = spec(0.2, lo=0.0, hi=2.0, doc="slip angle per unit lateral "
                                     "acceleration v*omega/g: the robot skids outward in a turn")

    def __post_init__(self):
        if self.bump_radius_min > self.bump_radius_max:
            raise ValueError(f"'bump_radius_min' ({self.bump_radius_min}) must not exceed "
                             f"'bump_radius_max' ({self.bump_radius_max})")
        if self.skid_var > self.skid_mean:
            raise ValueError(f"'skid_var' ({self.skid_var}) must not exceed 'skid_mean' "
                             f"({self.skid_mean}): the skid would go negative")
        if self.cell * 8 > 2 * self.half_extent:
            raise ValueError(f"'cell' ({self.cell}) is too coarse for 'half_extent' "
                             f"({self.half_extent}): need at least 8 cells across")
        if (2 * self.half_extent / self.cell + 1) ** 2 > 2e6:
            raise ValueError(f"'half_extent' / 'cell' ({self.half_extent} / {self.cell}) gives "
                             f"more than 2 million grid points: use a coarser cell")

    @property
    def is_flat(self) -> bool:
        """No disturbance of any kind: the plant then skips the terrain entirely."""
        return (self.bump_height == 0.0 or self.bump_density == 0.0) and self.slope == 0.0 and \
            self.skid_mean == 0.0 and self.resist_var == 0.0 and \
            self.slip_angle_lateral == 0.0


def load_terrain_params(preset: str | Path) -> TerrainParams:
    """A complete terrain preset: a name under ``config/terrain/`` (``'grass'``) or a YAML path.

    Every field must be present: a missing or misspelt one is a ParameterError naming it.
    """
    path = preset_path(preset, "terrain")
    return validate(TerrainParams, load_yaml(path) or {}, where=str(path), require_all=True)


class Body(NamedTuple):
    """What the terrain needs to know of the robot to turn ground into forces."""

    m: float      # mass (kg)
    d: float      # half gauge b/2 (m)
    g: float      # gravity (m/s^2)
    F_f: float    # nominal rolling resistance f m g (N), eq. 6
    v_eps: float  # speed scale of the smooth sign of v in the terrain's torques (m/s)


class Effects(NamedTuple):
    """The terrain's action on one robot (floats) or many (arrays), at one instant."""

    F_c: object            # resisting force along the heading (N), eq. 5: m g sin(pitch)
    M_c: object            # resisting yaw torque (N m), eq. 5: uneven traction, side slope
    resist_scale: object   # multiplier of the rolling and steering resistances (soft: > 1)
    phi: object            # slip angle between velocity and body axis (rad), eq. 1
    skid_factor: object    # (left, right) 1 + skid: track surface speed / ground speed;
                           # a (2, ...) array for arrays of robots, a tuple for one


_CHANNELS = 4


@lru_cache(maxsize=4)
def _build(params: TerrainParams, seed: int):
    """Draw one ground. Returns (cell table, height grid, n, global gradient); cached per seed.

    The cell table, shape (4, 4, cells), holds per grid cell the bilinear coefficients
    (c0, c1, c2, c3) of four complex channels: height gradient hx + i hy (global slope
    included); softness gradient sx + i sy; resistance scale + i skid factor (both linear in the
    softness, so interpolating them is interpolating it); softness. Complex, so one
    multiplication by exp(-i theta) turns both gradients into (ahead, to-the-left) components.
    """
    # Independent streams: changing the bump statistics never moves the softness or the slope.
    bump_rng, soft_rng, slope_rng = (np.random.default_rng(s) for s in
                                     np.random.SeedSequence([int(seed), 0x7E77A1]).spawn(3))
    E, cell = params.half_extent, params.cell
    n = int(round(2 * E / cell)) + 1
    axis = -E + cell * np.arange(n)

    def add_blobs(target, centres, radii, amplitudes):
        """target[..., 0:3] += Gaussian value, d/dx, d/dy; each within 4 sigma of its centre."""
        for (cx, cy), s, a in zip(centres, radii, amplitudes):
            ix = slice(max(0, int((cx - 4 * s + E) / cell)), min(n, int((cx + 4 * s + E) / cell) + 2))
            iy = slice(max(0, int((cy - 4 * s + E) / cell)), min(n, int((cy + 4 * s + E) / cell) + 2))
            dx = axis[ix][None, :] - cx
            dy = axis[iy][:, None] - cy
            e = a * np.exp(-(dx * dx + dy * dy) / (2 * s * s))
            target[iy, ix, 0] += e
            target[iy, ix, 1] += -dx / (s * s) * e
            target[iy, ix, 2] += -dy / (s * s) * e

    height = np.zeros((n, n, 3))  # [iy, ix]: z, dz/dx, dz/dy
    margin = 4 * params.bump_radius_max  # bumps stay inside: the field fades to 0 at the edge
    count = int(round(params.bump_density * (2 * E) ** 2)) if params.bump_height > 0 else 0
    if count and E > margin:
        centres = bump_rng.uniform(-E + margin, E - margin, size=(count, 2))
        radii = bump_rng.uniform(params.bump_radius_min, params.bump_radius_max, size=count)
        signs = np.where(bump_rng.random(count) < params.pit_fraction, -1.0, 1.0)
        add_blobs(height, centres, radii, signs * params.bump_height *
                  bump_rng.uniform(0.3, 1.0, size=count))

    soft = np.zeros((n, n, 3))    # softness, d/dx, d/dy
    s = params.soft_scale
    count = int(round(0.5 * (2 * E / s) ** 2))
    if E > 4 * s and count:
        raw = np.zeros((n, n, 3))
        add_blobs(raw, soft_rng.uniform(-E + 4 * s, E - 4 * s, size=(count, 2)), np.full(count, s),
                  soft_rng.choice([-1.0, 1.0], size=count))
        scale = float(np.std(raw[n // 4: 3 * n // 4, n // 4: 3 * n // 4, 0])) or 1.0
        t = np.tanh(raw[:, :, 0] / scale)            # squashed into (-1, 1)
        soft[:, :, 0] = t
        soft[:, :, 1] = (1 - t * t) * raw[:, :, 1] / scale  # chain rule: the exact gradient
        soft[:, :, 2] = (1 - t * t) * raw[:, :, 2] / scale
    # The two outermost rings read as "outside": no bumps, average softness (a lookup beyond the
    # grid is clipped into an edge cell, whose corners are then all "outside").
    for f in (height, soft):
        f[:2, :] = f[-2:, :] = 0.0
        f[:, :2] = f[:, -2:] = 0.0

    direction = slope_rng.uniform(-math.pi, math.pi)
    gx, gy = math.tan(params.slope) * math.cos(direction), math.tan(params.slope) * math.sin(direction)
    sigma = soft[:, :, 0]
    nodes = np.stack([(height[:, :, 1] + gx) + 1j * (height[:, :, 2] + gy),
                      soft[:, :, 1] + 1j * soft[:, :, 2],
                      (1.0 + params.resist_var * sigma)                           # resist scale
                      + 1j * (1.0 + params.skid_mean + params.skid_var * sigma),  # skid factor
                      sigma + 0j], axis=-1)
    f00, f10, f01, f11 = nodes[:-1, :-1], nodes[:-1, 1:], nodes[1:, :-1], nodes[1:, 1:]
    table = np.stack([f00, f10 - f00, f01 - f00, f11 - f10 - f01 + f00])   # (4, n-1, n-1, C)
    # Coefficient-major, cells last: one take() gathers (4, C, N) and rows stay contiguous.
    table = np.ascontiguousarray(np.moveaxis(table, 3, 1).reshape(4, _CHANNELS, (n - 1) * (n - 1)))
    z = height[:, :, 0].astype(np.float32)
    for a in (table, z):
        a.setflags(write=False)
    return table, z, n, (gx, gy)


# ------------------------------------------------- one robot's lookup and effects, as functions
# CrawlerPlant's one-robot path calls them through Terrain; the compiled swarm (core/compiled.py)
# calls the same functions on one robot's floats.

def _bilinear(table, ch, k, tx, ty):
    """Channel ``ch`` of the cell table at cell k, position (tx, ty) inside it."""
    return table[0, ch, k] + tx * table[1, ch, k] + ty * (table[2, ch, k] + tx * table[3, ch, k])


def fields_at(table, cells, inv_cell, offset, top, x, y):
    """The four complex fields (see :func:`_build`) at one position (floats), bilinear in the
    grid cell under it (a position beyond the grid reads the edge cell)."""
    fx = min(max(x * inv_cell + offset, 0.0), top)
    fy = min(max(y * inv_cell + offset, 0.0), top)
    ix, iy = int(fx), int(fy)
    k, tx, ty = iy * cells + ix, fx - ix, fy - iy
    return (_bilinear(table, 0, k, tx, ty), _bilinear(table, 1, k, tx, ty),
            _bilinear(table, 2, k, tx, ty), _bilinear(table, 3, k, tx, ty))


def effects_of(xp, grad, soft_grad, scales, theta, v, omega, inv_v_eps, mg, soft_yaw, slope_yaw,
               slip_slope, slip_lateral, skid_spread, lo, hi):
    """The ground's action on one robot (floats) from its fields there: (F_c, M_c, resist_scale,
    phi, (skid factor left, right))."""
    turn = complex(xp.cos(theta), -xp.sin(theta))
    g_body, s_body = grad * turn, soft_grad * turn     # gradients into the body frame
    grade, cross = g_body.real, g_body.imag            # dz/ds ahead, dz/dl to the left
    soft_left = s_body.imag                            # dσ/dl: softness change toward the left
    sign_v = xp.tanh(v * inv_v_eps)                    # which way the tracks roll over the ground
    F_c = mg * grade                                   # eq. 5: climbing, m g sin(pitch)
    # eq. 5 M_c: softer ground under the right track (soft_r - soft_l = -2 d dσ/dl) holds it
    # back; on a side slope the downhill track (the right one if cross > 0) carries more and
    # lags. Both resist in the direction of travel.
    M_c = sign_v * (soft_yaw * soft_left + slope_yaw * cross)
    # eq. 1 slip angle: the lateral velocity V sin(phi) points downhill and out of the turn,
    # whichever way the robot drives.
    phi = sign_v * (slip_slope * cross + slip_lateral * v * omega)
    # Each track's skid: the centre's plus the softness gradient across the body (the left
    # track sits at +d), kept within the range the softness field itself gives.
    base = scales.imag
    spread = skid_spread * soft_left
    return (F_c, M_c, scales.real, phi,
            (min(max(base + spread, lo), hi), min(max(base - spread, lo), hi)))


class Terrain:
    """Seeded ground: ``Terrain(params, seed)``; lookups take floats or numpy arrays of positions."""

    def __init__(self, params: TerrainParams | None = None, seed: int = 0):
        self.params = params if params is not None else TerrainParams()
        if not isinstance(self.params, TerrainParams):
            raise ValueError(f"Terrain needs TerrainParams, got {type(self.params).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"terrain seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        self.is_flat = self.params.is_flat
        if self.is_flat:
            self._table = self._z = None
            self._n, self._slope = 2, (0.0, 0.0)
        else:
            self._table, self._z, self._n, self._slope = _build(self.params, self.seed)
        E, cell = self.params.half_extent, self.params.cell
        self._inv_cell, self._offset = 1.0 / cell, E / cell
        self._top = self._n - 1 - 1e-9        # keeps the cell index within [0, n - 2]
        self._k = _xp.step_constants(True, inv_cell=self._inv_cell, offset=self._offset,
                                     top=self._top, zero=0.0)   # the array lookups' constants
        self._body_constants: dict = {}
        self._cells = self._n - 1             # cells per row of the table
        self._sides = np.array([1.0, -1.0])   # the left track at +d, the right one at -d
        p = self.params
        self._skid_range = (1.0 + p.skid_mean - p.skid_var, 1.0 + p.skid_mean + p.skid_var)

    # ---- lookups --------------------------------------------------------------------------------
    def _cell(self, x, y):
        """(cell index, tx, ty) arrays: the grid cells under positions (x, y) and the positions
        inside them (as :func:`fields_at` for one)."""
        if np.shape(x) != np.shape(y):
            x, y = np.broadcast_arrays(x, y)
        # (2, ...) filled in place rather than np.stack([x, y]) * ...: np.stack's Python
        # wrapper costs more than the arithmetic on a swarm; same operations, same values
        f = np.empty((2,) + np.shape(x))
        f[0], f[1] = x, y
        k = self._k
        f *= k.inv_cell
        f += k.offset
        f = np.minimum(np.maximum(f, k.zero), k.top)
        i = f.astype(np.intp)
        t = f - i
        return i[1] * self._cells + i[0], t[0], t[1]

    def _fields(self, x, y):
        """Bilinear (height gradient, softness gradient, softness), complex: floats or (3, ...)."""
        if not (isinstance(x, np.ndarray) or isinstance(y, np.ndarray)):
            return fields_at(self._table, self._cells, self._inv_cell, self._offset, self._top,
                             x, y)
        k, tx, ty = self._cell(x, y)
        c = self._table.take(k, axis=2)                       # (4, 3, ...)
        return c[0] + tx * c[1] + ty * (c[2] + tx * c[3])

    def height(self, x, y):
        """Ground height z (m) at (x, y): bumps, pits and the global slope."""
        gx, gy = self._slope
        if self.is_flat:
            return 0.0 * (x + y)
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        fx = np.clip(xa * self._inv_cell + self._offset, 0.0, self._top)
        fy = np.clip(ya * self._inv_cell + self._offset, 0.0, self._top)
        ix, iy = fx.astype(np.intp), fy.astype(np.intp)
        tx, ty = fx - ix, fy - iy
        z = self._z
        h = (z[iy, ix] * (1 - tx) * (1 - ty) + z[iy, ix + 1] * tx * (1 - ty)
             + z[iy + 1, ix] * (1 - tx) * ty + z[iy + 1, ix + 1] * tx * ty)
        h = h + gx * xa + gy * ya
        return h if isinstance(x, np.ndarray) or isinstance(y, np.ndarray) else float(h)

    def gradient(self, x, y):
        """(dz/dx, dz/dy) at (x, y)."""
        if self.is_flat:
            zero = 0.0 * (x + y)
            return zero, zero
        grad = self._fields(x, y)[0]
        return grad.real, grad.imag

    def attitude(self, x, y, theta):
        """(pitch, roll) in rad for heading theta at (x, y).

        pitch > 0: nose up (climbing; the grade's sign, not REP-103's); roll > 0: the left side
        is higher, the right track is the downhill one.
        """
        xp = _xp.namespace(x, y, theta)
        hx, hy = self.gradient(x, y)
        c, s = xp.cos(theta), xp.sin(theta)
        return xp.arctan(hx * c + hy * s), xp.arctan(hy * c - hx * s)

    def softness(self, x, y):
        """Softness in (-1, 1) at (x, y): > 0 skids and resists more."""
        if self.is_flat:
            return 0.0 * (x + y)
        return self._fields(x, y)[3].real

    # ---- what the plant uses --------------------------------------------------------------------
    def _effect_constants(self, body: Body, batched: bool):
        """The constants of :meth:`effects` for ``body``, computed once (floats, or 0-d arrays)."""
        key = (body, batched)
        k = self._body_constants.get(key)
        if k is None:
            p, d, mg = self.params, body.d, body.m * body.g
            lo, hi = self._skid_range
            k = self._body_constants[key] = _xp.step_constants(
                batched, inv_v_eps=1.0 / body.v_eps, mg=mg,
                soft_yaw=-body.F_f * p.resist_var * d * d, slope_yaw=p.cross_slope_yaw * mg * d,
                slip_slope=-p.slip_angle_slope, slip_lateral=-p.slip_angle_lateral / body.g,
                skid_spread=p.skid_var * d, lo=lo, hi=hi)
        return k

    def effects(self, x, y, theta, v, omega, body: Body) -> Effects:
        """The ground's action on robots at (x, y, theta) moving at (v, omega)."""
        if self.is_flat:
            xp = _xp.namespace(x, y, theta, v, omega)
            zero = xp.zeros_like(x + y + theta + v + omega)
            one = zero + 1.0
            factor = (one, one) if xp is _xp.SCALAR else np.ones((2,) + np.shape(zero))
            return Effects(zero, zero, one, zero, factor)
        fields = self._fields(x, y)
        if not isinstance(fields, np.ndarray):
            return Effects(*effects_of(_xp.SCALAR, fields[0], fields[1], fields[2], theta, v,
                                       omega, *self.effect_constants(body)))
        xp = np
        turned = fields[:2] * np.exp(-1j * theta)    # gradients into the body frame
        g_body, s_body, scales = turned[0], turned[1], fields[2]
        grade, cross = g_body.real, g_body.imag         # dz/ds ahead, dz/dl to the left
        soft_left = s_body.imag                         # dσ/dl: softness change toward the left
        k = self._effect_constants(body, True)
        sign_v = xp.tanh(v * k.inv_v_eps)               # which way the tracks roll over the ground
        F_c = k.mg * grade                              # eq. 5 (as effects_of)
        M_c = sign_v * (k.soft_yaw * soft_left + k.slope_yaw * cross)
        phi = sign_v * (k.slip_slope * cross + k.slip_lateral * v * omega)   # eq. 1
        base = scales.imag
        spread = k.skid_spread * soft_left
        factor = base + np.multiply.outer(self._sides, spread)
        factor = np.minimum(np.maximum(factor, k.lo), k.hi)
        return Effects(F_c, M_c, scales.real, phi, factor)

    def effect_constants(self, body: Body) -> tuple:
        """The constants :func:`effects_of` takes after the robot's state, as floats."""
        k = self._effect_constants(body, False)
        return (k.inv_v_eps, k.mg, k.soft_yaw, k.slope_yaw, k.slip_slope, k.slip_lateral,
                k.skid_spread, k.lo, k.hi)

    def lookup_constants(self) -> tuple:
        """(table, cells, inv_cell, offset, top): what :func:`fields_at` takes after the table."""
        return self._table, self._cells, self._inv_cell, self._offset, self._top
