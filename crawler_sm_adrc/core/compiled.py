"""The swarm simulation's per-robot work compiled by numba (the optional ``fast`` extra).

Nothing here restates an equation or a control flow: numba compiles the core's own functions as
they are, with the scalar namespace :data:`xp.SCALAR` as their ``xp``: the SM-ADRC equations and
the channel's period, rejection and commit (``smadrc.channel_propose``, ``channel_commit``) and
the two-track clamp (``track_commands``) with eq. 10's mix (``kinematics.track_commands``); the
plant's and terrain's one-robot period (``plant.robot_substeps`` and what it calls,
``terrain.fields_at``, ``effects_of``); guidance
with its nearest-point search (``guidance.guidance_one``, ``paths.project_one``); the
localisation filter's prediction (``kinematics.unicycle_one``). The numpy classes call the same
functions on floats and on arrays. For that the namespace is given a numba type whose methods are
the namespace's own functions, compiled (``minimum``, ``clip``, ``sign`` ...) or the ``math``
functions it wraps (``tanh``, ``sin`` ...); numba's ``math`` gives NaN for ``sin(inf)`` where
Python raises, which is what the namespace's wrapper returns, and its floats overflow to inf as
numpy's do (so ``smadrc._guarded_period`` compiles to ``channel_period`` itself).

One compiled loop per part runs those functions for each robot: :func:`_controller_step` (both
channels' propose, the clamp, both commits, in the order ``VelocityController.step`` calls them),
:func:`_plant_step`, :func:`_guidance_step`, :func:`_unicycle_many`; :class:`CompiledController`,
:class:`CompiledPlant`, :class:`CompiledGuidance` hold their state in arrays and read as the numpy
classes do. numba is imported here only: without it :data:`AVAILABLE` is False and the callers
keep the numpy path (the robot's TX2 runs that). The nodes never use this module.
"""

from __future__ import annotations

import hashlib
import math
import types as pytypes
from pathlib import Path as FilePath

import numpy as np

from . import guidance as _guidance, kinematics as _kinematics, paths as _paths, plant as _plant
from . import smadrc, terrain as _terrain, xp as _xp
from . import channel as _channel, eso as _eso, sliding_mode as _sliding_mode

try:
    import numba
    from numba import prange, types
    from numba.core.imputils import lower_constant
    from numba.extending import (NativeValue, models, overload_attribute, overload_method,
                                 register_model, typeof_impl, unbox)
except ImportError:          # the `fast` extra is not installed: numpy only
    numba = None

AVAILABLE = numba is not None

#: The modules whose functions are compiled here (their machine code is cached beside them).
_SOURCES = (smadrc, _eso, _sliding_mode, _channel, _xp, _plant, _terrain, _guidance, _paths,
            _kinematics)


def _drop_stale_cache(cache: FilePath | None = None) -> None:
    """numba checks a cached function against its own source file only, but a compiled function
    inlines the functions it calls from other files (the loops here call the core's modules,
    guidance calls paths and xp): when any of these files changes, all their cached machine code
    (``__pycache__/<module>.*.nbi/nbc``) is dropped and compiled anew."""
    cache = cache if cache is not None else FilePath(__file__).resolve().parent / "__pycache__"
    sources = [FilePath(m.__file__).read_bytes() for m in _SOURCES]
    stamp = hashlib.sha256(b"".join(sources) + FilePath(__file__).read_bytes()).hexdigest()
    mark = cache / "compiled.sources"
    try:
        if mark.read_text() == stamp:
            return
    except OSError:
        pass
    try:
        for name in ("compiled",) + tuple(m.__name__.rsplit(".", 1)[-1] for m in _SOURCES):
            for f in cache.glob(f"{name}.*.nb[ic]"):
                f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        mark.write_text(stamp)
    except OSError:          # a read-only install: numba then caches in the user's directory
        pass


def _require():
    if not AVAILABLE:
        raise RuntimeError("the compiled path needs numba: pip install 'crawler_sm_adrc[fast]'")


#: The state columns of one robot in :class:`CompiledPlant`'s array.
PLANT_STATE = ("x", "y", "theta", "v", "omega", "lag_left", "lag_right", "v_left", "v_right", "F_c",
               "M_c", "phi", "factor_left", "factor_right", "F_left", "F_right", "Fi_left",
               "Fi_right", "u_left", "u_right", "nonfinite_commands")
