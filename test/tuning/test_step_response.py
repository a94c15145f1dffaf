"""The step-response metrics on known responses, and the closed-loop steps they are read from."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.core.plant import load_plant_params
from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.terrain import load_terrain_params
from crawler_sm_adrc.tools import compare, step_response as step_tool
from crawler_sm_adrc.tuning.fitness import load_bounds
from crawler_sm_adrc.tuning.step_response import simulate_steps, step_check, step_metrics

T = np.linspace(0.0, 10.0, 100_001)


def second_order(zeta: float, wn: float = 4.0) -> np.ndarray:
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    phi = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1.0 - zeta * zeta)


def test_a_first_order_response_has_no_overshoot_and_settles_at_tau_ln_20():
    tau, target = 0.3, 0.6
    m = step_metrics(T, target * (1.0 - np.exp(-T / tau)), target)
    assert m.overshoot == 0.0 and m.ringing == 0.0
    assert m.settling_time == pytest.approx(tau * math.log(20.0), abs=2e-4)
    assert abs(m.steady_error) < 1e-4


@pytest.mark.parametrize("zeta", [0.15, 0.3, 0.5])
def test_a_damped_second_order_response_has_the_analytic_overshoot_and_second_peak(zeta):
    decay = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
    m = step_metrics(T, -0.4 * second_order(zeta), -0.4)      # a negative step reads the same
    assert m.overshoot == pytest.approx(decay, abs=1e-6)
    assert m.ringing == pytest.approx(decay ** 3, abs=1e-6)
    assert m.peak == pytest.approx(-0.4 * (1.0 + decay), abs=1e-6)


def test_a_batch_reads_each_column_as_alone_and_an_unsettled_run_never_settles():
    y = np.stack([1.0 - np.exp(-T), second_order(0.3), 1.0 + 0.5 * np.sin(3.0 * T)], axis=1)
    batch = step_metrics(T, y, 1.0)
    for j in range(3):
        alone = step_metrics(T, y[:, j], 1.0)
        for field in dataclasses.fields(alone):
            assert getattr(batch, field.name)[j] == pytest.approx(getattr(alone, field.name), rel=1e-12)
    assert batch.settling_time[2] == math.inf and batch.ringing[2] == pytest.approx(0.5, abs=1e-6)
    blown = step_metrics(T, np.where(T > 5, np.nan, 1.0 - np.exp(-T)), 1.0)
    assert blown.overshoot == math.inf and blown.settling_time == math.inf


def test_bad_input_is_refused_naming_it():
    with pytest.raises(ValueError, match="target"):
        step_metrics(T, T, 0.0)
    with pytest.raises(ValueError, match="band"):
        step_metrics(T, T, 1.0, band=1.5)
    with pytest.raises(ValueError, match="channel"):
        simulate_steps(load_plant_params("default"), None, None, "yaw")


def test_closed_loop_batch_equals_single_runs_and_reaches_the_step():
    plant, grass = load_plant_params("default"), load_terrain_params("grass")
    gains = [load_gains_file(config_path("gains", f)) for f in ("v_sma.yaml", "u_sma.yaml")]
    space = load_bounds(base=gains[0])
    X = np.stack([space.vector(*g) for g in gains])
    lin, ang = space.arrays(X)
    for channel in ("linear", "angular"):
        t, yb = simulate_steps(plant, lin, ang, channel, terrain=grass, shape=2)
        for j, (gl, ga) in enumerate(gains):
            _, y1 = simulate_steps(plant, gl, ga, channel, terrain=grass)
            np.testing.assert_allclose(yb[:, j], y1, rtol=1e-9, atol=1e-12)
    m = step_check(plant, *gains[0], terrain=grass)
    assert abs(m["linear"].steady_error) < 0.05 and abs(m["angular"].steady_error) < 0.05


def test_a_slower_robot_rings_more_under_the_same_gains():
    """The check sees what a first day on a slower robot shows: the same gains, more overshoot."""
    base = load_plant_params("default")
    slow = dataclasses.replace(base, delay_steps=5, tau=0.1, m=150.0, J=base.J * 150.0 / 105.0)
    gains = load_gains_file(config_path("gains", "v_sma.yaml"))
    fast_w, slow_w = (step_check(p, *gains)["angular"] for p in (base, slow))
    assert slow_w.overshoot > fast_w.overshoot


def test_crawler_compare_step_response_prints_a_row_per_step_and_fails_over_a_limit(capsys):
    argv = ["--step-response", "--gains", "config/gains/v_sma.yaml", "--plant", "default",
            "--terrain", "flat", "grass", "--duration", "3"]
    assert compare.main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("| v_sma | default, ") == 4 and "| omega |" in out
    assert compare.main(argv + ["--max-overshoot", "0"]) == 1
    assert step_tool.main(["--gains", "no/such.yaml"]) == 2
    assert "not found" in capsys.readouterr().err


def test_a_stand_in_robot_takes_the_same_steps_one_at_a_time():
    from crawler_sm_adrc.standin import load_robot_params

    robot = load_robot_params("config/standin/heavy_slow.yaml")
    gains = load_gains_file(config_path("gains", "v_sma.yaml"))
    m = step_check(robot, *gains, terrain=load_terrain_params("grass"))
    assert abs(m["angular"].steady_error) < 0.05 and m["angular"].settling_time < 5.0
    with pytest.raises(ValueError, match="one robot"):
        simulate_steps(robot, {}, {}, "linear", shape=2)
