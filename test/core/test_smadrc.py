"""SM-ADRC velocity controller: nonlinear functions, observer, closed loop, limits, batching."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from crawler_sm_adrc.core import params
from crawler_sm_adrc.core.params import ParameterError
from crawler_sm_adrc.core.smadrc import (
    Channel, ChannelGains, ControllerConfig, VelocityController, fal, sfal, sfal_inverse,
    sliding_rate, smooth_sign, stack_gains)
from crawler_sm_adrc.core.xp import SCALAR

DT = 0.01
# Table 3 of the paper: after the improved PSO (U path)
TUNED_V = dict(k1=263.7, k2=175.5, k3=109.8, b0=28.6, beta1=218.3, beta2=880.12, beta3=4800.0)
TUNED_W = dict(k1=262.9, k2=218.8, k3=123.1, b0=28.5, beta1=216.9, beta2=785.3, beta3=4935.2)
# Table 5 (V path), improved PSO
TUNED_V5 = dict(k1=343.45, k2=353.22, k3=236.07, b0=28.63, beta1=130.27, beta2=782.38, beta3=4000.0)
TUNED_W5 = dict(k1=342.43, k2=335.36, k3=186.22, b0=26.53, beta1=128.15, beta2=783.29, beta3=4200.0)
UNTUNED_W = dict(k2=100.0)          # Table 3, angular channel before tuning
# plant numbers of the method notes, per channel: dy/dt = a y + b u_eff + d
PLANT = {"v": (-32.0, 3.4), "w": (-40.0, 17.0)}


class LagDelayPlant:
    """Test plant: dy/dt = a y + b u_eff + d, u_eff a first-order lag (tau) of the command,
    which arrives one control period late. Floats or arrays; RK4 in 10 sub-steps."""

    def __init__(self, a, b, tau=0.02, delay=1, y0=0.0, shape=None):
        zero = 0.0 if shape is None else np.zeros(shape)
        self.a, self.b, self.tau = a, b, tau
        self.y, self.ue, self.d = zero + y0, zero, zero
        self.queue = [zero] * delay

    def _f(self, y, ue, u_in):
        return self.a * y + self.b * ue + self.d, (u_in - ue) / self.tau if self.tau else 0.0

    def step(self, u):
        self.queue.append(u)
        u_in = self.queue.pop(0)
        if not self.tau:   # no driver lag
            self.ue = u_in
        h = DT / 10
        for _ in range(10):
            k1 = self._f(self.y, self.ue, u_in)
            k2 = self._f(self.y + h / 2 * k1[0], self.ue + h / 2 * k1[1], u_in)
            k3 = self._f(self.y + h / 2 * k2[0], self.ue + h / 2 * k2[1], u_in)
            k4 = self._f(self.y + h * k3[0], self.ue + h * k3[1], u_in)
            self.y = self.y + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.ue = self.ue + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return self.y


def closed_loop(kind, gains, *, T=6.0, ref=0.5, dist=None, t_dist=3.0, config=None, noise=0.0,
                ref_fn=None):
    """Run one channel on the test plant; reference steps to ``ref`` at 0.5 s, a step disturbance
    (v: a 5 degree slope, -g sin 5deg; w: -50 N m / J) at ``t_dist``. Returns time series."""
    a, b = PLANT[kind]
    if dist is None:
        dist = 9.81 * math.sin(math.radians(5)) if kind == "v" else 50.0 / 5.13
    ch = Channel(ChannelGains(**gains), config or ControllerConfig())
    plant = LagDelayPlant(a, b)
    rng = np.random.default_rng(3)
    y, out = 0.0, []
    for k in range(int(round(T / DT))):
        t = k * DT
        y_ref = ref_fn(t) if ref_fn else (ref if t >= 0.5 else 0.0)
        plant.d = -dist if t >= t_dist else 0.0
        u = ch.step(y + noise * rng.standard_normal(), y_ref)
        out.append((t, y_ref, y, u, ch.z1, ch.z3, y - y_ref + ch._I_last))
        y = plant.step(u)
    return ch, np.array(out)


# ------------------------------------------------------------------ fal, smooth sign, sfal

exponents = st.floats(0.1, 2.0)
widths = st.floats(1e-3, 2.0)


@given(a=exponents, delta=widths, x=st.floats(-50.0, 50.0))
def test_fal_is_odd_and_matches_both_branches(a, delta, x):
    assert fal(SCALAR, -x, a, delta) == pytest.approx(-fal(SCALAR, x, a, delta), rel=1e-12, abs=1e-300)
    if abs(x) > delta:
        assert fal(SCALAR, x, a, delta) == pytest.approx(abs(x) ** a * math.copysign(1.0, x), rel=1e-12)
    else:  # linear branch, slope delta^(a-1)
        assert fal(SCALAR, x, a, delta) == pytest.approx(x * delta ** (a - 1.0), rel=1e-12, abs=1e-300)


@given(a=exponents, delta=widths, eps0=widths)
def test_fal_and_sfal_are_continuous_at_plus_minus_delta(a, delta, eps0):
    for edge in (delta, -delta):
        below, above = edge * (1 - 1e-9), edge * (1 + 1e-9)
        scale = delta ** a
        assert abs(fal(SCALAR, above, a, delta) - fal(SCALAR, below, a, delta)) <= 1e-7 * scale
        assert abs(sfal(SCALAR, above, a, delta, eps0) - sfal(SCALAR, below, a, delta, eps0)) <= 1e-7 * scale


@given(x=st.floats(-1e6, 1e6), eps0=widths)
def test_smooth_sign_is_odd_bounded_and_the_corrected_eq_32(x, eps0):
    s = smooth_sign(SCALAR, x, eps0)
    assert smooth_sign(SCALAR, -x, eps0) == -s
    assert -1.0 <= s <= 1.0
    if abs(x / eps0) < 30:  # strictly inside (-1, 1) while tanh is not rounded to 1
        assert -1.0 < s < 1.0
        assert s == pytest.approx(2.0 / (1.0 + math.exp(-x / eps0)) - 1.0, abs=1e-12)


@given(a=exponents, delta=widths, eps0=widths, x=st.floats(-20.0, 20.0), dx=st.floats(1e-6, 1.0))
def test_sfal_is_odd_and_increasing(a, delta, eps0, x, dx):
    assert sfal(SCALAR, -x, a, delta, eps0) == -sfal(SCALAR, x, a, delta, eps0)
    assert sfal(SCALAR, x + dx, a, delta, eps0) >= sfal(SCALAR, x, a, delta, eps0)


@given(a=exponents, delta=widths, eps0=widths, t=st.floats(-100.0, 100.0))
def test_sfal_inverse_round_trip(a, delta, eps0, t):
    S = sfal_inverse(SCALAR, t, a, delta, eps0)
    assert sfal(SCALAR, S, a, delta, eps0) == pytest.approx(t, rel=1e-9, abs=1e-12)


def test_scalar_and_array_nonlinearities_agree():
    x = np.linspace(-3, 3, 601)
    for a in (0.25, 0.5, 0.75, 1.25, 1.5):
        assert np.allclose(fal(np, x, a, 0.1), [fal(SCALAR, float(v), a, 0.1) for v in x], rtol=1e-15, atol=0)
        assert np.allclose(sfal(np, x, a, 0.1, 0.7), [sfal(SCALAR, float(v), a, 0.1, 0.7) for v in x],
                           rtol=1e-15, atol=0)


# ------------------------------------------------------------------------------- observer

def drive_observer(order, gains, d, *, T=3.0, t_d=1.0, noise=0.0, y0=0.0, seed=0):
    """Feed the observer a plant that matches its model (order 2: dy/dt = b0 u + d; order 3:
    d2y/dt2 = b0 u + d) under an exciting, clamped command; return (t, z3, d(t), y, z1)."""
    ch = Channel(ChannelGains(**gains), ControllerConfig(eso_order=order))
    b0, rng = ch.gains.b0, np.random.default_rng(seed)
    y, ydot, rows = y0, 0.0, []
    for k in range(int(round(T / DT))):
        t = k * DT
        dk = d if t >= t_d else 0.0
        u = 0.05 * math.sin(7 * t) - 0.02 * (ydot if order == 3 else y)  # keeps y bounded
        ch.propose(y + noise * rng.standard_normal(), 0.0)
        ch.commit(u)                         # the command held over the coming period
        rows.append((t, ch.z3, dk, y, ch.z1))
        for _ in range(20):
            if order == 2:
                y += DT / 20 * (b0 * u + dk)
            else:
                ydot += DT / 20 * (b0 * u + dk)
                y += DT / 20 * ydot
    return np.array(rows)


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("gains", [{}, TUNED_V], ids=["untuned", "tuned"])
def test_eso_z3_converges_to_a_constant_disturbance(order, gains):
    """Converges: from 1 s after a step disturbance d = 2 on, |z3 - d| <= 1e-3 |d| (order 2,
    whose model the test plant matches exactly) or <= 1e-2 |d| (order 3: a linearly
    interpolated measurement of a curved y leaves a small forced error)."""
    rows = drive_observer(order, gains, d=2.0, T=3.0, t_d=1.0)
    t, z3, dk = rows[:, 0], rows[:, 1], rows[:, 2]
    late = t >= 2.0
    tol = 1e-3 if order == 2 else 1e-2
    assert np.max(np.abs(z3[late] - dk[late])) <= tol * 2.0
    assert np.max(np.abs(z3[t < 1.0])) <= (1e-9 if order == 2 else 0.05)   # no false estimate


CORNERS = [(400.0, 1000.0, 5000.0), (400.0, 200.0, 1500.0), (60.0, 1000.0, 5000.0),
           (60.0, 200.0, 1500.0), (1000.0, 1000.0, 5000.0)]


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("betas", CORNERS, ids=[f"b{b[0]:.0f}-{b[1]:.0f}-{b[2]:.0f}" for b in CORNERS])
def test_observer_stable_over_the_tuner_ranges(order, betas):
    """Corners of the search box (beta1 60..400, beta2 200..1000, beta3 1500..5000, and beta1
    1000 beyond it), from a 1.0 initial estimation error, with a step disturbance d = -3:
    noise-free the estimates converge (|z1 - y| < 1e-4, |z3 - d| < 1e-2 |d| after 12 s; the
    slowest corner has a 1.2 s mode) without blowing up on the way (|z3| < 2 |d|); with 1 mm/s
    of measurement noise they stay bounded (|z3 - d| < |d| / 2)."""
    gains = dict(zip(("beta1", "beta2", "beta3"), betas))
    t, z3, dk, y, z1 = drive_observer(order, gains, d=-3.0, T=15.0, t_d=1.0, y0=1.0).T
    assert np.all(np.isfinite(z3)) and np.all(np.isfinite(z1))
    late = t >= 12.0
    assert np.max(np.abs(z1[late] - y[late])) < 1e-4
    assert np.max(np.abs(z3[late] - dk[late])) < 0.03
    assert np.max(np.abs(z3)) < 6.0
    t, z3, dk, y, z1 = drive_observer(order, gains, d=-3.0, T=6.0, t_d=1.0, y0=1.0, noise=1e-3).T
    assert np.max(np.abs(z3[t > 4.0] - dk[t > 4.0])) < 1.5


@settings(max_examples=40, deadline=None)
@given(beta1=st.floats(60.0, 1000.0), beta2=st.floats(200.0, 1000.0), b0=st.floats(5.0, 30.0),
       ys=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=30),
       us=st.lists(st.floats(-24.0, 24.0), min_size=30, max_size=30))
def test_order_2_observer_is_eq_30_in_error_form_to_rounding(beta1, beta2, b0, ys, us):
    """The observer integrates eq. 30 in its own form; carried in the observer error
    e1 = z1 - y_k instead (the form the loop used before, with y_k interpolated over the period)
    the same Euler sub-steps agree to rounding: |dz1| <= 1e-12 (|y| + 1), |dz3| <= 1e-10 |z3|.
    That is how much a run's numbers moved when the core took eq. 30's form."""
    g = ChannelGains(beta1=beta1, beta2=beta2, b0=b0)
    ch = Channel(g)
    n, h = ch.substeps, DT / ch.substeps
    z1 = z3 = u_prev = y_prev = None
    for k, y in enumerate(ys):
        ch.propose(y, 0.0)
        ch.commit(us[k])
        if z1 is None:                 # the observer starts at the first measurement
            z1, z3, y_prev = y, 0.0, y
        else:
            e1, dy, bu = z1 - y_prev, (y - y_prev) / n, b0 * u_prev
            for _ in range(n):
                e1, z3 = ((1.0 - h * beta1) * e1 + h * z3 + h * bu - dy,
                          z3 - h * beta2 * fal(SCALAR, e1, g.alpha1, g.delta))
            z1, y_prev = e1 + y, y
        u_prev = us[k]
        assert abs(ch.z1 - z1) <= 1e-12 * (abs(y) + 1.0)
        assert abs(ch.z3 - z3) <= 1e-10 * max(abs(z3), 1.0)


def test_substeps_grow_with_beta1():
    assert Channel(ChannelGains(beta1=400.0)).substeps == 4
    ch = Channel(ChannelGains(beta1=1000.0))
    assert ch.substeps == 10 and ch.gains.beta1 * ch._h <= 1.0 + 1e-12
    ch.set_gains(ChannelGains(beta1=150.0))
    assert ch.substeps == ControllerConfig().observer_substeps


def test_each_robot_of_a_batch_takes_its_own_substeps():
    """A particle's observer integrates as it would alone, whatever its swarm mates' beta1
    (and the two channels of a robot each take their own count)."""
    beta1 = [150.0, 1000.0, 450.0]
    lin = [ChannelGains(beta1=b) for b in beta1]
    ang = [ChannelGains(beta1=b) for b in reversed(beta1)]
    batch = VelocityController(stack_gains(lin), stack_gains(ang), shape=(3,))
    assert batch.linear.substeps_each.tolist() == [4, 10, 5] and batch.linear.substeps == 10
    assert batch.angular.substeps_each.tolist() == [5, 10, 4]
    singles = [VelocityController(lin[i], ang[i]) for i in range(3)]
    rng = np.random.default_rng(3)
    for k in range(200):
        v, w = rng.normal(0.5, 0.05, 3), rng.normal(0.0, 0.05, 3)
        u_l, u_r = batch.step(v, w, 0.5, 0.1)
        for i, c in enumerate(singles):   # numpy's and libm's pow may differ in the last bit
            np.testing.assert_allclose((u_l[i], u_r[i]), c.step(float(v[i]), float(w[i]), 0.5, 0.1),
                                       rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch.angular.z3, [c.angular.z3 for c in singles], rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------------- closed loop

CASES = [("v", {}), ("v", TUNED_V), ("v", TUNED_V5), ("w", UNTUNED_W), ("w", TUNED_W), ("w", TUNED_W5)]
CASE_IDS = ["v-untuned", "v-tuned-T3", "v-tuned-T5", "w-untuned", "w-tuned-T3", "w-tuned-T5"]


@pytest.mark.parametrize("kind,gains", CASES, ids=CASE_IDS)
def test_closed_loop_holds_setpoint_under_step_disturbance(kind, gains):
    """0.5 step at 0.5 s, step disturbance at 3 s, 3 mm/s (mrad/s) measurement noise.
    Over the last 0.5 s: mean error below 1 % of the setpoint, peak error below 4 %, command
    std below 0.1 V (no limit cycle); the disturbance's peak effect is bounded (v: 0.06 m/s,
    w: 0.25 rad/s) and the observer stays finite and bounded."""
    ch, r = closed_loop(kind, gains, T=7.0, noise=0.003)
    t, y_ref, y, u, z1, z3 = r[:, :6].T
    end = t >= 6.5
    assert abs(np.mean(y[end] - y_ref[end])) < 0.005
    assert np.max(np.abs(y[end] - y_ref[end])) < 0.02
    assert np.std(u[end]) < 0.1                                   # volts: no limit cycle
    peak = np.max(np.abs(y[t >= 3.0] - 0.5))
    assert peak < (0.06 if kind == "v" else 0.25)
    assert np.all(np.isfinite(r)) and np.max(np.abs(z3)) < 500.0


def test_third_order_eso_closed_loop_on_a_second_order_plant():
    """eso_order 3 (Han's form) regulates the loop it was written for, d2y/dt2 = b0 u + d, with
    eps0 = delta/2 (sfal's slope at 0 then equals fal's; eps0 = 1 leaves it underdamped)."""
    ch = Channel(ChannelGains(eps0=0.05), ControllerConfig(eso_order=3))
    y = ydot = 0.0
    err = []
    for k in range(700):
        t = k * DT
        u = ch.step(y, 0.5 if t >= 0.5 else 0.0)
        d = -5.0 if t >= 3.0 else 0.0
        for _ in range(10):
            ydot += DT / 10 * (20.0 * u + d)
            y += DT / 10 * ydot
        err.append(y - (0.5 if t >= 0.5 else 0.0))
    assert np.max(np.abs(err[-100:])) < 0.005


@pytest.mark.parametrize("kind,gains", CASES, ids=CASE_IDS)
def test_lyapunov_V_decreases_outside_a_band_on_the_matched_plant(kind, gains):
    """The Lyapunov argument assumes the ESO has the plant's b: on dy/dt = a y + b0 u (no lag,
    no delay), after the observer's first 0.05 s, V = S^2/2 decreases every period while
    |S| > 0.01 (2 % of the 0.5 step)."""
    ch = Channel(ChannelGains(**gains))
    plant = LagDelayPlant(PLANT[kind][0], ch.gains.b0, tau=0.0, delay=0)
    y, S = 0.0, []
    for _ in range(400):
        u = ch.step(y, 0.5)
        S.append(y - 0.5 + ch._I_last)          # the S (eq. 25) this command was computed from
        y = plant.step(u)
    S = np.array(S)
    V = S ** 2 / 2
    k = np.arange(5, len(S) - 1)
    outside = np.abs(S[k]) > 0.01
    assert outside.sum() > 5
    assert np.all(V[k + 1][outside] < V[k][outside])


@pytest.mark.parametrize("kind,gains", CASES, ids=CASE_IDS)
def test_lyapunov_band_on_the_test_plant(kind, gains):
    """With driver lag, a period of delay and b0 != b: after 0.15 s (the observer learning the
    b mismatch) V decreases every period while |S| > 0.1, and S never leaves that band again
    once inside it after that transient."""
    _, r = closed_loop(kind, gains, T=5.0, t_dist=99.0, ref_fn=lambda t: 0.5)
    S = r[:, 6]
    V = S ** 2 / 2
    k = np.arange(15, len(S) - 1)
    outside = np.abs(S[k]) > 0.1
    assert np.all(V[k + 1][outside] < V[k][outside])
    k_in = 15 + int(np.argmax(np.abs(S[15:]) < 0.1))
    assert k_in < 200 and np.all(np.abs(S[k_in:]) < 0.1)


# ------------------------------------------------------------------- saturation, anti-windup

def test_large_step_saturates_without_windup():
    """u_max 8 V: a 2 m/s request (unreachable: it needs about 19 V) for 2 s, then 0.5 m/s.
    With the clamped command committed, the sliding integral is frozen while clamped, the
    command leaves the clamp within 0.1 s of the drop and the speed is within 10 % of 0.5 m/s
    from 1.5 s after the drop on. Committing the raw command instead (no anti-windup, observer
    told a command that was never applied) is still clamped 3 s after the drop."""
    def run(anti_windup):
        ch = Channel(ChannelGains(), ControllerConfig(u_max=8.0))
        plant = LagDelayPlant(*PLANT["v"])
        y, rows = 0.0, []
        for k in range(800):
            t = k * DT
            u = ch.propose(y, 2.0 if t < 2.0 else 0.5)
            applied = min(max(u, -8.0), 8.0)
            ch.commit(applied if anti_windup else u)
            rows.append((t, y, applied, ch.sliding_integral))
            y = plant.step(applied)
        return np.array(rows).T

    t, y, u, I = run(True)
    clamped = (t > 0.3) & (t < 2.0)
    assert np.all(u[clamped] == 8.0)
    assert np.ptp(I[clamped]) == 0.0             # every winding increment was dropped
    assert np.all(u[(t >= 2.1) & (t < 3.0)] < 8.0)
    assert np.max(np.abs(y[t >= 3.5] - 0.5)) < 0.05
    t, y, u, I = run(False)
    assert np.all(u[(t >= 2.0) & (t < 5.0)] == 8.0)


# --------------------------------------------------------------------------------- bumpless

def test_gain_change_is_bumpless():
    """Untuned -> tuned (Table 3) in the middle of a ramp with a disturbance acting. Bound: the
    command's change across the switch is at most 0.05 V + 2x the largest step-to-step change of
    the 20 periods before it; a naive switch jumps by more than 1 V."""
    def run(bumpless):
        ch = Channel(ChannelGains(), ControllerConfig())
        plant = LagDelayPlant(*PLANT["v"])
        plant.d = -0.85
        y, us = 0.0, []
        for k in range(300):
            if k == 200:
                ch.set_gains(ChannelGains(**TUNED_V), bumpless=bumpless)
            u = ch.step(y, min(0.2 + 0.2 * k * DT, 0.8))
            us.append(u)
            y = plant.step(u)
        return np.array(us)

    us = run(True)
    before = np.max(np.abs(np.diff(us[180:200])))
    assert abs(us[200] - us[199]) <= 0.05 + 2 * before
    assert abs(run(False)[200] - us[199]) > 1.0


@pytest.mark.parametrize("order", [2, 3])
def test_set_gains_keeps_the_command_for_the_last_inputs(order):
    """The stated bound: for the last step's inputs, the new gains give the old command
    (to 1e-9 V); z3 + b0 u is unchanged."""
    ch = Channel(ChannelGains(), ControllerConfig(eso_order=order))
    plant = LagDelayPlant(0.0, 20.0) if order == 3 else LagDelayPlant(*PLANT["w"])
    y = 0.0
    for k in range(40):
        y = plant.step(ch.step(y, 0.4))
    _, _, e, y_ref, ydot_ref, _, u_last = ch._last     # the last period (smadrc._Period)
    model_rate = ch.z3 + ch.gains.b0 * ch._u_prev
    I_before = ch.sliding_integral
    ch.set_gains(ChannelGains(**TUNED_W))
    g = ch.gains
    assert ch.z3 + g.b0 * ch._u_prev == pytest.approx(model_rate, abs=1e-9)
    S = e + ch._I_last + (ch.sliding_integral - I_before)       # the S the last command saw
    u0 = ch._u0(SCALAR, S, ch.z1, ch.z2, y_ref, ydot_ref, sliding_rate(SCALAR, e, g.c_s, g.gamma))
    assert (u0 - ch.z3) / g.b0 == pytest.approx(u_last, abs=1e-9)


# ------------------------------------------------------------------------------- batching

def batch_scenario(ctrl, n_steps=250, shape=None, nan_at=None, gains_at=None, new_gains=None):
    """Drive a VelocityController on the two test plants: reference steps, a saturating request,
    a disturbance, optionally a NaN measurement and a mid-run gain change."""
    pv = LagDelayPlant(*PLANT["v"], shape=shape)
    pw = LagDelayPlant(*PLANT["w"], shape=shape)
    v = w = 0.0 if shape is None else np.zeros(shape)
    out = []
    for k in range(n_steps):
        v_d = 0.5 if k < 120 else 1.1
        w_d = 0.3 if k < 60 else (-2.0 if k < 140 else 0.4)
        pv.d = -0.8 if k >= 180 else 0.0
        v_meas = v
        if nan_at is not None and k == nan_at[0]:
            v_meas = math.nan if shape is None else np.where(np.arange(shape[0]) == nan_at[1], np.nan, v)
        if gains_at is not None and k == gains_at:
            ctrl.set_gains(linear=new_gains[0], angular=new_gains[1])
        u_l, u_r = ctrl.step(v_meas, w, v_d, w_d)
        out.append((u_l, u_r, *ctrl.disturbance, ctrl.linear.sliding_integral, ctrl.linear.z1))
        u_v, u_w = (u_r + u_l) / 2, (u_r - u_l) / 2
        v, w = pv.step(u_v), pw.step(u_w)
    return out


def test_batched_equals_scalar_runs():
    """N = 5 particles with different gains (and a NaN on particle 3, saturation at 12 V, a
    mid-run gain change) give the same numbers as 5 scalar controllers, to 1e-9."""
    rng = np.random.default_rng(7)
    lin = [ChannelGains(k1=float(rng.uniform(60, 400)), k2=float(rng.uniform(40, 400)),
                        b0=float(rng.uniform(5, 30)), beta1=float(rng.uniform(60, 400)),
                        beta2=float(rng.uniform(200, 1000)), c_s=float(rng.uniform(0.2, 2)),
                        gamma=float(rng.uniform(0.3, 0.9)), eps0=float(rng.uniform(0.3, 1.5)))
           for _ in range(5)]
    ang = [ChannelGains(k1=float(rng.uniform(60, 400)), b0=float(rng.uniform(10, 30)),
                        beta1=float(rng.uniform(60, 400))) for _ in range(5)]
    new_lin = [ChannelGains(**TUNED_V, c_s=float(rng.uniform(0.2, 2))) for _ in range(5)]
    cfg = ControllerConfig(u_max=12.0)
    batch = VelocityController(stack_gains(lin), stack_gains(ang), cfg, shape=(5,))
    got = batch_scenario(batch, shape=(5,), nan_at=(100, 3), gains_at=150,
                         new_gains=(stack_gains(new_lin), None))
    assert any(np.any(np.abs(row[0]) == 12.0) for row in got)        # the clamp was exercised
    for i in range(5):
        single = VelocityController(lin[i], ang[i], cfg)
        want = batch_scenario(single, nan_at=(100, None) if i == 3 else None, gains_at=150,
                              new_gains=(new_lin[i], None))
        np.testing.assert_allclose([[c[i] for c in row] for row in got], want, rtol=1e-9, atol=1e-9)
    assert batch.rejected_steps.tolist() == [0, 0, 0, 1, 0]


def test_channel_accepts_a_mapping_of_arrays_and_broadcasts_scalars():
    ch = Channel({"k1": np.array([100.0, 200.0]), "b0": 25.0}, shape=(2,))
    assert ch.gains["k1"].tolist() == [100.0, 200.0] and ch.gains["b0"].tolist() == [25.0, 25.0]
    assert ch.gains["k2"].tolist() == [80.0, 80.0]
    u = ch.step(np.zeros(2), np.full(2, 0.5))
    assert u.shape == (2,) and u[1] != u[0]
    with pytest.raises(ValueError, match="shape"):
        Channel({"k1": np.array([1.0, 2.0])})
    with pytest.raises(ValueError, match="shape"):
        ch.step(np.zeros(3), 0.0)


# ------------------------------------------------------------------------- bad parameters

@pytest.mark.parametrize("field,value", [("b0", 0.0), ("b0", -20.0), ("k1", 0.0), ("k2", -1.0),
                                         ("k3", 0.0), ("beta1", 0.0), ("beta2", -450.0),
                                         ("beta3", 0.0), ("gamma", 0.0), ("gamma", 1.0),
                                         ("gamma", 1.5), ("c_s", 0.0), ("eps0", 0.0),
                                         ("delta", 0.0), ("k1", math.nan), ("beta3", math.inf),
                                         ("b0", math.nan), ("alpha1", 1.5)])
def test_bad_gain_is_a_parameter_error_naming_the_field(field, value):
    for build in (lambda: ChannelGains(**{field: value}),
                  lambda: params.validate(ChannelGains, {field: value}),
                  lambda: Channel({field: value}),
                  lambda: VelocityController(angular={field: value})):
        with pytest.raises(ParameterError, match=f"'{field}'"):
            build()
    arrays = stack_gains([ChannelGains()] * 3)
    arrays[field] = np.array([arrays[field][0], value, arrays[field][0]])
    with pytest.raises(ParameterError, match=f"particle 1: '{field}'"):
        Channel(arrays, shape=(3,))


def test_cross_field_and_config_checks():
    with pytest.raises(ParameterError, match="alpha2"):
        ChannelGains(alpha1=0.3, alpha2=0.5)
    with pytest.raises(ParameterError, match="eso_order"):
        ControllerConfig(eso_order=4)
    with pytest.raises(ParameterError, match="output_mode"):
        ControllerConfig(output_mode="current")
    with pytest.raises(ParameterError, match="dt"):
        params.validate(ControllerConfig, {"dt": -0.01})
    with pytest.raises(ParameterError, match="unknown"):
        Channel({"k4": 1.0})


def test_set_gains_is_all_or_nothing():
    ctrl = VelocityController()
    ctrl.step(0.0, 0.0, 0.5, 0.2)
    before = (ctrl.linear.gains, ctrl.angular.gains)
    with pytest.raises(ParameterError, match="'gamma'"):
        ctrl.set_gains(linear=ChannelGains(**TUNED_V), angular={"gamma": 2.0})
    assert (ctrl.linear.gains, ctrl.angular.gains) == before


# ------------------------------------------------------------------------------- bad input

@given(bad=st.sampled_from([math.nan, math.inf, -math.inf]), where=st.sampled_from(range(4)))
@settings(max_examples=20, deadline=None)
def test_non_finite_input_gives_zero_command_and_the_loop_continues(bad, where):
    ctrl, twin = VelocityController(), VelocityController()
    inputs = [0.2, 0.1, 0.5, 0.3]
    for _ in range(30):
        ctrl.step(*inputs)
        twin.step(*inputs)
    broken = list(inputs)
    broken[where] = bad
    assert ctrl.step(*broken) == (0.0, 0.0)
    assert ctrl.last_step_rejected and ctrl.rejected_steps == 1
    for z in (ctrl.linear.z1, ctrl.linear.z3, ctrl.angular.z1, ctrl.angular.z3,
              ctrl.linear.sliding_integral):
        assert math.isfinite(z)
    u = ctrl.step(*inputs)                      # next good sample: a normal command again
    assert not ctrl.last_step_rejected
    assert all(math.isfinite(c) for c in u)
    u_twin = twin.step(*inputs)
    assert max(abs(a - b) for a, b in zip(u, u_twin)) < 1.0   # continues where it was


def test_overflowing_measurement_is_rejected_not_raised():
    ch = Channel()
    ch.step(0.1, 0.5)
    assert ch.step(1e300, 0.5) == 0.0 and ch.last_step_rejected
    assert math.isfinite(ch.z1) and math.isfinite(ch.z3)
    batch = Channel(shape=(2,))
    u = batch.step(np.array([1e300, 0.1]), np.array([0.5, 0.5]))
    assert u[0] == 0.0 and batch.last_step_rejected.tolist() == [True, False]
    assert np.all(np.isfinite(batch.z3))


# ----------------------------------------------------------------------- mixing and limits

@given(v=st.floats(-3, 3), w=st.floats(-6, 6), v_d=st.floats(-1.5, 1.5), w_d=st.floats(-3, 3),
       u_max=st.floats(1.0, 48.0), mode=st.sampled_from(["voltage", "speed"]))
@settings(max_examples=60, deadline=None)
def test_tracks_are_clamped_and_the_angular_share_is_kept_first(v, w, v_d, w_d, u_max, mode):
    cfg = ControllerConfig(u_max=u_max, output_mode=mode)
    ctrl = VelocityController(config=cfg)
    twin = Channel(ChannelGains(), cfg)            # the angular channel's unclamped proposal
    twin_w = twin.propose(w, w_d)
    twin.commit(0.0)
    u_l, u_r = ctrl.step(v, w, v_d, w_d)
    limit = u_max if mode == "voltage" else 1.2
    assert abs(u_l) <= limit + 1e-12 and abs(u_r) <= limit + 1e-12
    u_w = (u_r - u_l) / 2
    assert u_w == pytest.approx(max(-limit, min(limit, twin_w)), abs=1e-9)
    assert ctrl.last_step_saturated == (abs(ctrl.linear._last[-1]) + abs(twin_w) > limit)


def test_reset_restarts_the_observer_at_the_measurement():
    ctrl, fresh = VelocityController(), VelocityController()
    for k in range(50):
        ctrl.step(0.3, 0.2, 0.5, 0.1 * k)
    ctrl.reset()
    assert ctrl.disturbance == (0.0, 0.0) and ctrl.linear.sliding_integral == 0.0
    assert ctrl.step(0.4, -0.1, 0.5, 0.2) == fresh.step(0.4, -0.1, 0.5, 0.2)
    assert ctrl.linear.z1 == pytest.approx(0.4) and ctrl.angular.z1 == pytest.approx(-0.1)


def test_a_batch_runs_one_stacked_channel_linear_rows_first():
    assert VelocityController().stacked is None
    ctrl = VelocityController(linear={"k1": np.array([100.0, 110.0])}, angular={"k1": 300.0},
                              shape=(2,))
    assert ctrl.stacked.shape == (4,)
    assert ctrl.stacked.gains["k1"].tolist() == [100.0, 110.0, 300.0, 300.0]