#: Their indices, by name (numba reads module integers as constants).
(AT_X, AT_Y, AT_THETA, AT_V, AT_OMEGA, AT_LAG_LEFT, AT_LAG_RIGHT, AT_V_LEFT, AT_V_RIGHT, AT_F_C,
 AT_M_C, AT_PHI, AT_FACTOR_LEFT, AT_FACTOR_RIGHT, AT_F_LEFT, AT_F_RIGHT, AT_FI_LEFT, AT_FI_RIGHT,
 AT_U_LEFT, AT_U_RIGHT, AT_NONFINITE_COMMANDS) = range(len(PLANT_STATE))


if AVAILABLE:
    _drop_stale_cache()

    # ------------------------------------------------------------- the scalar namespace as a type
    class _ScalarNamespaceType(types.Type):
        def __init__(self):
            super().__init__(name="crawler_sm_adrc.ScalarNamespace")

    SCALAR_TYPE = _ScalarNamespaceType()

    @typeof_impl.register(type(_xp.SCALAR))
    def _typeof_scalar(value, context):
        return SCALAR_TYPE

    register_model(_ScalarNamespaceType)(models.OpaqueModel)

    @unbox(_ScalarNamespaceType)
    def _unbox_scalar(typ, obj, c):
        return NativeValue(c.context.get_dummy_value())

    @lower_constant(_ScalarNamespaceType)
    def _constant_scalar(context, builder, ty, pyval):
        return context.get_dummy_value()

    def _method(name, impl, arity):
        """``xp.<name>(...)`` in compiled code calls ``impl`` (a compiled function)."""
        if arity == 1:
            def _overload(self, a):
                return lambda self, a: impl(a)
        elif arity == 2:
            def _overload(self, a, b):
                return lambda self, a, b: impl(a, b)
        else:
            def _overload(self, a, b, c):
                return lambda self, a, b, c: impl(a, b, c)
        overload_method(_ScalarNamespaceType, name, inline="always")(_overload)

    _ns = vars(type(_xp.SCALAR))
    # the namespace's own pure-Python functions, compiled as written
    for _name in ("minimum", "maximum", "clip", "sign", "where", "zeros_like", "logical_and",
                  "logical_or", "logical_not"):
        _fn = _ns[_name].__func__
        _method(_name, numba.njit(_fn, cache=True), _fn.__code__.co_argcount)

    # the math functions it wraps (numba's give NaN where Python's raise, as the wrapper does)
    @numba.njit(cache=True)
    def _abs(x):
        return abs(x)

    @numba.njit(cache=True)
    def _tanh(x):
        return math.tanh(x)

    @numba.njit(cache=True)
    def _atan(x):
        return math.atan(x)

    @numba.njit(cache=True)
    def _isfinite(x):
        return math.isfinite(x)

    @numba.njit(cache=True)
    def _sin(x):
        return math.sin(x)

    @numba.njit(cache=True)
    def _cos(x):
        return math.cos(x)

    @numba.njit(cache=True)
    def _ceil(x):
        return np.ceil(x)       # a float, -0.0 for ceil(-0.5), NaN and +-inf their own: as SCALAR

    for _name, _impl in (("abs", _abs), ("tanh", _tanh), ("arctan", _atan), ("isfinite", _isfinite),
                         ("sin", _sin), ("cos", _cos), ("ceil", _ceil)):
        _method(_name, _impl, 1)

    @overload_attribute(_ScalarNamespaceType, "pi")
    def _pi(self):
        return lambda self: math.pi


    # ------------------------------------------------------------------ the core's functions
    _compiled = {}   # name -> compiled function, seen by the functions compiled after it

    def _compile(fn, *aliases):
        """numba's compilation of ``fn`` itself: its own code object, run with its own module's
        globals except that the core functions it calls are their compiled versions (under its
        name and the ``aliases`` other modules import it by)."""
        scope = dict(fn.__globals__, **_compiled)
        same_code = pytypes.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__,
                                         fn.__closure__)
        same_code.__qualname__, same_code.__module__ = fn.__qualname__, fn.__module__
        jitted = numba.njit(same_code, cache=True)
        for name in (fn.__name__,) + aliases:
            _compiled[name] = jitted
        return jitted

    # xp's mask helpers on one robot's bool: every_or_mask(b) is bool(b), all/any_true(b) is b
    @numba.njit(cache=True)
    def _bool(mask):
        return bool(mask)

    for _name in ("all_true", "any_true", "every_or_mask", "_every_or_mask"):
        _compiled[_name] = _bool
    clip = _compile(_xp.clip, "_clip")
    wrap_angle = _compile(_xp.wrap_angle, "_wrap_angle")
    fal = _compile(smadrc.fal)
    smooth_sign = _compile(smadrc.smooth_sign)
    sfal = _compile(smadrc.sfal)
    _where = _compile(smadrc._where)
    nleso = _compile(smadrc.nleso)
    eso2 = _compile(smadrc.eso2)
    sliding_rate = _compile(smadrc.sliding_rate)
    nlsef = _compile(smadrc.nlsef)
    nlsef_first_order = _compile(smadrc.nlsef_first_order)
    control = _compile(smadrc.control)
    channel_u0 = _compile(smadrc.channel_u0)
    channel_period = _compile(smadrc.channel_period, "_guarded_period")   # floats give inf here
    channel_propose = _compile(smadrc.channel_propose)
    channel_commit = _compile(smadrc.channel_commit)
    # eq. 10's mix under the name smadrc imports it by; the clamp then takes the name
    # track_commands (the name the loops below call)
    mix_tracks = _compile(_kinematics.track_commands, "mix_tracks")
    track_commands = _compile(smadrc.track_commands)

    _phi1 = _compile(_plant._phi1)
    _soft_threshold = _compile(_plant._soft_threshold)
    driver_lag = _compile(_plant.driver_lag)
    track_voltage = _compile(_plant.track_voltage)
    body_rates = _compile(_plant.body_rates)
    body_step = _compile(_plant.body_step)
    robot_substeps = _compile(_plant.robot_substeps)
    clean_command = _compile(_plant.clean_command)
    robot_ground = _compile(_plant.robot_ground)
    track_speeds = _compile(_plant.track_speeds)
    _bilinear = _compile(_terrain._bilinear)
    fields_at = _compile(_terrain.fields_at)
    effects_of = _compile(_terrain.effects_of)

    # the path's chord rows as tuples of floats (its float path: Path.float_tables' tuples)
    @numba.njit(cache=True)
    def _two_rows(rows, j):
        a, b = rows[j], rows[j + 1]
        return ((a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8]),
                (b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]))

    @numba.njit(cache=True)
    def _true(xp, x):            # xp.true_like on one robot
        return True

    _compiled["_two_rows"], _compiled["_true_like"] = _two_rows, _true
    _nearest_in_slice = _compile(_paths._nearest_in_slice)
    nearest_index_one = _compile(_paths.nearest_index_one)
    chords_one = _compile(_paths.chords_one)
    chord_projection = _compile(_paths.chord_projection)
    project_one = _compile(_paths.project_one)
    _equations = _compile(_guidance._equations)
    guidance_one = _compile(_guidance.guidance_one)

    unicycle_one = _compile(_kinematics.unicycle_one)

    SCALAR = _xp.SCALAR
    assert len(smadrc.GAIN_NAMES) == 16       # _gains_of below

    @numba.njit(cache=True)
    def _gains_of(G, r):
        """Row r of the gain table as the tuple the channel functions take (GAIN_NAMES order);
        element by element: a row view would cost a reference count per call."""
        return (G[r, 0], G[r, 1], G[r, 2], G[r, 3], G[r, 4], G[r, 5], G[r, 6], G[r, 7], G[r, 8],
                G[r, 9], G[r, 10], G[r, 11], G[r, 12], G[r, 13], G[r, 14], G[r, 15])

    @numba.njit(cache=True)
    def _propose_row(ok, G, SUB, S, r, y, y_ref, order3, ref_a, dt):
        """:func:`smadrc.channel_propose` on channel row r: gains G[r], (n_sub, h) SUB[r], state
        S[r] (its observer updated in place). Returns the _Period (ok, y, e, y_ref, ydot_ref,
        rate, u)."""
        ok, S[r, 0], S[r, 1], S[r, 2], y, e, y_ref, ydot_ref, rate, u = channel_propose(
            SCALAR, ok, S[r, 0], S[r, 1], S[r, 2], S[r, 3], S[r, 4], S[r, 5], S[r, 6],
            S[r, 7] != 0.0, S[r, 8] != 0.0, y, y_ref, _gains_of(G, r), SUB[r, 0], SUB[r, 1],
            None, order3, ref_a, dt)
        return ok, y, e, y_ref, ydot_ref, rate, u

    @numba.njit(cache=True)
    def _commit_row(S, r, ok, y, y_ref, rate, u, applied, dt):
        """:func:`smadrc.channel_commit` on channel row r; then the flags as Channel.commit sets
        them (a reference from now on where accepted; the fresh start done)."""
        S[r, 3], S[r, 4], S[r, 5], S[r, 6] = channel_commit(
            SCALAR, ok, y, y_ref, rate, u, applied, S[r, 3], S[r, 4], S[r, 5], S[r, 6], dt, 0.0)
        S[r, 8] = 1.0 if ok else 0.0
        S[r, 7] = 1.0 if (S[r, 7] != 0.0 and not ok) else 0.0

    @numba.njit(cache=True)
    def _controller_step(order3, G, SUB, S, inp, U, ref_a, dt, active, out):
        """``VelocityController.step`` for every robot: G (2N, gains), SUB (2N, 2), S (2N,
        state: STATE), inp (4, N): v, omega, v_d, omega_d. Writes out (4, N): u_left, u_right,
        saturated, rejected. A robot not ``active`` (N,) keeps its state and gets zeros."""
        n = inp.shape[1]
        for i in prange(n):     # one thread here (prange is range); bench_compiled times parallel=True
            if not active[i]:
                out[0, i] = out[1, i] = out[2, i] = out[3, i] = 0.0
                continue
            v, w, v_d, w_d = inp[0, i], inp[1, i], inp[2, i], inp[3, i]
            ok = (math.isfinite(v) and math.isfinite(w) and math.isfinite(v_d)
                  and math.isfinite(w_d))                    # both channels reject together
            ok_v, y_v, e_v, yr_v, ydr_v, rate_v, u_v = _propose_row(
                ok, G, SUB, S, i, v, v_d, order3, ref_a, dt)
            ok_w, y_w, e_w, yr_w, ydr_w, rate_w, u_w = _propose_row(
                ok, G, SUB, S, i + n, w, w_d, order3, ref_a, dt)
            rejected = not (ok_v and ok_w)
            u_l, u_r, u_v_a, u_w_a, saturated = track_commands(SCALAR, u_v, u_w, rejected, U, -U)
            _commit_row(S, i, ok_v, y_v, yr_v, rate_v, u_v, u_v_a, dt)
            _commit_row(S, i + n, ok_w, y_w, yr_w, rate_w, u_w, u_w_a, dt)
            out[0, i], out[1, i] = u_l, u_r
            out[2, i] = 1.0 if saturated else 0.0
            out[3, i] = 1.0 if rejected else 0.0

    @numba.njit(cache=True)
    def _plant_step(state, ring, pos, cmd, lookup, E, IMP, SK, SC, n_sub, C, CMAX, D, active):
        """``CrawlerPlant.step`` for every robot (motor model, voltage mode, on terrain): state (N,
        PLANT_STATE, in that order), ring (N, delay, 2) of the delayed commands (the oldest at ``pos``), cmd
        (2, N); the terrain's ``lookup`` (table, cells, inv_cell, offset, top); per robot (a row
        each, so robots of several plants share one call) the terrain's ``effect`` constants E
        (N, 9), eq. 6's impulses before the terrain's scale IMP (N, 2), skid SK, drive scales SC
        (N, 2), :func:`robot_substeps`' constants C (N, 13), command limit CMAX, half gauge D. A
        robot not ``active`` (N,) holds its state."""
        table, cells, inv_cell, offset, top = lookup
        for i in range(state.shape[0]):
            if not active[i]:
                continue
            ul, ur, bad = clean_command(cmd[0, i], cmd[1, i], CMAX[i])
            if bad:
                state[i, AT_NONFINITE_COMMANDS] += 1.0
            if ring.shape[1]:                    # the command of delay periods ago takes effect
                ul, ur, ring[i, pos, 0], ring[i, pos, 1] = ring[i, pos, 0], ring[i, pos, 1], ul, ur
            x, y, theta = state[i, AT_X], state[i, AT_Y], state[i, AT_THETA]
            v, omega = state[i, AT_V], state[i, AT_OMEGA]
            f = fields_at(table, cells, inv_cell, offset, top, x, y)
            F_c, M_c, resist, phi, k = effects_of(SCALAR, f[0], f[1], f[2], theta, v, omega,
                                                  E[i, 0], E[i, 1], E[i, 2], E[i, 3], E[i, 4],
                                                  E[i, 5], E[i, 6], E[i, 7], E[i, 8])
            imp_v, imp_w, k_l, k_r = robot_ground(resist, k[0], k[1], IMP[i, 0], IMP[i, 1], SK[i])
            c = (C[i, 0], C[i, 1], C[i, 2], C[i, 3], C[i, 4], C[i, 5], C[i, 6], C[i, 7], C[i, 8],
                 C[i, 9], C[i, 10], C[i, 11], C[i, 12])
            (x, y, theta, v, omega, lag_l, lag_r, F_l, F_r, Fi_l, Fi_r, u_l, u_r) = robot_substeps(
                SCALAR, n_sub, ul, ur, state[i, AT_LAG_LEFT], state[i, AT_LAG_RIGHT], x, y, theta,
                v, omega, k_l, k_r, F_c, M_c, phi, imp_v, imp_w, SC[i, 0], SC[i, 1], c)
            vt_l, vt_r = track_speeds(v, omega, D[i], k_l, k_r)
            state[i, AT_X], state[i, AT_Y], state[i, AT_THETA] = x, y, theta
            state[i, AT_V], state[i, AT_OMEGA] = v, omega
            state[i, AT_LAG_LEFT], state[i, AT_LAG_RIGHT] = lag_l, lag_r
            state[i, AT_V_LEFT], state[i, AT_V_RIGHT] = vt_l, vt_r
            state[i, AT_F_C], state[i, AT_M_C], state[i, AT_PHI] = F_c, M_c, phi
            state[i, AT_FACTOR_LEFT], state[i, AT_FACTOR_RIGHT] = k_l, k_r
            state[i, AT_F_LEFT], state[i, AT_F_RIGHT] = F_l, F_r
            state[i, AT_FI_LEFT], state[i, AT_FI_RIGHT] = Fi_l, Fi_r
            state[i, AT_U_LEFT], state[i, AT_U_RIGHT] = u_l, u_r

    @numba.njit(cache=True)
    def _guidance_step(k, px, py, rows, window, X, dt, G, active, out):
        """``Guidance.step`` for every robot: X (5, M) x, y, theta, v, phi; G (4, M) state:
        s_hint, s_ref, started, done; out (9, M): the GuidanceOutput's fields (zeros for a robot
        not ``active`` (M,), whose state is held)."""
        for i in range(X.shape[1]):
            if not active[i]:
                for j in range(9):
                    out[j, i] = 0.0
                continue
            o, s_ref, started = guidance_one(k, px, py, rows, window, X[0, i], X[1, i], X[2, i],
                                             X[3, i], dt, X[4, i], G[0, i], G[1, i],
                                             G[2, i] != 0.0, G[3, i] != 0.0)
            G[0, i], G[1, i], G[2, i], G[3, i] = o.progress, s_ref, started, o.done
            out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = (o.v_d, o.omega_d, o.theta_d,
                                                                     o.lateral, o.longitudinal)
            out[5, i], out[6, i], out[7, i], out[8, i] = o.heading, o.progress, o.done, o.valid

    @numba.njit(cache=True)
    def _unicycle_many(x, y, theta, v, omega, h, out):
        for i in range(x.shape[0]):
            out[0, i], out[1, i], out[2, i] = unicycle_one(x[i], y[i], theta[i], v[i], omega[i], h)

