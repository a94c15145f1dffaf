"""Closed loop in simulation: guidance + SM-ADRC + plant + terrain + sensors, at a fixed step.

The loop mirrors the nodes' timing: the controller runs every control period ``dt`` (100 Hz),
guidance every ``guidance_every`` periods (50 Hz) on the pose of the localisation filter
(core/localisation.py: each new odometry reading goes in, as guidance_node hands it each odom
message), odometry arrives at the sensor model's rates, and the plant delays each command by its
control delay. A run is deterministic for its seeds. :func:`run` drives one robot with Python floats (the same code path
as the nodes); :func:`run_batch` drives N robots at once with arrays (the tuner's swarm); both
evaluate the same equations of the core, so a batch of N equals N single runs to rounding
(with R as set, as :func:`matching_localisation` sets it: R estimated from the fixes,
``noise_window`` > 0, is pooled over a batch).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np

from . import metrics
from .guidance import Guidance, GuidanceOutput, GuidanceParams
from .localisation import Localiser, LocalisationParams
from .params import ParameterError, positive, spec, validate
from .paths import Path, load_waypoints, u_path, v_path
from .plant import PlantParams
from .sensors import SensorModel, SensorParams, load_sensor_params
from .smadrc import ChannelGains, ControllerConfig, VelocityController
from .terrain import Terrain, TerrainParams, load_terrain_params
from ..standin import StandinParams, load_robot_params, make_robot


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """How a simulated trial is run (the paper's start: at rest, 20 cm left of the path)."""

    t_max: float = positive(120.0, unit="s", doc="give up after this long")
    guidance_every: int = spec(2, lo=1, doc="guidance runs every N control periods (50 Hz at dt 0.01)")
    initial_offset: float = spec(0.2, unit="m", doc="start this far left (>0) of the path's start")
    initial_heading: float = spec(0.0, unit="rad", doc="start heading relative to the path tangent")
    initial_speed: float = spec(0.0, unit="m/s", lo=0.0, doc="start speed (the paper starts at rest)")
    stop_speed: float = positive(0.02, unit="m/s", doc="a finished robot counts as stopped below this")
    settle_time: float = spec(3.0, unit="s", lo=0.0, doc="at most this long after the goal to stop")
    diverge_distance: float = positive(1.5, unit="m", doc="|lateral error| beyond this: the run "
                                       "has left the path and ends as diverged")
    command_latency: int = spec(0, lo=0, hi=10, doc="control periods between the controller's step and "
                                "the plant receiving its command, beyond the plant's own delay: 0 as "
                                "the paper's loop and the lock-step SIL run; 1 as the nodes run in real "
                                "time (odom of period k gives the command the plant takes in period k+1)")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """Everything but the gains and the seeds: path and the parameter sets of every part."""

    path: Path
    plant: PlantParams = PlantParams()        # or a stand-in robot's StandinParams (one-robot runs)
    terrain: TerrainParams = TerrainParams()
    sensors: SensorParams = SensorParams()
    localisation: LocalisationParams = LocalisationParams()
    guidance: GuidanceParams = GuidanceParams()
    controller: ControllerConfig = ControllerConfig()
    sim: SimConfig = SimConfig()


def make_path(spec_: str | Path) -> Path:
    """'u', 'v' (the default trial paths) or a CSV/YAML waypoint file."""
    if isinstance(spec_, Path):
        return spec_
    name = str(spec_)
    if name.lower() == "u":
        return u_path()
    if name.lower() == "v":
        return v_path()
    return Path(load_waypoints(name))


def matching_localisation(sensors: SensorParams) -> LocalisationParams:
    """The localisation filter told the truth about the sensors: their noise and latency as
    R and ``fix_latency`` (R known, so none estimated: ``noise_window`` 0, and a batch equals
    its single runs); 'direct' for a pose carried forward by the twist (``pose_hold`` false:
    that localiser already fuses odometry). The rest: LocalisationParams' defaults."""
    floor = 1e-4    # a noiseless preset: R must stay > 0 (the fix is then trusted almost fully)
    return validate(LocalisationParams, dict(
        mode="filter" if sensors.pose_hold else "direct",
        fix_noise=max(sensors.pose_noise, floor), fix_heading_noise=max(sensors.heading_noise, floor),
        noise_window=0.0, fix_latency=sensors.pose_latency), where="localisation matching the sensors")


def make_scenario(path: str | Path = "u", *, plant: str | PlantParams | StandinParams = "default",
                  terrain: str | TerrainParams = "grass", sensors: str | SensorParams = "default",
                  localisation: LocalisationParams | Mapping[str, Any] | None = None,
                  guidance: GuidanceParams | Mapping[str, Any] | None = None,
                  controller: ControllerConfig | Mapping[str, Any] | None = None,
                  sim: SimConfig | Mapping[str, Any] | None = None) -> Scenario:
    """A scenario from preset names (under config/) or parameter objects / override mappings.

    ``plant``: a core plant preset, or a stand-in robot (crawler_sm_adrc/standin: a YAML whose
    ``model`` is 'standin', or StandinParams), which :func:`run` drives and a batch refuses.
    ``localisation``: by default :func:`matching_localisation` of the sensors; a mapping
    overrides fields of that.
    """
    def _params(value, cls, where, base=None):
        if value is None:
            return base if base is not None else cls()
        if isinstance(value, cls):
            return value
        return validate(cls, value, where=where, base=base)

    sensors = sensors if isinstance(sensors, SensorParams) else load_sensor_params(sensors)
    return Scenario(
        path=make_path(path),
        plant=plant if isinstance(plant, (PlantParams, StandinParams)) else load_robot_params(plant),
        terrain=terrain if isinstance(terrain, TerrainParams) else load_terrain_params(terrain),
        sensors=sensors,
        localisation=_params(localisation, LocalisationParams, "localisation",
                             matching_localisation(sensors)),
        guidance=_params(guidance, GuidanceParams, "guidance"),
        controller=_params(controller, ControllerConfig, "controller"),
        sim=_params(sim, SimConfig, "sim"))


def start_pose(scenario: Scenario) -> tuple[float, float, float]:
    """The paper's start: ``initial_offset`` to the left of the path's first point."""
    p, c = scenario.path, scenario.sim
    alpha = float(p.alpha[0])
    x = float(p.x[0]) - math.sin(alpha) * c.initial_offset
    y = float(p.y[0]) + math.cos(alpha) * c.initial_offset
    return x, y, alpha + c.initial_heading


@dataclasses.dataclass
class SimResult:
    """Time series (one row per control period) and the paper's metrics of one run or a batch.

    For a batch every series has shape (steps, N); for one run, (steps,).
    ``lateral/longitudinal/heading`` are the errors of the TRUE pose (as a report computes them
    from ground truth); ``guidance_*`` are what guidance saw from the measured pose.
    ``goal_time``: when the robot's own goal latch fired (guidance on the measured pose, as
    guidance_node reports "goal reached"), s; None if never (a batch: an array, inf where never).
    """

    t: np.ndarray
    series: dict[str, np.ndarray]
    done: Any
    diverged: Any
    metrics: Any = None
    goal_time: Any = None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.t if key == "t" else self.series[key]


_SERIES = ("x", "y", "theta", "v", "omega", "x_meas", "y_meas", "theta_meas", "v_meas", "omega_meas",
           "v_d", "omega_d", "u_left", "u_right", "v_left", "v_right", "z3_v", "z3_w",
           "guidance_lateral", "guidance_longitudinal", "guidance_heading", "progress")
_TRUTH = ("lateral", "longitudinal", "heading")   # errors of the true pose


class _CommonNoiseSensors(SensorModel):
    """A batch's sensors: every robot sees the noise draws of a single run with the same seed.

    Common random numbers: particles are compared on the same noise, not on their luck, and a
    batch of N reproduces N single runs. The draws stay floats: numpy broadcasts them over the
    robots (the same sums as with arrays full of the draw, without making those arrays).
    """

    def _noise(self, shape, std, count):
        return super()._noise(None, std, count)


def _gains_for(value, shape):
    if value is None:
        return None
    if isinstance(value, ChannelGains) or shape is None:
        return value
    return {k: np.asarray(v, dtype=float) for k, v in dict(value).items()}


def _series_keys(record):
    """The series to record: all (None) or the requested names (checked)."""
    if record is None:
        return _SERIES + _TRUTH
    keys = tuple(record)
    unknown = [k for k in keys if k not in _SERIES + _TRUTH]
    if unknown:
        raise ValueError(f"record: unknown series {unknown}; known: {list(_SERIES + _TRUTH)}")
    return keys


def _stack(a, b, out):
    """``out[:N] = a``, ``out[N:] = b`` (``a``/``b`` arrays (N,) or floats); returns ``out``."""
    n = out.shape[0] // 2
    out[:n] = a
    out[n:] = b
    return out


@dataclasses.dataclass
class _Parts:
    """The loop's parts for one run or a batch, reset to the scenario's start."""

    plant: Any
    sensors: Any
    localiser: Any
    guidance: Any
    controller: Any
    truth: Any            # one robot: the second guidance of the true pose; a batch: None
    compiled: bool        # a batch on the compiled engine (its parts take an ``active`` mask)


def _parts(sc: Scenario, linear, angular, terrain_seed: int, sensor_seed: int, shape, engine,
           plants) -> _Parts:
    """Terrain, plant, sensors, localisation, guidance and controller of ``engine`` (see
    :func:`_loop`), at the start pose."""
    cfg, dt = sc.sim, sc.controller.dt
    terrain = Terrain(sc.terrain, seed=terrain_seed)
    plant = make_robot(sc.plant, terrain, dt, shape=shape, input_mode=sc.controller.output_mode)
    controller_type = VelocityController
    if engine == "compiled" and shape is not None:
        from . import compiled            # numba: the `fast` extra
        controller_type = compiled.CompiledController
        if plants is not None:          # blocks of robots on their own plants, one call per period
            blocks = []
            for params in plants:
                blocks.append(compiled.CompiledPlant(params, terrain, dt, shape=(shape[0] // len(plants),),
                                                     input_mode=sc.controller.output_mode))
                blocks[-1].reset(*start_pose(sc), v=cfg.initial_speed)
            plant = compiled.CompiledPlant.stack(blocks)
        elif compiled.plant_supported(plant) is None:     # else the numpy plant, as the same equations
            plant = compiled.CompiledPlant(sc.plant, terrain, dt, shape=shape,
                                           input_mode=sc.controller.output_mode)
    elif engine not in ("numpy", "compiled"):
        raise ValueError(f"engine must be 'numpy' or 'compiled', got {engine!r}")
    if plants is not None and (engine != "compiled" or shape[0] % len(plants)):
        raise ValueError("plants: the compiled engine only, the same number of robots on each")
    x0, y0, th0 = start_pose(sc)
    if plants is None:
        plant.reset(x0, y0, th0, v=cfg.initial_speed)
    is_compiled = controller_type is not VelocityController
    sensors = (SensorModel if shape is None else _CommonNoiseSensors)(sc.sensors, seed=sensor_seed, shape=shape)
    localiser = (Localiser(sc.localisation, motion=compiled.unicycle_many) if is_compiled
                 else Localiser(sc.localisation))
    guidance = (compiled.CompiledGuidance if is_compiled else Guidance)(sc.path, sc.guidance)
    controller = controller_type(_gains_for(linear, shape), _gains_for(angular, shape),
                                 sc.controller, shape=shape)
    # Truth projection: a second guidance, used only for its errors of the true pose. In a batch
    # both are ONE guidance over 2N robots (rows :N measured pose, N: true pose): a step's cost
    # is numpy's per-call overhead, so one call over 2N robots costs about half of two over N.
    truth = None
    if shape is None:
        truth = Guidance(sc.path, sc.guidance)
    else:
        guidance.reset(np.zeros(2 * shape[0]))
    return _Parts(plant, sensors, localiser, guidance, controller, truth, is_compiled)


class _Now:
    """The loop's latest values the recorder reads: odometry ``m``, guidance ``g`` of the
    measured pose, ``tr`` of the true pose, the commands ``u_l``, ``u_r``."""

    m = g = tr = u_l = u_r = None


def _sources(parts: _Parts, now: _Now) -> dict:
    """Series name -> its value now (read after the controller, before the plant step)."""
    plant, controller = parts.plant, parts.controller
    return {
        "x": lambda: plant.x, "y": lambda: plant.y, "theta": lambda: plant.theta,
        "v": lambda: plant.v, "omega": lambda: plant.omega, "x_meas": lambda: now.m.x,
        "y_meas": lambda: now.m.y, "theta_meas": lambda: now.m.theta, "v_meas": lambda: now.m.v,
        "omega_meas": lambda: now.m.omega, "v_d": lambda: now.g.v_d, "omega_d": lambda: now.g.omega_d,
        "u_left": lambda: now.u_l, "u_right": lambda: now.u_r, "v_left": lambda: plant.v_left,
        "v_right": lambda: plant.v_right, "z3_v": lambda: controller.linear.disturbance,
        "z3_w": lambda: controller.angular.disturbance, "guidance_lateral": lambda: now.g.lateral,
        "guidance_longitudinal": lambda: now.g.longitudinal, "guidance_heading": lambda: now.g.heading,
        "progress": lambda: now.g.progress, "lateral": lambda: now.tr.lateral,
        "longitudinal": lambda: now.tr.longitudinal, "heading": lambda: now.tr.heading}


def _guide(parts: _Parts, now: _Now, t: float, dt_g: float, both) -> None:
    """Guidance on the localiser's pose (``now.g``) and on the true pose (``now.tr``); ``both``:
    a batch's 5 arrays (2N,) x, y, theta, v, phi of the measured then the true robots."""
    plant, m = parts.plant, now.m
    est_x, est_y, est_theta = parts.localiser.pose(t)
    parts.guidance.position_noise = parts.localiser.position_std
    if parts.truth is not None:
        now.g = parts.guidance.step(est_x, est_y, est_theta, m.v, dt_g)
        now.tr = parts.truth.step(plant.x, plant.y, plant.theta, plant.v, dt_g, plant.phi)
        return
    x, y, theta, v, phi = (_stack(a, b, o) for a, b, o in zip(
        (est_x, est_y, est_theta, m.v, 0.0), (plant.x, plant.y, plant.theta, plant.v, plant.phi), both))
    gt = parts.guidance.step(x, y, theta, v, dt_g, phi)
    n = both[0].shape[0] // 2
    now.g = GuidanceOutput(*(f[:n] for f in gt))
    now.tr = GuidanceOutput(*(f[n:] for f in gt))


# Finished is the robot's own goal latch (guidance on the measured pose, ``g``, as sim_node's
# end_at_goal takes it): the true pose may stop a localisation error short of the truth's latch.
# Left the path is the truth's lateral error (``tr``).


class _SingleEnd:
    """One robot's end of run: it left the path, or it finished and stopped (or settled)."""

    def __init__(self, cfg: SimConfig):
        self.cfg, self.done_at, self.diverged, self.stopped = cfg, None, False, False

    def ended(self, t, guided, g, tr, plant, active) -> bool:
        cfg = self.cfg
        if not math.isfinite(tr.lateral) or abs(tr.lateral) > cfg.diverge_distance:
            self.diverged = True
            return True
        if g.done and self.done_at is None:
            self.done_at = t
        if self.done_at is not None and (abs(plant.v) < cfg.stop_speed or t - self.done_at >= cfg.settle_time):
            self.stopped = True
            return True
        return False

    def done(self):
        return bool(self.stopped and not self.diverged)


class _BatchEnd:
    """A batch's end of run: every robot finished and stopped (or settled), left the path, or
    was stopped by the tuner."""

    def __init__(self, cfg: SimConfig, shape):
        self.cfg, self.any_done = cfg, False
        self.done_at, self.diverged = np.full(shape, np.inf), np.zeros(shape, dtype=bool)

    def ended(self, t, guided, g, tr, plant, active) -> bool:
        cfg = self.cfg
        if guided:       # the truth errors change only when guidance has run
            # not |lat| <= d: true for a NaN or infinite error as well as for |lat| > d
            self.diverged |= ~(np.abs(tr.lateral) <= cfg.diverge_distance)
            self.any_done = self.any_done or bool(g.done.any())
        if self.any_done:     # before any robot is done, done_at stays inf and none is finished
            self.done_at = np.where(g.done & ~np.isfinite(self.done_at), t, self.done_at)
            finished = np.isfinite(self.done_at) & ((np.abs(plant.v) < cfg.stop_speed)
                                                    | (t - self.done_at >= cfg.settle_time))
            return bool(np.all(finished | self.diverged | (False if active is None else ~active)))
        return bool(guided and self.diverged.all())

    def done(self):
        return np.isfinite(self.done_at) & ~self.diverged


def _settle(parts: _Parts, active, ended) -> bool:
    """Clear the robots the tuner's ``stop`` hook ``ended`` from ``active`` (the compiled parts
    then skip them); True once none is left."""
    if ended is None or not ended.any():
        return False
    active &= ~ended
    if parts.compiled:
        parts.controller.active = parts.plant.active = active
        parts.guidance.active = np.concatenate((active, active))
    return not active.any()


def _loop(scenario: Scenario, linear, angular, terrain_seed: int, sensor_seed: int, shape,
          record=None, engine="numpy", stop=None, plants=None):
    """The closed loop, once for floats (shape None) and arrays (shape (N,)); ``engine``: how a
    batch runs its guidance, controller, plant and the localisation filter's prediction, 'numpy'
    or 'compiled' (:mod:`.compiled`); ``stop``, ``plants``: see :func:`run_batch`."""
    sc, cfg = scenario, scenario.sim
    dt = sc.controller.dt
    keys = _series_keys(record)
    parts = _parts(sc, linear, angular, terrain_seed, sensor_seed, shape, engine, plants)
    plant, sensors, localiser = parts.plant, parts.sensors, parts.localiser
    n_steps = int(round(cfg.t_max / dt))
    rows = {k: [] for k in keys}
    both = None if shape is None else [np.empty(2 * shape[0]) for _ in range(5)]
    now = _Now()
    sources = _sources(parts, now)
    end = _SingleEnd(cfg) if shape is None else _BatchEnd(cfg, shape)
    active = None if stop is None else np.ones(shape, dtype=bool)
    # the commands in flight (command_latency): at rest, the plant takes zero until the first arrives
    zero = 0.0 if shape is None else np.zeros(shape)
    in_flight = [(zero, zero)] * cfg.command_latency
    steps_done = 0
    for k in range(n_steps):
        t = k * dt
        reading = sensors.measure(t, plant)
        if reading is not now.m:      # a new odom message
            now.m = m = reading
            localiser.odometry(m.stamp, m.x, m.y, m.theta, m.v, m.omega)
        guided = k % cfg.guidance_every == 0
        if guided:
            _guide(parts, now, t, 0.0 if k == 0 else dt * cfg.guidance_every, both)
        now.u_l, now.u_r = parts.controller.step(now.m.v, now.m.omega, now.g.v_d, now.g.omega_d)
        for key, row in rows.items():
            row.append(sources[key]())      # only the requested series are looked up
        steps_done = k + 1
        if in_flight:
            in_flight.append((np.copy(now.u_l), np.copy(now.u_r)) if shape else (now.u_l, now.u_r))
            plant.step(*in_flight.pop(0))
        else:
            plant.step(now.u_l, now.u_r)
        if stop is not None and _settle(parts, active, stop(rows, steps_done)):
            break
        if end.ended(t, guided, now.g, now.tr, plant, active):
            break
    t_arr = np.arange(steps_done) * dt
    series = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    return SimResult(t=t_arr, series=series, done=end.done(), diverged=end.diverged,
                     goal_time=end.done_at)


def run(scenario: Scenario, linear: ChannelGains | None = None, angular: ChannelGains | None = None,
        *, terrain_seed: int = 0, sensor_seed: int = 0) -> SimResult:
    """One robot, Python floats: the time series and the paper's metrics (true pose)."""
    res = _loop(scenario, linear, angular, terrain_seed, sensor_seed, None)
    s = res.series
    res.metrics = metrics.tracking_metrics(res.t, s["lateral"], s["longitudinal"], s["heading"])
    return res


def run_batch(scenario: Scenario, linear: Mapping[str, np.ndarray] | ChannelGains | None,
              angular: Mapping[str, np.ndarray] | ChannelGains | None, n: int, *,
              terrain_seed: int = 0, sensor_seed: int = 0,
              record: Sequence[str] | None = None,
              engine: str = "numpy", stop=None, plants=None) -> SimResult:
    """N robots at once (arrays (N,)): each with its own gains, all on the same ground.

    Gains: a ChannelGains (all robots alike) or a mapping field -> array (N,). Series have
    shape (steps, N); a robot's samples after it finished or diverged are still recorded (it
    holds still, or is ignored by the caller through ``done``/``diverged``). ``record``: the
    names of the series to keep (default all; the tuner needs five), unknown names raise.
    ``engine``: 'numpy', or 'compiled': guidance, the controller and (motor model, voltage mode,
    on a terrain) the plant as the same functions compiled by numba (:mod:`.compiled`, the ``fast``
    extra), equal to the numpy batch to rounding (docs/compiled.md). ``stop(rows, steps)``:
    called after every step with the series recorded so far (name -> list of (N,) rows) and
    their count; returns None or a mask (N,) of robots whose result is settled: the compiled
    engine stops simulating them (their later samples are zeros), and the run ends once every
    robot is stopped (the early stopping of the tuner, :mod:`crawler_sm_adrc.tuning.early`).
    ``plants``: PlantParams of equal blocks of the N robots (the compiled engine; the scenario's
    plant is then unused): each block runs its own plant, in one batch, with the arithmetic of a
    batch of that plant alone (the tuner's robust set, :mod:`crawler_sm_adrc.tuning.robust`).
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"run_batch: n must be a positive integer, got {n!r}")
    return _loop(scenario, linear, angular, terrain_seed, sensor_seed, (int(n),), record, engine, stop,
                 plants)
