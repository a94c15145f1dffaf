"""The crawler plant: steady states from Tables 1-2, breakaway, current limit, delay, presets,
batched == scalar, bad input."""

from __future__ import annotations

import dataclasses
import math
import os
import sys

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

# resources.share_dir asks ament_index first, which raises without AMENT_PREFIX_PATH (the
# Makefile sets it; a bare pytest run may not).
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

from crawler_sm_adrc.core.params import ParameterError  # noqa: E402
from crawler_sm_adrc.core.plant import CrawlerPlant, PlantParams, derived, load_plant_params  # noqa: E402
from crawler_sm_adrc.core.resources import config_path  # noqa: E402
from crawler_sm_adrc.core.terrain import Terrain, TerrainParams  # noqa: E402

DT = 0.01
P = PlantParams()
C = derived(P)
D = P.b / 2


def run(plant, u_left, u_right, seconds):
    for _ in range(int(round(seconds / plant.dt))):
        plant.step(u_left, u_right)
    return plant


def steady_v(u):
    """Flat-ground steady speed of the motor model under u volts on both tracks (eq. 5, 7, 9)."""
    return (2 * C["force_per_volt"] * u - C["F_f"]) / (2 * C["damping"])


# ---- the consistent reading of Tables 1-2 -------------------------------------------------------

def test_derived_constants_match_the_method_notes():
    assert C["force_per_volt"] == pytest.approx(178, rel=0.005)   # N/V per track
    assert C["damping"] == pytest.approx(1.7e3, rel=0.03)         # N per m/s per track
    assert C["a1"] == pytest.approx(-32, rel=0.03)
    assert C["b1"] == pytest.approx(3.4, rel=0.01)
    assert C["a2"] == pytest.approx(-41, rel=0.03)
    assert C["b2"] == pytest.approx(17.3, rel=0.01)
    assert C["M_mu"] == pytest.approx(121, rel=0.01)
    # The first_order defaults are the motor model's equivalent (one home, kept consistent).
    for k in ("a1", "a2", "b1", "b2"):
        assert getattr(P, k) == pytest.approx(C[k], rel=0.01)


@pytest.mark.parametrize("u, region", [(5.0, (0.45, 0.55)), (11.0, (1.05, 1.25))])
def test_steady_speed_under_constant_voltage(u, region):
    plant = run(CrawlerPlant(P, dt=DT), u, u, 2.0)
    assert region[0] < plant.v < region[1]
    assert plant.v == pytest.approx(steady_v(u), abs=1e-6)
    assert plant.omega == 0.0 and plant.theta == 0.0
    assert plant.v_left == pytest.approx(plant.v) and plant.v_right == pytest.approx(plant.v)
    # The current that holds it just beats rolling resistance: F_f / 2 per track.
    assert plant.i_left == pytest.approx(C["F_f"] / 2 / C["K_F"], rel=1e-6)
    assert plant.x == pytest.approx(plant.v * 2.0, rel=0.05)


def test_first_order_model_with_default_coefficients_agrees_with_the_motor_model():
    fo = run(CrawlerPlant(dataclasses.replace(P, model="first_order"), dt=DT), 5.0, 5.0, 2.0)
    assert fo.v == pytest.approx(steady_v(5.0), rel=0.01)
    assert fo.i_left == 0.0 and fo.F_left == 0.0


def test_turning_in_place_must_overcome_the_steering_resistance():
    breakaway = C["M_mu"] / (2 * C["force_per_volt"] * D)   # u_w where (F_R - F_L) d = M_mu
    assert breakaway == pytest.approx(1.36, abs=0.01)
    below = run(CrawlerPlant(P, dt=DT), -0.95 * breakaway, 0.95 * breakaway, 2.0)
    assert below.omega == 0.0 and below.theta == 0.0 and below.v == 0.0
    u_w = 3.0
    above = run(CrawlerPlant(P, dt=DT), -u_w, u_w, 2.0)
    expected = (2 * C["force_per_volt"] * u_w * D - C["M_mu"]) / (2 * C["damping"] * D * D)
    assert above.omega == pytest.approx(expected, rel=1e-6)
    assert above.omega > 0.5
    assert abs(above.v) < 1e-12 and abs(above.x) < 1e-12