#: The state columns of one channel row in :class:`CompiledController`'s array.
STATE = ("z1", "z2", "z3", "I", "u_prev", "y_prev", "y_ref_prev", "fresh", "have_ref")


class _Half:
    """The linear or angular rows of a :class:`CompiledController` (read-only views)."""

    def __init__(self, state: np.ndarray, rows: slice):
        self._s, self._rows = state, rows

    disturbance = property(lambda self: self._s[self._rows, 2].copy(),
                           doc="the ESO's total-disturbance estimate (z3)")
    z1 = property(lambda self: self._s[self._rows, 0].copy(), doc="NLESO estimate of y")
    z2 = property(lambda self: self._s[self._rows, 1].copy(), doc="NLESO estimate of dy/dt")
    z3 = disturbance
    sliding_integral = property(lambda self: self._s[self._rows, 3].copy(),
                                doc="the integral term of S (eq. 25)")


class CompiledController:
    """The batched :class:`smadrc.VelocityController`, one compiled call per period.

    Built from a VelocityController of the same arguments (so the gains are validated and the
    sub-step counts chosen by the same code); ``step`` gives the same track commands, and
    ``linear``/``angular`` the same observer and integrator states. No live gain change: the
    tuner's runs keep their gains; the nodes use :class:`smadrc.VelocityController`.
    """

    def __init__(self, linear=None, angular=None, config: smadrc.ControllerConfig | None = None,
                 shape=None):
        _require()
        if shape is None:
            raise ValueError("CompiledController is batched: pass shape=(N,)")
        ref = smadrc.VelocityController(linear, angular, config, shape=shape)
        ch = ref._stacked
        self.config, self.shape, self.limit = ref.config, ref.shape, float(ref.limit)
        n2 = 2 * self.shape[0]
        self._G = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(ch._g[k], dtype=float), (n2,)) for k in smadrc.GAIN_NAMES],
            axis=1))
        self._SUB = np.ascontiguousarray(np.stack(
            [np.broadcast_to(np.asarray(ch._n_sub, dtype=float), (n2,)),
             np.broadcast_to(np.asarray(ch._h, dtype=float), (n2,))], axis=1))
        self._order3 = self.config.eso_order == 3
        self._ref_a, self._dt = float(ch._ref_a), float(ch.dt)
        self._state = np.zeros((n2, len(STATE)))
        self._in = np.empty((4, self.shape[0]))
        self.linear = _Half(self._state, slice(0, self.shape[0]))
        self.angular = _Half(self._state, slice(self.shape[0], n2))
        self.rejected_steps = np.zeros(self.shape, dtype=int)
        #: Which robots are simulated (a stopped robot holds its state and gets zero commands).
        self.active = np.ones(self.shape, dtype=bool)
        self.reset()

    def reset(self) -> None:
        """Zero both channels' observers and integrators (z1 restarts at the next measurement)."""
        self._state[:] = 0.0
        self._state[:, STATE.index("fresh")] = 1.0
        self.last_step_saturated = np.zeros(self.shape, dtype=bool)
        self.last_step_rejected = np.zeros(self.shape, dtype=bool)

    @property
    def disturbance(self):
        """``(z3_v, z3_w)``: the two ESOs' total-disturbance estimates."""
        return self.linear.disturbance, self.angular.disturbance

    def step(self, v, omega, v_d, omega_d):
        """Track commands ``(u_left, u_right)`` for measured and desired velocities (arrays (N,)
        or floats); a robot with a non-finite input gets zero on both tracks."""
        try:
            self._in[0], self._in[1], self._in[2], self._in[3] = v, omega, v_d, omega_d
        except ValueError:
            raise ValueError(f"v, omega, v_d, omega_d must be floats or arrays of shape "
                             f"{self.shape}") from None
        out = np.empty((4, self.shape[0]))     # new each period: the commands are its rows
        _controller_step(self._order3, self._G, self._SUB, self._state, self._in, self.limit,
                         self._ref_a, self._dt, self.active, out)
        self.last_step_saturated = out[2] != 0.0
        self.last_step_rejected = out[3] != 0.0
        self.rejected_steps = self.rejected_steps + self.last_step_rejected
        return out[0], out[1]


