"""core/eso.py: the observers estimate what their model leaves out; the sub-step masks."""

from __future__ import annotations

import numpy as np
import pytest

from crawler_sm_adrc.core.eso import eso2, nleso
from crawler_sm_adrc.core.xp import SCALAR

DT, N = 0.01, 4                   # the default period and sub-steps (beta1 h <= 1)
H = DT / N
BETA1, BETA2, BETA3, ALPHA1, ALPHA2, DELTA = 100.0, 450.0, 3000.0, 0.5, 0.25, 0.1


def test_the_second_order_observer_reads_a_ramp_as_its_disturbance():
    """y = 0.3 t with no command: dy/dt = z3 + b0 u, so z3 is the ramp's slope and z1 is y."""
    z1, z3, y0 = 0.0, 0.0, 0.0
    for k in range(1, 301):
        y = 0.3 * k * DT
        z1, z3 = eso2(SCALAR, z1, z3, y0, y, 0.0, N, H, BETA1, BETA2, ALPHA1, DELTA)
        y0 = y
    assert z3 == pytest.approx(0.3, abs=1e-3)
    assert z1 == pytest.approx(y, abs=1e-4)


def test_the_third_order_observer_reads_a_parabola_as_rate_and_disturbance():
    """y = t^2 / 2 with no command: z2 follows dy/dt = t, z3 the acceleration 1 (within the
    error a linearly interpolated measurement of a curved y leaves)."""
    z1 = z2 = z3 = y0 = 0.0
    for k in range(1, 401):
        t = k * DT
        y = 0.5 * t * t
        z1, z2, z3 = nleso(SCALAR, z1, z2, z3, y0, y, 0.0, N, H, BETA1, BETA2, BETA3, ALPHA1,
                           ALPHA2, DELTA)
        y0 = y
    assert z2 == pytest.approx(t, abs=1e-2)
    assert z3 == pytest.approx(1.0, abs=1e-2)


def test_a_robot_masked_out_of_a_sub_step_keeps_its_state_and_the_others_are_unmasked_runs():
    z = tuple(np.array([0.2, -0.1, 0.05]) * s for s in (1.0, 3.0, 7.0))
    y0, y, bu = np.array([0.0, 0.1, -0.2]), np.array([0.3, 0.0, -0.1]), np.array([1.0, -2.0, 0.5])
    args = (y0, y, bu, N, H, BETA1, BETA2, BETA3, ALPHA1, ALPHA2, DELTA)
    free = nleso(np, *z, *args)
    every = [np.ones(3, dtype=bool)] * N
    assert all(np.array_equal(a, b) for a, b in zip(nleso(np, *z, *args, every), free))
    held = [np.array([True, False, True])] * N            # robot 1 takes no sub-step
    masked = nleso(np, *z, *args, held)
    for a, b, before in zip(masked, free, z):
        assert a[1] == before[1]
        assert np.array_equal(a[[0, 2]], b[[0, 2]])
