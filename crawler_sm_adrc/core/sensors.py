"""What the controller measures of the simulated crawler (paper §5.1: LiDAR localisation, motor
shaft encoders).

- Pose (x, y, theta) comes from localisation at ``pose_rate`` (LiDAR: 10-20 Hz, RTK GNSS: 5-20 Hz)
  with Gaussian noise. A fix taken at t arrives ``pose_latency`` later. Between fixes the pose is
  held (``pose_hold``, as many localisers publish it) or carried forward from the last fix by the
  encoder twist (a localiser that fuses odometry).
- Velocities come from the two track encoders at ``encoder_rate``: each track's surface speed
  with Gaussian noise, then ``v = (v_l + v_r) / 2``, ``omega = (v_r - v_l) / b`` (eq. 3 inverted).
  The encoders see the track, not the ground: track skid shows up as a too-high speed, as on
  the robot.
- An odometry reading (one ``odom`` message) comes at ``odom_rate``: the newest fix that has
  arrived and the encoder speeds then; between two readings the last one is held.

Deterministic for a seed; one robot (floats) or a swarm (arrays shaped like the plant's state).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .kinematics import body_twist, unicycle_step
from .params import load_yaml, positive, spec, validate
from .terrain import preset_path


@dataclasses.dataclass(frozen=True)
class SensorParams:
    """Noise and rates of the measured odometry (the one home of these defaults)."""

    pose_noise: float = spec(0.02, unit="m", lo=0.0, doc="std of each of x, y per localisation fix")
    heading_noise: float = spec(0.01, unit="rad", lo=0.0, doc="std of theta per localisation fix")
    track_speed_noise: float = spec(0.01, unit="m/s", lo=0.0, doc="std of each track's encoder "
                                    "speed per sample")
    pose_rate: float = positive(20.0, unit="Hz", hi=10000.0, doc="localisation fixes per second")
    encoder_rate: float = positive(100.0, unit="Hz", hi=100000.0, doc="encoder samples per second")
    odom_rate: float = positive(100.0, unit="Hz", hi=100000.0, doc="odometry readings (odom "
                                "messages) per second, each with the newest fix and encoder speeds")
    pose_latency: float = spec(0.0, unit="s", lo=0.0, hi=1.0, doc="a fix taken at t arrives at "
                               "t + pose_latency (stamped late, as RTK GNSS or a LiDAR localiser)")
    pose_hold: bool = spec(True, doc="true: the reading's pose is the last fix, held until the next; "
                           "false: the last fix carried forward by the encoder twist (a localiser "
                           "fusing odometry)")
    seed: int = spec(0, lo=0, doc="noise seed (SensorModel's seed argument overrides it)")


def load_sensor_params(preset: str | Path) -> SensorParams:
    """A complete sensor preset: a name under ``config/sensors/`` (``'default'``) or a YAML path."""
    path = preset_path(preset, "sensors")
    return validate(SensorParams, load_yaml(path) or {}, where=str(path), require_all=True)


class Odometry(NamedTuple):
    """One measured odometry sample. Floats for one robot, arrays for a swarm."""

    t: float          # time of this reading (s)
    x: object         # localisation fix (m), held or carried forward (pose_hold)
    y: object
    theta: object     # rad, unwrapped like the plant's
    v: object         # from the encoders (m/s)
    omega: object     # from the encoders (rad/s)
    pose_time: float  # when the fix of this pose was taken (s)
    twist_time: float  # when the held velocities were taken (s)

    @property
    def stamp(self) -> float:
        """The stamp of this reading's odom message: when its newest part was sampled (s)."""
        return max(self.pose_time, self.twist_time)


_BLOCK = 1024   # normals drawn at a time (SensorModel._normals)


def track_gauge(plant):
    """The track gauge b of the plant's robots: its ``gauge`` where it has one (a compiled plant
    joining robots of several plants has one per robot), else its parameters' b."""
    gauge = getattr(plant, "gauge", None)
    return plant.params.b if gauge is None else gauge