def plant_supported(plant: "_plant.CrawlerPlant") -> str | None:
    """None if :class:`CompiledPlant` runs this (batched) plant's configuration, else why not."""
    if plant.params.model != "motor" or plant.input_mode != "voltage":
        return "the motor model in voltage mode only"
    if plant.terrain is None:
        return "a terrain that is not flat only"
    return None


class CompiledPlant:
    """The batched :class:`plant.CrawlerPlant` (motor model, voltage mode, on a terrain), one
    compiled call per period: the plant's and the terrain's own one-robot functions for each
    robot. Built from a CrawlerPlant of the same arguments (parameters, constants and the reset
    state come from it); reads as it does (``x ... omega``, ``v_left``, ``v_right``, ``phi``,
    ``u_left`` ...). No ``resist_scale`` or ``external`` (the tuner sets neither)."""

    def __init__(self, params=None, terrain=None, dt: float = 0.01, shape=None,
                 input_mode: str = "voltage"):
        _require()
        if shape is None:
            raise ValueError("CompiledPlant is batched: pass shape=(N,)")
        ref = _plant.CrawlerPlant(params, terrain, dt, shape=shape, input_mode=input_mode)
        why = plant_supported(ref)
        if why is not None:
            raise ValueError(f"CompiledPlant: {why}")
        self._ref, self.params, self.shape, self.dt = ref, ref.params, ref.shape, ref.dt
        self.terrain, self.input_mode = ref.terrain, input_mode
        k = ref._k
        n = self.shape[0]
        rows = lambda values: np.tile(np.asarray(values, dtype=float), (n, 1))  # noqa: E731
        self._lookup = ref.terrain.lookup_constants()
        # the plant's constants, one row per robot (stack() joins robots of several plants)
        self._E = rows(ref.terrain.effect_constants(ref._body))
        self._IMP = rows((float(k.imp_v), float(k.imp_w)))
        self._SC = rows(tuple(float(s) for s in ref._scale))
        self._C = rows(ref._one_robot_constants())
        self._SK, self._CMAX, self._D = (np.full(n, float(v)) for v in (ref._skid, ref._cmd_max, ref._d))
        self._state = np.zeros((self.shape[0], len(PLANT_STATE)))
        self._ring = np.zeros((self.shape[0], ref.params.delay_steps, 2))
        self._substeps = ref.params.substeps
        #: The track gauge b the encoders' twist is computed with (one per robot after stack()).
        self.gauge = float(ref.params.b)
        self._cmd = np.empty((2, self.shape[0]))
        self.resist_scale = self.external = None
        #: Which robots are simulated (a stopped robot holds its state).
        self.active = np.ones(self.shape, dtype=bool)
        self.reset(0.0, 0.0, 0.0)

    def reset(self, x, y, theta, v=0.0, omega=0.0):
        """As :meth:`plant.CrawlerPlant.reset` (which computes the state)."""
        r = self._ref
        r.reset(x, y, theta, v, omega)
        state = self._state
        state[:] = 0.0
        for name, value in (("x", r.x), ("y", r.y), ("theta", r.theta), ("v", r.v),
                            ("omega", r.omega), ("lag_left", r._lag[0]), ("lag_right", r._lag[1]),
                            ("v_left", r.v_left), ("v_right", r.v_right), ("F_left", r._F[0]),
                            ("F_right", r._F[1]), ("Fi_left", r._Fi[0]), ("Fi_right", r._Fi[1]),
                            ("u_left", r._u[0]), ("u_right", r._u[1])):
            state[:, PLANT_STATE.index(name)] = value
        for j, cmd in enumerate(r._buffer):
            self._ring[:, j, 0], self._ring[:, j, 1] = cmd[0], cmd[1]
        self._pos = 0
        self.t, self.steps = 0.0, 0

    @classmethod
    def stack(cls, plants: "list[CompiledPlant]") -> "CompiledPlant":
        """One plant of the robots of ``plants`` in order (each already reset; the same terrain,
        period, sub-steps and delay): each robot keeps its own plant's constants, so one call
        per period runs them all with the arithmetic each would get alone."""
        first = plants[0]
        for p in plants[1:]:
            if (p.terrain is not first.terrain or p.dt != first.dt or p._ring.shape[1:] != first._ring.shape[1:]
                    or p.params.substeps != first.params.substeps or p._pos != first._pos):
                raise ValueError("CompiledPlant.stack: the plants must share terrain, period, "
                                 "substeps and delay")
        out = object.__new__(cls)
        out.__dict__.update(first.__dict__)
        out.shape = (sum(p.shape[0] for p in plants),)
        for name in ("_state", "_ring", "_E", "_IMP", "_SC", "_C", "_SK", "_CMAX", "_D", "active"):
            out.__dict__[name] = np.ascontiguousarray(np.concatenate([p.__dict__[name] for p in plants]))
        out._cmd = np.empty((2, out.shape[0]))
        out.gauge = np.concatenate([np.full(p.shape[0], float(p.gauge)) for p in plants])
        out.params, out._ref = None, None        # several plants: no one params or reference
        out._substeps = first.params.substeps
        return out

    def _column(name):
        j = PLANT_STATE.index(name)
        return property(lambda self: self._state[:, j].copy(), doc=f"{name} of each robot")

    x, y, theta, v, omega = _column("x"), _column("y"), _column("theta"), _column("v"), _column("omega")
    v_left, v_right, phi = _column("v_left"), _column("v_right"), _column("phi")
    F_c, M_c = _column("F_c"), _column("M_c")
    u_left, u_right = _column("u_left"), _column("u_right")
    F_left, F_right = _column("F_left"), _column("F_right")
    del _column

    @property
    def nonfinite_commands(self):
        """Per robot: steps whose command had a NaN/inf, replaced by 0."""
        return self._state[:, AT_NONFINITE_COMMANDS].astype(np.int64)

    def step(self, u_left, u_right):
        """Advance one control period under the command ``(u_left, u_right)`` (volts)."""
        if self.resist_scale is not None or self.external is not None:
            raise ValueError("CompiledPlant: no resist_scale or external (use CrawlerPlant)")
        self._cmd[0], self._cmd[1] = u_left, u_right
        _plant_step(self._state, self._ring, self._pos, self._cmd, self._lookup, self._E, self._IMP,
                    self._SK, self._SC, self._substeps, self._C, self._CMAX, self._D,
                    self.active)
        if self._ring.shape[1]:
            self._pos = (self._pos + 1) % self._ring.shape[1]
        self.steps += 1
        self.t = self.steps * self.dt