def test_stopping_does_not_chatter():
    plant = CrawlerPlant(P, dt=DT)
    plant.reset(0.0, 0.0, 0.0, v=0.5, omega=0.5)
    vs, ws = [], []
    for _ in range(100):
        plant.step(0.0, 0.0)
        vs.append(plant.v)
        ws.append(plant.omega)
    assert np.all(np.diff(vs) <= 0) and np.all(np.diff(ws) <= 0)   # monotone, never through 0
    assert vs[-1] == 0.0 and ws[-1] == 0.0


def test_current_limit_bounds_the_force():
    plant = CrawlerPlant(P, dt=DT)
    v_prev = 0.0
    limited = 0
    for _ in range(30):
        plant.step(P.u_max, P.u_max)
        assert abs(plant.i_left) <= P.i_max + 1e-9
        assert plant.F_left <= C["F_max"] + 1e-9
        accel = (plant.v - v_prev) / DT
        assert accel <= (2 * C["F_max"] - C["F_f"]) / P.m + 1e-6
        if plant.i_left == pytest.approx(P.i_max):
            limited += 1
            assert accel == pytest.approx((2 * C["F_max"] - C["F_f"]) / P.m, rel=1e-6)
        v_prev = plant.v
    assert limited >= 5
    # A higher limit accelerates harder: the limit, not the voltage, was what bounded it.
    higher = run(CrawlerPlant(dataclasses.replace(P, i_max=2 * P.i_max), dt=DT), P.u_max, P.u_max, 0.1)
    assert higher.v > 1.5 * run(CrawlerPlant(P, dt=DT), P.u_max, P.u_max, 0.1).v


def test_voltage_command_is_clamped_to_the_bus():
    a = run(CrawlerPlant(P, dt=DT), 1000.0, 1000.0, 1.0)
    b = run(CrawlerPlant(P, dt=DT), P.u_max, P.u_max, 1.0)
    assert a.v == b.v and a.u_left == pytest.approx(P.u_max)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delay_is_exactly_delay_steps_periods(delay):
    rng = np.random.default_rng(1)
    commands = rng.uniform(-10, 10, size=(40, 2))
    ref = CrawlerPlant(dataclasses.replace(P, delay_steps=0), dt=DT)
    late = CrawlerPlant(dataclasses.replace(P, delay_steps=delay), dt=DT)
    ref_states = []
    for k, (ul, ur) in enumerate(commands):
        ref.step(ul, ur)
        late.step(ul, ur)
        ref_states.append((ref.x, ref.y, ref.theta, ref.v, ref.omega))
        if k < delay:  # nothing has arrived yet: the robot stays at rest
            assert (late.x, late.y, late.theta, late.v, late.omega) == (0.0, 0.0, 0.0, 0.0, 0.0)
        else:          # exactly the undelayed response, delay periods later
            assert (late.x, late.y, late.theta, late.v, late.omega) == ref_states[k - delay]


def test_one_period_of_delay_by_default():
    assert P.delay_steps == 1
    plant = CrawlerPlant(P, dt=DT)
    plant.step(5.0, 5.0)
    assert plant.v == 0.0 and plant.u_left == 0.0
    plant.step(0.0, 0.0)
    assert plant.v > 0.0 and plant.u_left > 0.0


def test_driver_lag_is_first_order():
    plant = CrawlerPlant(dataclasses.replace(P, delay_steps=0), dt=DT)
    plant.step(10.0, 10.0)
    # Mean driver output over the first period: u (1 - tau/dt (1 - exp(-dt/tau))).
    tau = P.tau
    assert plant.u_left == pytest.approx(10.0 * (1 - tau / DT * (1 - math.exp(-DT / tau))), rel=1e-12)
    no_lag = CrawlerPlant(dataclasses.replace(P, delay_steps=0, tau=0.0), dt=DT)
    no_lag.step(10.0, 10.0)
    assert no_lag.u_left == 10.0