class SensorModel:
    """``SensorModel(params, seed, shape)``: :meth:`measure` ``(t, plant)`` gives an :class:`Odometry`.

    ``seed`` (default: ``params.seed``) fixes the noise; ``shape`` is the plant's (None: one
    robot, floats).
    """

    def __init__(self, params: SensorParams | None = None, seed: int | None = None, shape=None):
        self.params = params if params is not None else SensorParams()
        if not isinstance(self.params, SensorParams):
            raise ValueError(f"SensorModel needs SensorParams, got {type(self.params).__name__}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise ValueError(f"sensor seed must be a non-negative integer, got {seed!r}")
        self.seed = int(self.params.seed if seed is None else seed)
        if shape is not None:
            shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)
        self.shape = shape  # None: one robot; else the plant's shape, checked at each reading
        self.reset()

    def reset(self):
        """Restart the noise stream from the seed and forget the held samples."""
        self._rng = np.random.default_rng(self.seed)
        self._normals_buf, self._normals_pos = np.empty(0), 0
        self._pose = self._twist = None
        self._pose_k = self._twist_k = self._odom_k = None
        self._pose_time = self._twist_time = math.nan
        self._in_flight: deque = deque()   # (time taken, pose) of fixes not yet arrived
        self._reading = None
        self._fix_arrived, self._carried_t = False, math.nan
        self._last_t = -math.inf

    def _normals(self, n: int) -> np.ndarray:
        """The next ``n`` standard normals of the seeded stream. Drawn in blocks: a Generator's
        draws are one sequence however they are split, so these are the numbers one draw per
        reading would give, without a generator call per reading."""
        buf, pos = self._normals_buf, self._normals_pos
        if pos + n > len(buf):
            rest = buf[pos:]
            buf = np.concatenate([rest, self._rng.standard_normal(max(_BLOCK, n - len(rest)))])
            self._normals_buf, pos = buf, 0
        self._normals_pos = pos + n
        return buf[pos:pos + n]

    def _noise(self, shape, std, count):
        if shape is None:
            return (std * self._normals(count)).tolist()
        return list(std * self._normals(count * math.prod(shape)).reshape((count,) + shape))

    def measure(self, t: float, plant) -> Odometry:
        """The odometry a controller would read at time ``t`` (s) from ``plant``'s true state.

        A localisation fix is taken when ``t`` enters a new period of ``pose_rate`` (the first
        call always takes one, and it arrives at once: the localiser ran before the start) and
        arrives ``pose_latency`` later. A new reading is made when ``t`` enters a new period of
        ``odom_rate``: with new encoder speeds if ``t`` entered a new period of ``encoder_rate``
        too, and the newest fix that has arrived; otherwise the last reading is held. ``t``
        must not decrease (call :meth:`reset` to start over).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"measure: time must be finite, got {t!r}")
        if t < self._last_t:
            raise ValueError(f"measure: time went backwards ({t} after {self._last_t}); "
                             f"call reset() to start over")
        self._last_t = t
        p = self.params
        shape = None if not isinstance(plant.x, np.ndarray) else plant.x.shape
        if shape != self.shape:
            raise ValueError(f"measure: this sensor model was made for shape {self.shape}, the "
                             f"plant's state has shape {shape}")
        k = math.floor(t * p.pose_rate + 1e-9)
        if k != self._pose_k:
            nx, ny, nt = self._noise(shape, 1.0, 3)
            fix = (plant.x + p.pose_noise * nx, plant.y + p.pose_noise * ny,
                   plant.theta + p.heading_noise * nt)
            if self._pose_k is None:    # the first fix: at once
                self._pose, self._pose_time, self._fix_arrived = fix, t, True
            else:
                self._in_flight.append((t, fix))
            self._pose_k = k
        k = math.floor(t * p.odom_rate + 1e-9)
        if k == self._odom_k:
            return self._reading
        self._odom_k = k
        k = math.floor(t * p.encoder_rate + 1e-9)
        if k != self._twist_k:
            nl, nr = self._noise(shape, p.track_speed_noise, 2)
            v_l, v_r = plant.v_left + nl, plant.v_right + nr
            self._twist = body_twist(v_l, v_r, track_gauge(plant))   # eq. 3 inverted
            self._twist_k, self._twist_time = k, t
        while self._in_flight and self._in_flight[0][0] + p.pose_latency <= t + 1e-9:
            self._pose_time, self._pose = self._in_flight.popleft()
            self._fix_arrived = True
        if not p.pose_hold:
            self._carry_forward(t)
        self._reading = Odometry(t, *self._pose, *self._twist, self._pose_time, self._twist_time)
        return self._reading

    def _carry_forward(self, t: float) -> None:
        """The pose of a localiser fusing odometry: the fix moved by the encoder twist from when
        it was taken (or from the last reading) to ``t`` (eq. 1, phi = 0)."""
        if self._fix_arrived:
            self._carried_t, self._fix_arrived = self._pose_time, False
        h = t - self._carried_t
        if h > 0.0:
            self._pose = unicycle_step(*self._pose, *self._twist, h)
        self._carried_t = t