class CompiledGuidance:
    """The batched :class:`guidance.Guidance` along one path, one compiled call per step: the
    guidance's own one-robot step for each robot. Built around a Guidance of the same
    arguments (parameters, the noise-aware lambda1 and the constants come from it)."""

    def __init__(self, path, params=None):
        _require()
        self._ref = _guidance.Guidance(path, params)
        self.path = path
        self._G = np.zeros((4, 0))
        self._X = None

    @property
    def position_noise(self) -> float:
        return self._ref.position_noise

    @position_noise.setter
    def position_noise(self, sigma: float) -> None:
        self._ref.position_noise = sigma

    def reset(self, s_hint) -> None:
        """Restart a swarm: each robot searches from its ``s_hint`` (array (M,)), not done."""
        self._ref.reset(np.asarray(s_hint, dtype=float))
        m = self._ref.s_hint.shape[0]
        self._G = np.zeros((4, m))
        self._G[0], self._G[1] = self._ref.s_hint, self._ref.s_ref
        self._X = np.empty((5, m))
        self.active = np.ones(m, dtype=bool)

    def step(self, x, y, theta, v, dt, phi=0.0) -> "_guidance.GuidanceOutput":
        """One guidance step of every robot (arrays (M,); dt a float), as Guidance.step."""
        X = self._X
        X[0], X[1], X[2], X[3], X[4] = x, y, theta, v, phi
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            dt = math.nan
        ref = self._ref
        o = np.empty((9, X.shape[1]))          # new each step: the output's fields are its rows
        _guidance_step(ref._k(False), self.path.x, self.path.y, self.path._rows, ref._window, X,
                       dt, self._G, self.active, o)
        return _guidance.GuidanceOutput(o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7] != 0.0,
                                        o[8] != 0.0)


def unicycle_many(x, y, theta, v, omega, h):
    """:func:`kinematics.unicycle_step` for a swarm (arrays (N,), h a float), each robot by
    the one-robot function compiled: the localisation filter's prediction in a compiled run."""
    _require()
    n = np.shape(x)[0]
    args = [a if isinstance(a, np.ndarray) and a.dtype == np.float64 else np.full(n, a, dtype=float)
            for a in (x, y, theta, v, omega)]
    out = np.empty((3, n))
    _unicycle_many(*args, float(h), out)
    return out[0], out[1], out[2]