def test_substeps_change_little():
    def response(sub):
        plant = CrawlerPlant(dataclasses.replace(P, substeps=sub), dt=DT)
        out = []
        for k in range(60):
            plant.step(5.0, 5.0 + 4.0 * (k > 20))
            out.append((plant.v, plant.omega))
        return np.array(out)
    coarse, fine = response(1), response(20)
    assert np.max(np.abs(coarse - fine), axis=0) == pytest.approx([0, 0], abs=0.005)


def test_wheel_inertia_slows_the_response_not_the_steady_state():
    heavy = dataclasses.replace(P, Je=1.05)
    ch = derived(heavy)
    assert ch["m_e"] == pytest.approx(P.m + 2 * 1.05 / P.r ** 2)
    assert ch["a1"] == pytest.approx(C["a1"] * P.m / ch["m_e"])
    light = run(CrawlerPlant(P, dt=DT), 5.0, 5.0, 0.1)
    slow = run(CrawlerPlant(heavy, dt=DT), 5.0, 5.0, 0.1)
    assert slow.v < 0.6 * light.v
    assert run(CrawlerPlant(heavy, dt=DT), 5.0, 5.0, 3.0).v == pytest.approx(steady_v(5.0), rel=1e-4)


@pytest.mark.parametrize("mode", ["voltage", "speed"])
def test_reset_in_motion_holds_the_motion(mode):
    plant = CrawlerPlant(P, dt=DT, input_mode=mode)
    plant.reset(1.0, 2.0, 0.3, v=0.5, omega=0.2)
    u = plant.steady_command(0.5, 0.2)
    run(plant, *u, 1.0)
    assert plant.v == pytest.approx(0.5, abs=1e-9)
    assert plant.omega == pytest.approx(0.2, abs=1e-9)
    assert plant.theta == pytest.approx(0.3 + 0.2 * 1.0, abs=1e-9)


def test_speed_mode_tracks_the_track_speed_setpoint():
    plant = CrawlerPlant(P, dt=DT, input_mode="speed")
    run(plant, 0.5, 0.5, 0.2)
    assert 0.35 < plant.v < 0.55                          # first order with ~speed_tau
    run(plant, 0.5, 0.5, 5.0)
    assert plant.v == pytest.approx(0.5, abs=1e-3)        # the integral removes the offset
    run(plant, 0.3, 0.7, 5.0)                             # differential: turning
    assert plant.v == pytest.approx(0.5, abs=2e-3)
    assert plant.omega == pytest.approx(0.4 / P.b, abs=5e-3)


def test_speed_mode_respects_the_current_limit():
    plant = CrawlerPlant(P, dt=DT, input_mode="speed")
    currents = []
    for _ in range(20):
        plant.step(3.0, 3.0)   # demands Kp * 3 m/s ~ 90 A
        currents.append(plant.i_left)
    assert max(currents) == pytest.approx(P.i_max) and min(currents) >= 0.0


def test_terrain_slope_slows_the_climb():
    slope = TerrainParams(bump_height=0.0, slope=0.05, skid_mean=0.0, skid_var=0.0, resist_var=0.0,
                          slip_angle_lateral=0.0, cross_slope_yaw=0.0, slip_angle_slope=0.0)
    terrain = Terrain(slope, seed=2)
    gx, gy = terrain.gradient(0.0, 0.0)
    uphill = math.atan2(gy, gx)
    plant = CrawlerPlant(P, terrain, dt=DT)
    plant.reset(0.0, 0.0, uphill)
    run(plant, 5.0, 5.0, 2.0)
    grade = math.tan(0.05)
    expected = (2 * C["force_per_volt"] * 5.0 - C["F_f"] - P.m * P.g * grade) / (2 * C["damping"])
    assert plant.F_c == pytest.approx(P.m * P.g * grade, rel=1e-6)
    assert plant.v == pytest.approx(expected, abs=1e-6)
    assert plant.omega == pytest.approx(0.0, abs=1e-12)


# ---- batched == scalar ----------------------------------------------------------------------

