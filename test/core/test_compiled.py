"""The compiled path (core/compiled.py, numba): the core's own equations and the channel's own
control flow (propose, commit, the two-track clamp), compiled, give the scalar path's values bit
for bit, and the compiled swarm controller gives the numpy swarm's within the stated tolerance.

Tolerance, stated: the compiled code and the single-robot path both call libm (pow, tanh, atan)
and agree bitwise; numpy's array loops use SIMD versions of pow and tanh that differ from libm in
the last bit or two (test_xp.py), so against the numpy batch the commands agree to 1e-9 V over
the horizons below; a swarm simulation's fitness to 1e-9 relative over 4 s. With eso_order 3 on
the crawler the closed loop is chaotic (rounding grows to full swing within seconds), so that
fitness is compared on a 2 s horizon, to 1e-6.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

numba = pytest.importorskip("numba", reason="the compiled path needs the 'fast' extra (numba)")

from crawler_sm_adrc.core import compiled, simulate, smadrc, xp as _xp  # noqa: E402
from crawler_sm_adrc.core.smadrc import ControllerConfig, VelocityController  # noqa: E402
from crawler_sm_adrc.core.xp import SCALAR  # noqa: E402

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(-1e3, 1e3, allow_nan=False)
positive = st.floats(1e-3, 10.0)
exponent = st.floats(0.05, 2.0)


def same(a, b) -> bool:
    """Bitwise equal floats (NaN equals NaN, -0.0 differs from 0.0)."""
    if isinstance(a, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool):
        return bool(a) == bool(b)
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


NAMESPACE = [n for n in vars(type(SCALAR)) if not n.startswith("_")]
_calls = {}


def namespace_call(name, arity):
    """A compiled ``lambda xp, *args: xp.<name>(*args)``."""
    if (name, arity) not in _calls:
        args = ", ".join("abc"[:arity])
        _calls[name, arity] = numba.njit(eval(f"lambda xp, {args}: xp.{name}({args})"))  # noqa: S307
    return _calls[name, arity]


def test_every_function_of_the_namespace_has_a_compiled_version():
    for name in NAMESPACE:
        attr = getattr(SCALAR, name)
        if callable(attr):
            arity = attr.__code__.co_argcount if hasattr(attr, "__code__") else 1
            namespace_call(name, arity)(SCALAR, *([0.5] * arity))   # compiles, or raises
    assert numba.njit(lambda xp: xp.pi)(SCALAR) == math.pi


@pytest.mark.parametrize("name", ["abs", "tanh", "arctan", "sin", "cos", "ceil", "sign", "isfinite",
                                  "zeros_like"])
@settings(max_examples=150, deadline=None)
@given(x=floats)
def test_unary_functions_equal_the_scalar_namespace_bitwise(name, x):
    assert same(namespace_call(name, 1)(SCALAR, x), getattr(SCALAR, name)(x))


@pytest.mark.parametrize("name", ["minimum", "maximum"])
@settings(max_examples=150, deadline=None)
@given(a=floats, b=floats)
def test_binary_functions_equal_the_scalar_namespace_bitwise(name, a, b):
    assert same(namespace_call(name, 2)(SCALAR, a, b), getattr(SCALAR, name)(a, b))


@settings(max_examples=150, deadline=None)
@given(x=floats, lo=floats, hi=floats, flag=st.booleans())
def test_clip_and_where_equal_the_scalar_namespace_bitwise(x, lo, hi, flag):
    assert same(compiled.clip(SCALAR, x, lo, hi), _xp.clip(SCALAR, x, lo, hi))
    assert same(namespace_call("where", 3)(SCALAR, flag, x, lo), SCALAR.where(flag, x, lo))


@settings(max_examples=150, deadline=None)
@given(x=floats)
def test_wrap_angle_equals_the_scalar_path_bitwise(x):
    assert same(compiled.wrap_angle(SCALAR, x), _xp.wrap_angle(SCALAR, x))


@settings(max_examples=200, deadline=None)
@given(x=finite, a=exponent, delta=positive, eps0=positive)
def test_fal_sfal_and_the_sliding_rate_equal_the_scalar_path_bitwise(x, a, delta, eps0):
    assert same(compiled.fal(SCALAR, x, a, delta), smadrc.fal(SCALAR, x, a, delta))
    assert same(compiled.smooth_sign(SCALAR, x, eps0), smadrc.smooth_sign(SCALAR, x, eps0))
    assert same(compiled.sfal(SCALAR, x, a, delta, eps0), smadrc.sfal(SCALAR, x, a, delta, eps0))
    assert same(compiled.sliding_rate(SCALAR, x, delta, min(a, 0.99)),
                smadrc.sliding_rate(SCALAR, x, delta, min(a, 0.99)))


@settings(max_examples=200, deadline=None)
@given(z=st.tuples(finite, finite, finite), y=st.tuples(finite, finite), bu=finite,
       n=st.integers(1, 8), beta=st.tuples(positive, positive, positive),
       alpha=st.tuples(exponent, exponent), delta=positive)
def test_the_observers_equal_the_scalar_path_bitwise(z, y, bu, n, beta, alpha, delta):
    h = 0.01 / n
    args = (y[0], y[1], bu, float(n), h)
    assert same(compiled.nleso(SCALAR, *z, *args, *beta, *alpha, delta),
                smadrc.nleso(SCALAR, *z, *args, *beta, *alpha, delta))
    assert same(compiled.eso2(SCALAR, z[0], z[2], *args, beta[0], beta[1], alpha[0], delta),
                smadrc.eso2(SCALAR, z[0], z[2], *args, beta[0], beta[1], alpha[0], delta))


@settings(max_examples=200, deadline=None)
@given(e=st.tuples(finite, finite, finite), k=st.tuples(positive, positive, positive),
       a=st.tuples(exponent, exponent, exponent), delta=positive, eps0=positive, b0=positive)
def test_the_control_law_equals_the_scalar_path_bitwise(e, k, a, delta, eps0, b0):
    assert same(compiled.nlsef(SCALAR, *e, *k, *a, delta, eps0), smadrc.nlsef(SCALAR, *e, *k, *a, delta, eps0))
    assert same(compiled.nlsef_first_order(SCALAR, *e, 0.3, *k[:2], *a[:2], delta, eps0),
                smadrc.nlsef_first_order(SCALAR, *e, 0.3, *k[:2], *a[:2], delta, eps0))
    assert same(compiled.control(e[0], e[1], b0), smadrc.control(e[0], e[1], b0))


GAINS = st.tuples(*([positive] * 9), exponent, st.floats(0.05, 0.5), positive, exponent, exponent,
                  exponent, positive)   # in GAIN_NAMES order; gamma, alpha1 < 1, alpha2 <= 0.5
flag = st.booleans()


@settings(max_examples=200, deadline=None)
@given(state=st.tuples(*([finite] * 7)), fresh=flag, have_ref=flag, ok=flag, y=floats, y_ref=finite,
       g=GAINS, n=st.integers(1, 6), order3=flag, ref_a=st.sampled_from([1.0, 0.5, 0.1]))
def test_the_channels_propose_equals_the_scalar_path_bitwise(state, fresh, have_ref, ok, y, y_ref,
                                                             g, n, order3, ref_a):
    g = g[:8] + (min(g[8], 0.99), g[9], min(g[10], g[9])) + g[11:]
    ok = ok and math.isfinite(y)
    args = (ok, *state, fresh, have_ref, y, y_ref, g, float(n), 0.01 / n, None, order3, ref_a, 0.01)
    fast, slow = compiled.channel_propose(SCALAR, *args), smadrc.channel_propose(SCALAR, *args)
    # (ok, z1, z2, z3, y) and the command; the rest of a rejected period is never used (commit
    # keeps a rejected robot's integral and references), and where Python's floats overflow the
    # float path leaves it at 0 while compiled floats carry the inf
    assert same(fast[:5] + fast[-1:], slow[:5] + slow[-1:])
    assert not slow[0] or same(fast, slow)


@settings(max_examples=200, deadline=None)
@given(ok=flag, values=st.tuples(*([finite] * 9)))
def test_the_channels_commit_equals_the_scalar_path_bitwise(ok, values):
    y, y_ref, rate, u, applied, I, u_prev, y_prev, y_ref_prev = values
    args = (ok, y, y_ref, rate, u, applied, I, u_prev, y_prev, y_ref_prev, 0.01, 0.0)
    assert same(compiled.channel_commit(SCALAR, *args), smadrc.channel_commit(SCALAR, *args))


@settings(max_examples=200, deadline=None)
@given(u_v=floats, u_w=floats, rejected=flag, U=positive)
def test_the_two_track_clamp_equals_the_scalar_path_bitwise(u_v, u_w, rejected, U):
    args = (u_v, u_w, rejected, U, -U)
    assert same(compiled.track_commands(SCALAR, *args), smadrc.track_commands(SCALAR, *args))


# ------------------------------------------------------------------------ the swarm controller

N = 12


def _gains(rng):
    """Per-robot gains inside the defaults' ranges, beta1 spread so some robots take more
    observer sub-steps than others (the batch's masked sub-steps)."""
    lin = dict(k1=rng.uniform(60, 300, N), k2=rng.uniform(40, 300, N), b0=rng.uniform(15, 30, N),
               beta1=rng.uniform(50, 700, N), beta2=rng.uniform(300, 900, N))
    ang = dict(k1=rng.uniform(60, 300, N), k3=rng.uniform(30, 200, N), beta1=rng.uniform(50, 300, N))
    return lin, ang


def _loop(controllers, steps, rng, nan_at=()):
    """A closed loop on a first-order pair of channels with noise; every controller sees the same
    inputs (those of the first). Returns the commands of each, (steps, 2, N)."""
    v, w = np.zeros(N), np.zeros(N)
    out = [[] for _ in controllers]
    for k in range(steps):
        vm, wm = v + rng.normal(0, 0.01, N), w + rng.normal(0, 0.01, N)
        vd, wd = np.full(N, 0.5 + 0.2 * math.sin(0.03 * k)), np.full(N, 0.4 * math.cos(0.05 * k))
        if k in nan_at:
            vm[2], wd[5] = np.nan, np.inf
        for o, c in zip(out, controllers):
            o.append(np.array(c(vm, wm, vd, wd)))
        u_l, u_r = out[0][-1]
        v = v + 0.01 * (-32 * v + 1.7 * (u_l + u_r))
        w = w + 0.01 * (-40 * w + 8.6 * (u_r - u_l))
    return [np.array(o) for o in out]


def _singles(lin, ang, cfg):
    """N one-robot controllers (the float path the node runs) as one callable."""
    ones = [VelocityController({k: float(v[i]) for k, v in lin.items()},
                               {k: float(v[i]) for k, v in ang.items()}, cfg) for i in range(N)]

    def step(vm, wm, vd, wd):
        return np.array([c.step(vm[i], wm[i], vd[i], wd[i]) for i, c in enumerate(ones)]).T
    return step, ones


@pytest.mark.parametrize("order", [2, 3])
def test_the_compiled_swarm_equals_single_robots_bitwise_and_the_numpy_swarm_to_rounding(order):
    rng = np.random.default_rng(order)
    lin, ang = _gains(rng)
    cfg = ControllerConfig(eso_order=order)
    fast = compiled.CompiledController(lin, ang, cfg, shape=(N,))
    batch = VelocityController(lin, ang, cfg, shape=(N,))
    single, ones = _singles(lin, ang, cfg)
    steps = 300 if order == 2 else 150
    u_fast, u_batch, u_single = _loop([fast.step, batch.step, single], steps, rng, nan_at=(40, 41))
    assert np.array_equal(u_fast, u_single)                 # the same libm calls: bit for bit
    assert np.max(np.abs(u_fast - u_batch)) <= 1e-9         # numpy's SIMD pow/tanh: last bits
    assert np.array_equal(fast.rejected_steps, batch.rejected_steps)
    assert fast.rejected_steps.sum() == 4                   # robots 2 and 5, twice each
    assert np.array_equal(fast.linear.disturbance, [c.linear.disturbance for c in ones])
    assert np.array_equal(fast.angular.sliding_integral, [c.angular.sliding_integral for c in ones])
    assert np.allclose(fast.linear.z2, batch.linear.z2, rtol=1e-9, atol=1e-9)


def test_a_robot_whose_command_overflows_is_rejected_alone_and_keeps_its_state():
    cfg = ControllerConfig()
    lin = dict(k1=np.array([120.0, 120.0]))
    fast = compiled.CompiledController(lin, None, cfg, shape=(2,))
    batch = VelocityController(lin, None, cfg, shape=(2,))
    for c in (fast, batch):
        c.step(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    before = fast.linear.z1
    huge = np.array([0.0, 1e300])
    assert np.array_equal(fast.step(huge, np.zeros(2), np.zeros(2), np.zeros(2)),
                          batch.step(huge, np.zeros(2), np.zeros(2), np.zeros(2)))
    assert list(fast.last_step_rejected) == list(batch.last_step_rejected) == [False, True]
    assert fast.linear.z1[1] == before[1]


def test_the_compiled_controller_refuses_what_the_numpy_one_refuses():
    with pytest.raises(ValueError, match="batched"):
        compiled.CompiledController()
    with pytest.raises(smadrc.ParameterError):
        compiled.CompiledController(dict(k1=np.array([-1.0, 1.0])), None, shape=(2,))
    fast = compiled.CompiledController(shape=(3,))
    with pytest.raises(ValueError, match="shape"):
        fast.step(np.zeros(4), 0.0, 0.0, 0.0)


@pytest.mark.parametrize("path", ["u", "v"])
@pytest.mark.parametrize("order", [2, 3])
def test_a_compiled_swarm_simulation_gives_single_runs_and_the_numpy_swarms_fitness(path, order):
    from crawler_sm_adrc.tuning.fitness import GainFitness, load_bounds, default_bounds_file

    scenario = simulate.make_scenario(path, controller=dict(eso_order=order))
    space = load_bounds(default_bounds_file())
    rng = np.random.default_rng(7)
    X = space.bounds.lower + rng.random((6, space.bounds.dim)) * space.bounds.span
    # Against the numpy swarm, whose SIMD pow/tanh/sin round differently in the last bits:
    # order 2 measured 5e-12 relative at 4 s; order 3 is chaotic on this plant (measured 6e-10 at
    # 1 s, 2e-6 at 1.5 s, 8e-4 at 2 s; the numpy swarm differs as much from single runs), so it
    # is held to 1 s.
    horizon, rtol = (4.0, 1e-9) if order == 2 else (1.0, 1e-8)
    J_numpy = GainFitness(scenario, space, horizon=horizon, engine="numpy")(X)
    fast = GainFitness(scenario, space, horizon=horizon, engine="compiled")
    J_fast = fast(X)
    assert np.allclose(J_fast, J_numpy, rtol=rtol, atol=0.0)
    # Against single-robot runs (floats, libm: the controller and plant bit for bit; guidance,
    # localisation and sensors stay numpy), measured within 3e-15 even at 2 s of order 3
    long = GainFitness(scenario, space, horizon=2.0, engine="compiled")
    for i in (1, 4):
        assert math.isclose(long(X[i:i + 1])[0], long.single(X[i]), rel_tol=1e-12)


def test_the_compiled_plant_equals_one_robot_plants_bitwise():
    from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams
    from crawler_sm_adrc.core.terrain import Terrain, TerrainParams

    n, rng = 5, np.random.default_rng(3)
    params = PlantParams(drive_left=0.9, skid=0.1, Be=0.01, substeps=2, delay_steps=3)
    ground = Terrain(TerrainParams(), 4)
    fast = compiled.CompiledPlant(params, ground, 0.01, shape=(n,))
    ones = [CrawlerPlant(params, ground, 0.01) for _ in range(n)]
    x0 = np.linspace(-1.0, 1.0, n)
    fast.reset(x0, 0.3, 0.1, v=0.2)
    for i, p in enumerate(ones):
        p.reset(x0[i], 0.3, 0.1, v=0.2)
    for k in range(300):
        u_l, u_r = rng.normal(5, 3, n), rng.normal(6, 3, n)
        if k == 30:
            u_l[2] = np.nan
        fast.step(u_l, u_r)
        for i, p in enumerate(ones):
            p.step(u_l[i], u_r[i])
        for name in ("x", "y", "theta", "v", "omega", "v_left", "v_right", "phi", "u_left", "F_right"):
            assert np.array_equal(getattr(fast, name), [getattr(p, name) for p in ones]), (k, name)
    assert list(fast.nonfinite_commands) == [p.nonfinite_commands for p in ones] == [0, 0, 1, 0, 0]


def test_the_compiled_plant_refuses_what_it_does_not_run():
    from crawler_sm_adrc.core.plant import PlantParams
    from crawler_sm_adrc.core.terrain import Terrain, TerrainParams

    ground = Terrain(TerrainParams(), 1)
    with pytest.raises(ValueError, match="voltage mode"):
        compiled.CompiledPlant(PlantParams(model="first_order"), ground, shape=(2,))
    with pytest.raises(ValueError, match="flat"):
        compiled.CompiledPlant(PlantParams(), None, shape=(2,))
    fast = compiled.CompiledPlant(PlantParams(), ground, shape=(2,))
    fast.external = (np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="external"):
        fast.step(0.0, 0.0)


def test_cached_machine_code_is_dropped_when_an_equation_file_changes(tmp_path):
    stale = [tmp_path / n for n in ("compiled._k-1.py311.nbi", "smadrc.fal-29.py311.1.nbc",
                                    "xp.clip-3.py311.nbi")]
    other = tmp_path / "other.f-1.py311.nbi"
    for f in stale + [other]:
        f.write_text("x")
    (tmp_path / "compiled.sources").write_text("the sources of another version")
    compiled._drop_stale_cache(tmp_path)
    assert not any(f.exists() for f in stale) and other.exists()
    stale[0].write_text("x")            # compiled since, from these sources: kept
    compiled._drop_stale_cache(tmp_path)
    assert stale[0].exists()


def test_no_node_module_imports_the_compiler():
    import subprocess
    import sys

    code = ("import pkgutil, importlib, sys, crawler_sm_adrc.nodes as n\n"
            "for m in pkgutil.walk_packages(n.__path__, n.__name__ + '.'):\n"
            "    importlib.import_module(m.name)\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] == 'numba'\n"
            "             or k == 'crawler_sm_adrc.core.compiled'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_compiled_guidance_equals_one_robot_guidance_bitwise():
    from crawler_sm_adrc.core.guidance import Guidance
    from crawler_sm_adrc.core.paths import u_path

    path, m, rng = u_path(), 7, np.random.default_rng(5)
    fast, ones = compiled.CompiledGuidance(path), [Guidance(path) for _ in range(m)]
    fast.reset(np.zeros(m))
    x, y, theta = rng.normal(0, 0.2, m), rng.normal(0.2, 0.1, m), rng.normal(0, 0.2, m)
    for k in range(400):
        xk = x.copy()
        if k == 50:
            xk[3] = np.nan                    # refused: zero command, NaN errors, state held
        noise = 0.02 if k > 10 else 0.0      # the noise-aware lambda1 changes the constants
        fast.position_noise = noise
        for g in ones:
            g.position_noise = noise
        dt = 0.0 if k == 0 else 0.02
        out = fast.step(xk, y, theta, np.full(m, 0.5), dt, np.full(m, 0.01))
        single = [g.step(xk[i], y[i], theta[i], 0.5, dt, 0.01) for i, g in enumerate(ones)]
        for f, name in enumerate(out._fields):
            assert np.array_equal(np.asarray(out[f], dtype=float),
                                  np.array([s[f] for s in single], dtype=float), equal_nan=True), (k, name)
        x = x + 0.01 * np.cos(theta)
        y = y + 0.003 * np.sin(theta)
        theta = theta + 0.02 * out.omega_d


@settings(max_examples=100, deadline=None)
@given(pose=st.tuples(finite, finite, finite), twist=st.tuples(finite, st.floats(-10, 10)),
       h=st.floats(0.0, 0.5))
def test_the_compiled_prediction_equals_one_robots_bitwise(pose, twist, h):
    from crawler_sm_adrc.core.kinematics import unicycle_step

    arrays = [np.array([a, a]) for a in (*pose, *twist)]
    fast = compiled.unicycle_many(*arrays, h)
    assert same(tuple(float(f[1]) for f in fast), unicycle_step(*pose, *twist, h))
