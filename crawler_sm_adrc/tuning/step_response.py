"""Velocity step responses of the SM-ADRC controller on a plant: overshoot, settling, ringing.

A gain set that tracks a path well can still ring on a slower robot; a step in v or omega shows
it before any path does. :func:`simulate_steps` runs the core's closed loop (the velocity
controller on the encoders' odometry, noise-free: ``v = (v_l + v_r) / 2``,
``omega = (v_r - v_l) / b`` as the sensor model reads them at the control rate, and the plant on
seeded terrain) from rest, with one channel's reference stepped at t = 0 and the other held at 0 (the
excitation sequence's steps: ``config/excite.yaml``). :func:`step_metrics` reads, relative to
the step asked (``target``)::

    overshoot  = max(y - target) / target                       (0 if never above it)
    ringing    = max(y - target) / target after the response first falls back below the
                 target following its first overshoot: the second peak (0 if none)
    settling   = time after which |y - target| <= band * |target| for good (inf if never)
    steady     = mean(y) / target - 1 over the last fifth of the run

A second-order response with damping zeta has overshoot exp(-pi zeta / sqrt(1 - zeta^2)) and
ringing exp(-3 pi zeta / sqrt(1 - zeta^2)); a first-order one has neither (tested).
Every robot of a batch is one gain set (``shape`` N, as :func:`simulate.run_batch`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

from ..core.plant import CrawlerPlant, PlantParams
from ..core.smadrc import ChannelGains, ControllerConfig, VelocityController
from ..core.terrain import Terrain, TerrainParams

#: The steps of the excitation sequence (config/excite.yaml v_amp, w_amp).
V_STEP, OMEGA_STEP = 0.4, 0.6
#: Seconds simulated after the step: the v channel of a tuned set settles in 3-4 s.
STEP_TIME = 5.0
#: Settling band, a share of the step.
BAND = 0.05
CHANNEL_STEPS = {"linear": V_STEP, "angular": OMEGA_STEP}


@dataclasses.dataclass(frozen=True)
class StepMetrics:
    """Metrics of a step response (floats for one response, arrays (N,) for a batch)."""

    overshoot: float | np.ndarray       # share of the step
    ringing: float | np.ndarray         # second peak above the target, share of the step
    settling_time: float | np.ndarray   # s from the step; inf: never settled in the run
    steady_error: float | np.ndarray    # share of the step, mean of the run's last fifth
    peak: float | np.ndarray            # largest value reached, in the response's unit


def step_metrics(t, y, target: float, band: float = BAND) -> StepMetrics:
    """Metrics of ``y`` (steps,) or (steps, N) at times ``t`` (from the step, s), starting at 0."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (isinstance(target, (int, float)) and math.isfinite(target) and target != 0):
        raise ValueError(f"step target must be a finite non-zero number, got {target!r}")
    if not 0 < band < 1:
        raise ValueError(f"settling band must be in (0, 1), got {band!r}")
    if t.ndim != 1 or len(t) < 2 or y.shape[0] != len(t):
        raise ValueError(f"t must be (steps >= 2,) and y (steps, ...) of the same steps, got "
                         f"{t.shape} and {y.shape}")
    single = y.ndim == 1
    e = (y.reshape(len(t), -1) - target) / target        # signed: > 0 beyond the target
    e = np.where(np.isfinite(e), e, np.inf)               # a run that blew up rings without end
    overshoot = np.maximum(e.max(axis=0), 0.0)
    above = e > 0
    # the first fall back below the target after having been above it
    first_above = np.where(above.any(axis=0), above.argmax(axis=0), len(t))
    below_after = (~above) & (np.arange(len(t))[:, None] > first_above)
    fall = np.where(below_after.any(axis=0), below_after.argmax(axis=0), len(t))
    later = np.arange(len(t))[:, None] >= fall
    ringing = np.maximum(np.where(later, e, -np.inf).max(axis=0), 0.0)
    outside = np.abs(e) > band
    last_out = np.where(outside.any(axis=0), len(t) - 1 - outside[::-1].argmax(axis=0), -1)
    settling = np.where(last_out < 0, t[0], np.where(last_out >= len(t) - 1, np.inf,
                                                     t[np.minimum(last_out + 1, len(t) - 1)]))
    tail = e[-max(1, len(t) // 5):]
    steady = tail.mean(axis=0)
    peak = np.where(target > 0, y.reshape(len(t), -1).max(axis=0), y.reshape(len(t), -1).min(axis=0))
    out = dict(overshoot=overshoot, ringing=ringing, settling_time=settling, steady_error=steady, peak=peak)
    if single:
        out = {k: float(v[0]) for k, v in out.items()}
    return StepMetrics(**out)


def _gains(value, shape):
    if value is None or isinstance(value, ChannelGains) or shape is None:
        return value
    return {k: np.asarray(v, dtype=float) for k, v in dict(value).items()}


def simulate_steps(plant: PlantParams, linear, angular, channel: str, amplitude: float | None = None, *,
                   terrain: TerrainParams | None = None, seed: int = 1, duration: float = STEP_TIME,
                   controller: ControllerConfig | None = None, shape=None, engine: str = "numpy"):
    """``(t, y)``: the measured v ('linear') or omega ('angular') after a step of ``amplitude``
    (default: the excitation's 0.4 m/s or 0.6 rad/s) in that channel's reference, from rest.

    ``plant``: PlantParams, or a stand-in robot's StandinParams (one robot: ``shape`` None).
    ``linear``/``angular``: ChannelGains (one robot), or {field: (N,)} with ``shape`` N.
    ``terrain``: ground under the robot (None: flat), drawn from ``seed``. ``engine``
    'compiled': a batch's controller and plant (on a terrain) compiled by numba (the same
    equations, to rounding: :mod:`~crawler_sm_adrc.core.compiled`).
    """
    if channel not in CHANNEL_STEPS:
        raise ValueError(f"step channel must be one of {sorted(CHANNEL_STEPS)}, got {channel!r}")
    amplitude = CHANNEL_STEPS[channel] if amplitude is None else float(amplitude)
    config = controller if controller is not None else ControllerConfig()
    dt = config.dt
    ground = None if terrain is None else Terrain(terrain, seed=seed)
    plant_type, controller_type = CrawlerPlant, VelocityController
    if engine == "compiled" and shape is not None:
        from ..core import compiled

        controller_type = compiled.CompiledController
        if ground is not None and not ground.is_flat and isinstance(plant, PlantParams):   # else numpy's
            plant_type = compiled.CompiledPlant
    elif engine not in ("numpy", "compiled"):
        raise ValueError(f"engine must be 'numpy' or 'compiled', got {engine!r}")
    if plant_type is CrawlerPlant:      # a stand-in robot (crawler_sm_adrc.standin) too, one at a time
        from ..standin import make_robot

        robot = make_robot(plant, ground, dt, shape=shape, input_mode=config.output_mode)
    else:
        robot = plant_type(plant, ground, dt, shape=shape, input_mode=config.output_mode)
    robot.reset(0.0, 0.0, 0.0)
    ctl = controller_type(_gains(linear, shape), _gains(angular, shape), config, shape=shape)
    v_d, w_d = (amplitude, 0.0) if channel == "linear" else (0.0, amplitude)
    n = int(round(duration / dt))
    half_gauge = 0.5 * plant.b
    y = []
    for k in range(n + 1):
        v = 0.5 * (robot.v_left + robot.v_right)
        omega = (robot.v_right - robot.v_left) / (2.0 * half_gauge)
        y.append(v if channel == "linear" else omega)
        if k == n:
            break
        with np.errstate(all="ignore"):
            u_l, u_r = ctl.step(v, omega, v_d, w_d)
            robot.step(u_l, u_r)
    return np.arange(n + 1) * dt, np.asarray(y, dtype=float)


def step_check(plant: PlantParams, linear, angular, *, terrain: TerrainParams | None = None, seed: int = 1,
               duration: float = STEP_TIME, shape=None, engine: str = "numpy") -> Mapping[str, StepMetrics]:
    """{'linear': metrics of the v step, 'angular': of the omega step} of one plant."""
    out = {}
    for channel, amplitude in CHANNEL_STEPS.items():
        t, y = simulate_steps(plant, linear, angular, channel, amplitude, terrain=terrain, seed=seed,
                              duration=duration, shape=shape, engine=engine)
        out[channel] = step_metrics(t, y, amplitude)
    return out