@pytest.mark.parametrize("model, mode", [("motor", "voltage"), ("motor", "speed"), ("first_order", "voltage")])
def test_batch_equals_scalar_plants(model, mode):
    params = dataclasses.replace(P, model=model)
    terrain = Terrain(TerrainParams(), seed=4)
    n = 4
    x0, y0, th0 = np.array([0.0, 1.0, -2.0, 3.0]), np.array([0.0, 0.5, 1.0, -1.0]), np.array([0.0, 1.0, 2.0, -2.5])
    batch = CrawlerPlant(params, terrain, DT, shape=n, input_mode=mode)
    batch.reset(x0, y0, th0, v=np.array([0.0, 0.3, 0.0, 0.5]))
    single = [CrawlerPlant(params, terrain, DT, input_mode=mode) for _ in range(n)]
    for i, s in enumerate(single):
        s.reset(x0[i], y0[i], th0[i], v=[0.0, 0.3, 0.0, 0.5][i])
    rng = np.random.default_rng(7)
    scale = 12.0 if mode == "voltage" else 1.0
    for k in range(300):
        base = rng.uniform(-1, 1, n) * scale
        turn = rng.uniform(-0.5, 0.5, n) * scale
        ul, ur = base - turn, base + turn
        batch.step(ul, ur)
        for i, s in enumerate(single):
            s.step(float(ul[i]), float(ur[i]))
    for name in ("x", "y", "theta", "v", "omega", "v_left", "v_right", "i_left", "i_right",
                 "u_left", "u_right", "F_left", "F_right", "F_c", "M_c", "phi"):
        got = np.asarray(getattr(batch, name), dtype=float)
        want = np.array([getattr(s, name) for s in single], dtype=float)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=name)
    assert np.ptp(batch.x) > 0.5  # they really went different ways
    for s in single:
        assert isinstance(s.x, float) and isinstance(s.v_left, float)


def test_batch_accepts_scalar_commands_and_2d_shapes():
    plant = CrawlerPlant(P, dt=DT, shape=(2, 3))
    run(plant, 5.0, 5.0, 1.0)
    assert plant.v.shape == (2, 3) and np.allclose(plant.v, plant.v[0, 0])
    ul, ur = np.arange(6.0).reshape(2, 3), np.arange(6.0)[::-1].reshape(2, 3) + 2.0
    flat = run(CrawlerPlant(P, Terrain(TerrainParams(), 1), DT, shape=6), ul.ravel(), ur.ravel(), 1.0)
    grid = run(CrawlerPlant(P, Terrain(TerrainParams(), 1), DT, shape=(2, 3)), ul, ur, 1.0)
    for name in ("x", "theta", "v", "omega", "v_left", "i_right"):
        np.testing.assert_allclose(np.ravel(getattr(grid, name)), getattr(flat, name), atol=1e-12)
    with pytest.raises(ValueError):
        plant.step(np.zeros(4), np.zeros(4))


# ---- bad input ------------------------------------------------------------------------------

def test_nonfinite_command_is_zero_and_counted():
    plant, ref = CrawlerPlant(P, dt=DT), CrawlerPlant(P, dt=DT)
    for u in (float("nan"), float("inf"), -float("inf")):
        plant.step(u, 5.0)
        ref.step(0.0, 5.0)
    run(plant, 0.0, 5.0, 0.5)
    run(ref, 0.0, 5.0, 0.5)
    assert plant.nonfinite_commands == 3
    assert (plant.x, plant.y, plant.theta, plant.v, plant.omega) == (ref.x, ref.y, ref.theta, ref.v, ref.omega)
    batch = CrawlerPlant(P, dt=DT, shape=3)
    batch.step(np.array([np.nan, 1.0, 2.0]), np.array([1.0, 1.0, np.inf]))
    batch.step(np.array([np.nan, 1.0, 2.0]), np.array([1.0, 1.0, 2.0]))
    np.testing.assert_array_equal(batch.nonfinite_commands, [2, 0, 1])
    run(batch, 3.0, 3.0, 0.5)
    assert np.all(np.isfinite(batch.x)) and np.all(np.isfinite(batch.v))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.floats(allow_nan=True, allow_infinity=True, width=64)),
                min_size=1, max_size=60),
       st.sampled_from(["voltage", "speed"]),
       st.floats(0.5, 2.0), st.floats(0.5, 2.0), st.floats(0.0, 1.5))
