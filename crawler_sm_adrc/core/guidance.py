"""Vector-field guidance (paper §3.1, eq. 18-19) and the desired velocities (eq. 23).

One :class:`Guidance` follows one path with one robot (floats: a step is a few microseconds) or a
swarm (arrays (N,): each robot its own progress, reference point and done flag). Per step:

1. nearest point P on the path, searched in an arc-length window around the last progress
   (:func:`paths.project`): alpha, kappa and the signed lateral error y_e there;
2. desired course, eq. 18 in its odd form ``delta_d = alpha - atan(l1 l2 y_e / (1 + l2 |y_e|))``
   (the same as ``sign(y_e) atan(l1 l2 |y_e| / (1 + l2 |y_e|))`` for y_e != 0, and continuous
   at 0), and heading ``theta_d = delta_d - phi`` (eq. 19);
3. ``v_d = v0 cos(theta - alpha + phi) + k_s e_lon`` in [0, v_max] and
   ``omega_d = kappa v + k_theta wrap(theta_d - theta)`` in [-omega_max, omega_max] (eq. 23);
4. the stop at the path's end: ``v_d`` at most ``max(goal_gain (L - s), goal_speed)``, so the
   robot arrives at a speed it sheds within a few millimetres, and zero command once s is within
   ``goal_tolerance`` of the end (the goal latch).

``k_s`` is not in the paper (0 reproduces it): it lets a robot that fell behind the reference
point (slowed by eq. 23's cosine while correcting) catch up, and one ahead of it wait.

The stop (not in the paper, which ends its trials at the goal): eq. 23 keeps ``v0`` to the end,
and a robot latched to zero command there at 0.5 m/s rolls on for its braking distance (12 cm
past the end of the U path). The cap ``goal_gain (L - s)`` slows it along an exponential
``e^(-goal_gain t)`` well inside the speed loop's bandwidth; ``goal_speed`` keeps it creeping
the last centimetres (a pure exponential would never reach the latch against static friction).
The reference point of the along-track error slows the same way, so that the longitudinal
error measures how the robot tracks the stop, not the stop itself.

Noise-aware gain (not in the paper): near the path eq. 18's approach angle is about
``lambda1 lambda2 y_e``, so a position noise of std sigma becomes a heading command of std
``lambda1 lambda2 sigma``. With ``approach_noise`` > 0 and the expected noise set on
:attr:`Guidance.position_noise` (the localisation's, core/localisation.py), lambda1 is capped so
that this std stays at most ``approach_noise`` (:func:`effective_lambda1`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from . import xp as _xp
from .xp import clip as _clip, true_like as _true_like, wrap_angle as _wrap_angle
from .params import as_dict, positive, spec, validate
from .paths import Path, _arrays, _project, project_one, window_size


@dataclasses.dataclass(frozen=True)
class GuidanceParams:
    """Vector-field guidance and desired-velocity parameters (the one home of their defaults)."""

    lambda1: float = positive(20.0, doc="eq. 18: approach-angle gain; far from the path the "
                              "approach angle tends to atan(lambda1) (87 deg)")
    lambda2: float = positive(0.3, unit="1/m", doc="eq. 18: lateral-error scale; near the path the "
                              "approach angle is about lambda1*lambda2*y_e rad")
    v0: float = positive(0.5, unit="m/s", doc="eq. 23: cruise speed along the path, and the speed "
                         "of the reference point for the longitudinal error")
    k_theta: float = positive(6.0, unit="1/s", doc="eq. 23: heading gain of omega_d (not in the paper; "
                              "chosen by closed-loop tests, see docs/guidance.md)")
    k_s: float = spec(1.2, unit="1/s", lo=0.0, doc="along-track gain: v_d += k_s * e_lon (not in the "
                      "paper; 0 = the paper's eq. 23)")
    goal_tolerance: float = positive(0.03, unit="m", doc="done when the projection is this close to "
                                     "the path's end (or past it): zero command from then on")
    goal_gain: float = positive(1.5, unit="1/s", doc="the stop: v_d at most goal_gain * (distance "
                                "left to the path's end), an exponential approach of this rate")
    goal_speed: float = positive(0.08, unit="m/s", doc="the stop: the creep speed the cap never "
                                 "goes below, until the goal latch")
    search_back: float = spec(0.5, unit="m", lo=0.0, doc="nearest-point search window behind the "
                              "last progress")
    search_ahead: float = positive(1.0, unit="m", doc="nearest-point search window ahead of the last "
                                   "progress (must exceed the distance travelled in one step)")
    v_max: float = positive(1.2, unit="m/s", doc="saturation of v_d (the robot's top speed)")
    omega_max: float = positive(2.0, unit="rad/s", doc="saturation of |omega_d|")
    approach_noise: float = spec(0.05, unit="rad", lo=0.0, doc="noise-aware eq. 18: the std of the "
                                 "approach angle that position noise may cause near the path; lambda1 "
                                 "is lowered to approach_noise / (lambda2 * position noise) where it "
                                 "would cause more (0: lambda1 as set)")


class GuidanceOutput(NamedTuple):
    """One guidance step. Floats for one robot, arrays (N,) for a swarm."""

    v_d: object          # desired forward speed (m/s), in [0, v_max]
    omega_d: object      # desired yaw rate (rad/s), in [-omega_max, omega_max]
    theta_d: object      # desired heading (rad, wrapped to (-pi, pi]), eq. 19
    lateral: object      # y_e (m), > 0: robot left of the path
    longitudinal: object  # e_lon = s_ref - s (m), > 0: robot behind the reference point
    heading: object      # wrap(theta - alpha) (rad)
    progress: object     # s, arc length of the nearest point (m)
    done: object         # path finished (latched until reset / set_path)
    valid: object        # False: non-finite input; command is zero, errors NaN, state held


class Guidance:
    """Stateful guidance along one path: progress, reference point, done latch.

    The first step after :meth:`reset` (per robot) fixes the reference point at the robot's
    projection; from then on it moves at ``v0`` by each step's ``dt``, slowing to a stop at the path's end.
    """

    def __init__(self, path: Path, params: GuidanceParams | None = None):
        self._position_noise = 0.0
        self.params = params if params is not None else GuidanceParams()
        self.set_path(path)

    @property
    def position_noise(self) -> float:
        """Expected std (m) of the position given to :meth:`step`, for the noise-aware lambda1
        (``approach_noise``); 0 (the default): unknown, lambda1 as set."""
        return self._position_noise

    @position_noise.setter
    def position_noise(self, sigma: float) -> None:
        sigma = float(sigma)
        if not (math.isfinite(sigma) and sigma >= 0.0):
            raise ValueError(f"Guidance.position_noise must be a finite std >= 0 m, got {sigma!r}")
        if sigma != self._position_noise:
            self._position_noise = sigma
            self._constants = {}

    @property
    def params(self) -> GuidanceParams:
        return self._params

    @params.setter
    def params(self, params: GuidanceParams) -> None:
        """New parameters, from the next step on (state kept; a live change is bumpless)."""
        # Re-validate: a dataclass built directly skips the range checks.
        self._params = validate(GuidanceParams, as_dict(params), where="GuidanceParams")
        self._constants = {}
        if hasattr(self, "path"):
            self._window = window_size(self.path, self._params.search_back, self._params.search_ahead)

    def set_path(self, path: Path, s_hint=0.0) -> None:
        """Follow a new path from ``s_hint`` (clears done and the reference point)."""
        if not isinstance(path, Path):
            raise TypeError(f"Guidance needs a paths.Path, got {type(path).__name__}")
        self.path = path
        self._constants = {}
        self._window = window_size(path, self._params.search_back, self._params.search_ahead)
        self.reset(s_hint)

    def _k(self, batched: bool):
        k = self._constants.get(batched)
        if k is None:
            k = self._constants[batched] = _constants(self._params, self.path, batched,
                                                      self._position_noise)
        return k

    def reset(self, s_hint=0.0) -> None:
        """Restart: search from ``s_hint`` (float, or array (N,) for a swarm), not done."""
        if not np.all(np.isfinite(s_hint)):
            raise ValueError(f"Guidance.reset: s_hint must be finite, got {s_hint!r}")
        if isinstance(s_hint, np.ndarray):
            s_hint = np.clip(np.array(s_hint, dtype=float), 0.0, self.path.length)
            zeros = np.zeros(s_hint.shape, dtype=bool)
            self.s_hint, self.s_ref, self.started, self.done = s_hint, s_hint.copy(), zeros, zeros.copy()
        else:
            s_hint = min(max(float(s_hint), 0.0), self.path.length)
            self.s_hint, self.s_ref, self.started, self.done = s_hint, s_hint, False, False

    def step(self, x, y, theta, v, dt, phi=0.0) -> GuidanceOutput:
        """One guidance step from the robot's pose (x, y, theta), speed v and slip angle phi.

        ``dt`` (s) is the time since the previous step (ignored on the first); it moves the
        reference point. Floats for one robot; arrays (N,) for a swarm (dt a float).
        """
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray) or isinstance(theta, np.ndarray):
            return self._step_batch(x, y, theta, v, dt, phi)
        try:
            x, y, theta, v, dt, phi = float(x), float(y), float(theta), float(v), float(dt), float(phi)
        except (TypeError, ValueError):
            x = dt = math.nan                     # refused as non-finite, as numbers that are
        px, py, rows = self.path.float_tables   # unpacked: a call with *args costs 3x
        out, self.s_ref, self.started = guidance_one(
            self._k(False), px, py, rows, self._window, x, y, theta, v, dt, phi,
            self.s_hint, self.s_ref, self.started, self.done)
        self.s_hint, self.done = out.progress, out.done
        return out

    def _step_batch(self, x, y, theta, v, dt, phi) -> GuidanceOutput:
        x, y, theta, v, phi = _arrays(x, y, theta, v, phi)
        if isinstance(self.s_hint, np.ndarray):
            if self.s_hint.shape != x.shape:
                raise ValueError(f"Guidance state is for {self.s_hint.shape} robots, step got {x.shape}: "
                                 "call reset() with the new swarm size")
        else:  # first batched step: one state per robot
            self.s_hint, self.s_ref = np.full(x.shape, self.s_hint), np.full(x.shape, self.s_ref)
            self.started, self.done = np.full(x.shape, self.started), np.full(x.shape, self.done)
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            dt = math.nan
        # The common case, every input finite, in one test: a sum is finite only if every term is
        # (an overflow to inf only sends a finite batch down the careful path below).
        if (math.isfinite(dt) and dt >= 0.0
                and _xp.all_true(np.isfinite(x + y + theta + v + phi))):  # no masking needed
            ok = _xp.true_like(np, x)
            out, self.s_ref = _equations_batch(self._k(True), self.path, self._window, x, y, theta, v,
                                               dt, phi, self.s_hint, self.s_ref, self.started, self.done)
            self.started = ok
            self.s_hint, self.done = out.progress, out.done
            return out
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(theta) & np.isfinite(v) & np.isfinite(phi)
        if not (math.isfinite(dt) and dt >= 0.0):
            ok, dt = np.zeros_like(ok), 0.0
        # Robots with a non-finite input compute on harmless stand-ins (their last projection)
        # and are masked afterwards, so no warning or exception comes out of numpy.
        sx, sy = self.path.point_at(self.s_hint)
        x, y, theta, v, phi = (np.where(ok, a, b) for a, b in ((x, sx), (y, sy), (theta, 0.0), (v, 0.0),
                                                                (phi, 0.0)))
        out, s_ref = _equations_batch(self._k(True), self.path, self._window, x, y, theta, v, dt, phi,
                                      self.s_hint, self.s_ref, self.started, self.done)
        nan = np.nan
        res = GuidanceOutput(
            v_d=np.where(ok, out.v_d, 0.0), omega_d=np.where(ok, out.omega_d, 0.0),
            theta_d=np.where(ok, out.theta_d, nan), lateral=np.where(ok, out.lateral, nan),
            longitudinal=np.where(ok, out.longitudinal, nan), heading=np.where(ok, out.heading, nan),
            progress=np.where(ok, out.progress, self.s_hint), done=np.where(ok, out.done, self.done),
            valid=ok)
        # A started robot's reference point moves with time whatever its pose; an unstarted one
        # waits for its first usable pose.
        self.s_ref = np.where(ok | self.started, s_ref, self.s_ref)
        self.started = self.started | ok
        self.s_hint, self.done = res.progress, res.done
        return res


def effective_lambda1(p: GuidanceParams, position_noise: float) -> float:
    """Eq. 18's lambda1, noise-aware: ``min(lambda1, approach_noise / (lambda2 sigma))``.

    ``lambda1 lambda2 sigma`` is the std of the approach angle near the path for a lateral error
    of std sigma; lambda1 as set when ``approach_noise`` or ``position_noise`` is 0.
    """
    if p.approach_noise > 0.0 and position_noise > 0.0:
        return min(p.lambda1, p.approach_noise / (p.lambda2 * position_noise))
    return p.lambda1


class Constants(NamedTuple):
    """The constants of :func:`_equations`: floats, or 0-d arrays (see xp.step_constants)."""

    search_back: Any
    v0: Any
    length: Any
    lambda12: Any
    lambda2: Any
    one: Any
    zero: Any
    done_at: Any
    goal_gain: Any
    goal_speed: Any
    k_s: Any
    v_max: Any
    k_theta: Any
    omega_max: Any
    neg_omega_max: Any
    spacing: Any


def _constants(p: GuidanceParams, path: Path, batched: bool, position_noise: float = 0.0) -> Constants:
    """The constants of :func:`_equations` (floats, or 0-d arrays: see xp.step_constants)."""
    return Constants(**vars(_xp.step_constants(
        batched, search_back=p.search_back, v0=p.v0, length=path.length,
        lambda12=effective_lambda1(p, position_noise) * p.lambda2, lambda2=p.lambda2, one=1.0, zero=0.0,
        done_at=path.length - p.goal_tolerance, goal_gain=p.goal_gain, goal_speed=p.goal_speed, k_s=p.k_s, v_max=p.v_max, k_theta=p.k_theta,
        omega_max=p.omega_max, neg_omega_max=-p.omega_max, spacing=path.spacing)))


def guidance_one(k: Constants, px, py, rows, window: int, x, y, theta, v, dt, phi, s_hint, s_ref,
                 started, done):
    """One robot's guidance step (floats) on the path's samples ``px``, ``py`` and chord table
    ``rows``. A non-finite input gives a zero command, NaN errors and no change but the
    reference point's motion (a started robot's moves with time, whatever its pose).
    Returns (GuidanceOutput, s_ref, started)."""
    if not (math.isfinite(dt) and dt >= 0.0):
        dt = 0.0
    elif (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta) and math.isfinite(v)
          and math.isfinite(phi)):
        P = project_one(px, py, rows, k.spacing, k.length, x, y, s_hint, k.search_back, window)
        out, s_ref = _equations(_xp.SCALAR, k, P, x, y, theta, v, dt, phi, s_ref, started, done)
        return out, s_ref, True
    if started:
        s_ref = min(s_ref + min(k.v0, max(k.goal_gain * (k.length - s_ref), k.goal_speed)) * dt, k.length)
    nan = math.nan
    return GuidanceOutput(0.0, 0.0, nan, nan, nan, nan, s_hint, done, False), s_ref, started


def _equations_batch(k, path: Path, window: int, x, y, theta, v, dt, phi, s_hint, s_ref, started, done):
    """:func:`_equations` for a swarm, its projection searched first."""
    P = _project(path, x, y, s_hint, float(k.search_back), window)
    return _equations(np, k, P, x, y, theta, v, dt, phi, s_ref, started, done)


def _equations(xp, k, P, x, y, theta, v, dt, phi, s_ref, started, done):
    """Eq. 18, 19, 23 and the along-track reference at the projection P, once for floats and
    arrays; ``k``: the parameters as :func:`_constants` gives them."""
    # Reference point: the robot's projection on the first step, then v0 along the path, slowing
    # to the end as the robot does (the stop's profile), so e_lon measures tracking, not the stop.
    v_ref = xp.minimum(k.v0, xp.maximum(k.goal_gain * (k.length - s_ref), k.goal_speed))
    s_ref = xp.where(started, xp.minimum(s_ref + v_ref * dt, k.length), P.s)
    e_lon = s_ref - P.s
    y_e = P.y_e
    delta_d = P.alpha - xp.arctan(k.lambda12 * y_e / (k.one + k.lambda2 * xp.abs(y_e)))  # eq. 18
    theta_d = _wrap_angle(xp, delta_d - phi)  # eq. 19
    done = xp.logical_or(done, P.s >= k.done_at)
    go = k.one - done  # zero command once done (latched)
    v_d = _clip(xp, k.v0 * xp.cos(theta - P.alpha + phi) + k.k_s * e_lon, k.zero, k.v_max)  # eq. 23
    v_d = go * xp.minimum(v_d, xp.maximum(k.goal_gain * (k.length - P.s), k.goal_speed))  # the stop
    omega_d = go * _clip(xp, P.kappa * v + k.k_theta * _wrap_angle(xp, theta_d - theta),  # eq. 23
                         k.neg_omega_max, k.omega_max)
    heading = _wrap_angle(xp, theta - P.alpha)
    valid = _true_like(xp, x)
    return GuidanceOutput(v_d, omega_d, theta_d, y_e, e_lon, heading, P.s, done, valid), s_ref