def test_any_command_keeps_the_state_finite_and_bounded(commands, mode, mass_scale, mu_scale, je):
    params = dataclasses.replace(P, m=P.m * mass_scale, mu=P.mu * mu_scale, Je=je)
    plant = CrawlerPlant(params, dt=DT, input_mode=mode)
    v_bound = derived(params)["v_no_load"] * 1.01
    for ul, ur in commands:
        plant.step(ul, ur)
        state = (plant.x, plant.y, plant.theta, plant.v, plant.omega, plant.i_left, plant.i_right)
        assert all(math.isfinite(s) for s in state)
        assert abs(plant.v_left) <= v_bound and abs(plant.v_right) <= v_bound
        assert abs(plant.i_left) <= params.i_max + 1e-9 and abs(plant.i_right) <= params.i_max + 1e-9


def test_bad_construction_and_reset_are_refused():
    with pytest.raises(ValueError, match="dt"):
        CrawlerPlant(P, dt=0.0)
    with pytest.raises(ValueError, match="input_mode"):
        CrawlerPlant(P, input_mode="torque")
    with pytest.raises(ValueError, match="speed"):
        CrawlerPlant(dataclasses.replace(P, model="first_order"), input_mode="speed")
    with pytest.raises(ValueError, match="PlantParams"):
        CrawlerPlant({"m": 1.0})
    plant = CrawlerPlant(P)
    with pytest.raises(ValueError, match="x"):
        plant.reset(float("nan"), 0.0, 0.0)


# ---- presets --------------------------------------------------------------------------------

def test_default_preset_is_the_dataclass_defaults():
    assert load_plant_params("default") == PlantParams()


def test_paper_printed_preset_runs_the_printed_model():
    params = load_plant_params("paper_printed")
    assert (params.model, params.a1, params.a2, params.b1, params.b2) == ("first_order", -0.01, -0.23, 0.04, 0.03)
    plant = run(CrawlerPlant(params, dt=DT), 1.0, 1.0, 1.0)
    # v' = a1 v + b1 u: nearly a pure integrator, b1 u t.
    assert plant.v == pytest.approx(0.04 / 0.01 * (1 - math.exp(-0.01 * 1.0)), rel=1e-4)
    plant = run(CrawlerPlant(params, dt=DT), -1.0, 1.0, 1.0)
    assert plant.omega == pytest.approx(0.03 / 0.23 * (1 - math.exp(-0.23 * 1.0)), rel=1e-4)


def _write_preset(tmp_path, drop=None, rename=None, value=None):
    """The default preset, with one field dropped, renamed or changed, as a file."""
    doc = yaml.safe_load(config_path("plant", "default.yaml").read_text())
    if drop:
        del doc[drop]
    if rename:
        doc[rename[1]] = doc.pop(rename[0])
    if value:
        doc[value[0]] = value[1]
    path = tmp_path / "preset.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_preset_with_a_missing_field_names_it(tmp_path):
    with pytest.raises(ParameterError, match="missing parameter 'mu'"):
        load_plant_params(_write_preset(tmp_path, drop="mu"))


def test_preset_with_a_misspelt_field_names_it(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter 'kB'") as err:
        load_plant_params(_write_preset(tmp_path, rename=("kb", "kB")))
    assert "missing parameter 'kb'" in str(err.value)


def test_preset_with_a_bad_value_names_it(tmp_path):
    with pytest.raises(ParameterError, match="'i_max'"):
        load_plant_params(_write_preset(tmp_path, value=("i_max", -5.0)))
    with pytest.raises(ParameterError, match="'model'"):
        load_plant_params(_write_preset(tmp_path, value=("model", "magic")))


def test_unknown_preset_name_is_a_parameter_error():
    with pytest.raises(ParameterError, match="no_such_plant"):
        load_plant_params("no_such_plant")
