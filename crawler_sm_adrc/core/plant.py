"""The crawler as the controller sees it: two DC-motor tracks, a rigid body, slip (paper §2).

Per track (left, right), voltage mode:

- the command waits ``delay_steps`` control periods (a ring buffer), is clamped to the bus voltage
  ``u_max`` and passes the driver's first-order lag ``tau``;
- motor current ``i = (u - kb ω_m) / Ra`` (eq. 9; coil inductance neglected as in the paper),
  ``ω_m = n v_t / r`` from the track surface speed ``v_t``, clamped to the driver's ``±i_max``;
- traction force ``F = s n η ka i / r`` (eq. 7, the wheel inertia moved to the body, below),
  ``s`` the track's ``drive_left`` / ``drive_right`` (1: nominal; real tracks are never equal).

Speed mode: the driver closes its own PI loop on track surface speed (m/s) and sets the current,
within ``±i_max`` and what the bus voltage can push. Body (eq. 5-6), ``d = b/2``:

    m_e v̇ = F_L + F_R - F_f - F_c,      F_f = f m g sgn(v)
    J_e ω̇ = (F_R - F_L) d - M_μ - M_c,  M_μ = μ m g L / 4 sgn(ω)

with ``m_e = m + 2 Je / r²``, ``J_e = J + 2 Je d² / r²`` (eq. 8; Je = 0 by default: docs/plant.md).
Track ground speeds ``v ∓ ω d`` (eq. 3); the track surface runs faster by the terrain's skid k:
``v_t = (1 + k + skid) (v ∓ ω d)``, ``skid`` the robot's own. Kinematics with slip angle ϕ (eq. 1).

``model: first_order`` replaces tracks and motors by eq. 11, ``v̇ = a1 v + b1 u_v - (F_f + F_c)/m``,
``ω̇ = a2 ω + b2 u_ω - (M_μ + M_c)/J``, with ``u_v = (u_r + u_l)/2``, ``u_ω = (u_r - u_l)/2``
(eq. 10): to run the paper's printed coefficients.

Integration, per sub-step ``h``: the driver lag exactly; (v, ω) by an exponential-Euler step on
the motor's back-EMF damping (poles near -32 and -41 s⁻¹: stiff at 10 ms) and a backward-Euler
step on the Coulomb resistances (set-valued sign: the speed is shrunk toward zero by at most the
resistance impulse, never pushed through it). So a robot below breakaway stays exactly still,
a stop never chatters, and steady states are exact; the pose by the midpoint rule.

One set of equations for one robot (floats; ``shape=None``) and a swarm (arrays of ``shape``).
In the batched path the two tracks are stacked into (2, N) arrays so each track equation is one
numpy operation for both.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from pathlib import Path

import numpy as np

from . import xp as _xp
from .kinematics import channel_commands, track_commands
from .params import load_yaml, positive, spec, validate
from .terrain import Body, Terrain, preset_path

_RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """The crawler's parameters; the defaults are one consistent reading of Tables 1-2."""

    model: str = spec("motor", choices=("motor", "first_order"),
                      doc="'motor': DC motors + tracks (eq. 5-10); 'first_order': eq. 11, a1..b2")
    m: float = positive(105.0, unit="kg", doc="mass (Table 1)")
    J: float = positive(5.13, unit="kg*m^2", doc="yaw moment of inertia (paper §5.1)")
    Je: float = spec(0.0, unit="kg*m^2", lo=0.0, doc="rotating inertia per track at the drive "
                     "wheel, reflected rotor included (eq. 7-8); the paper prints 1.05, neglected "
                     "by default (docs/plant.md)")
    b: float = positive(0.5, unit="m", doc="track gauge (Table 1); d = b/2")
    r: float = positive(0.09, unit="m", doc="drive wheel radius (Table 1: diameter 0.18 m)")
    L: float = positive(0.7, unit="m", doc="track-ground contact length (Table 1)")
    n: float = positive(30.0, doc="gear ratio (Table 1)")
    eta: float = spec(0.89, lo=0.0, lo_open=True, hi=1.0, doc="drive efficiency (Table 1)")
    ka: float = positive(0.12, unit="N*m/A", doc="motor torque constant (Table 2)")
    kb: float = positive(round(0.003 / _RPM, 7), unit="V*s/rad",
                         doc="motor voltage constant at the shaft (Table 2: 0.003 V/rpm)")
    Ra: float = positive(0.2, unit="ohm", doc="motor coil resistance (Table 2)")
    Be: float = spec(0.0, unit="N*m*s/rad", lo=0.0, doc="viscous damping at the drive wheel "
                     "(eq. 7; not given)")
    i_max: float = positive(39.0, unit="A", doc="driver current limit (Table 2 rated current)")
    u_max: float = positive(48.0, unit="V", doc="bus voltage (Table 2): bound on the driver output")
    drive_left: float = spec(1.0, lo=0.0, lo_open=True, hi=2.0, doc="motor model: the left track's "
                             "drive relative to the nominal (a worn gearbox, a weak motor): scales its "
                             "traction force at a given current, so its force per volt, back-EMF "
                             "damping and force limit")
    drive_right: float = spec(1.0, lo=0.0, lo_open=True, hi=2.0, doc="motor model: the right "
                              "track's drive relative to the nominal (as drive_left)")
    skid: float = spec(0.0, lo=0.0, hi=1.0, doc="motor model: this robot's own track skid, added to "
                       "the terrain's: track surface speed = (1 + k_terrain + skid) x ground speed")
    tau: float = spec(0.02, unit="s", lo=0.0, doc="driver lag, first order on the command (0: none)")
    delay_steps: int = spec(1, lo=0, hi=1000, doc="control periods from a command to its effect")
    f: float = spec(0.05, lo=0.0, hi=1.0, doc="rolling resistance coefficient, F_f = f m g (eq. 6; "
                    "not given: grass)")
    mu: float = spec(0.67, lo=0.0, hi=2.0, doc="steering resistance coefficient, M_mu = mu m g L / 4 "
                     "(eq. 6; paper: 0.67 on its grass)")
    g: float = positive(9.81, unit="m/s^2", doc="gravity")
    v_eps: float = positive(0.01, unit="m/s", doc="speed scale of the smooth sign of v in the "
                            "terrain's torques and slip angle")
    speed_tau: float = positive(0.05, unit="s", doc="speed mode: time constant of the driver's "
                                "speed loop (its proportional part, on mass m/2 per track)")
    speed_ti: float = positive(0.5, unit="s", doc="speed mode: integral time of the driver's loop")
    substeps: int = spec(1, lo=1, hi=1000, doc="integration sub-steps per control period")
    a1: float = spec(-32.4, unit="1/s", hi=0.0, doc="first_order only: v damping (eq. 11)")
    a2: float = spec(-41.4, unit="1/s", hi=0.0, doc="first_order only: omega damping (eq. 11)")
    b1: float = positive(3.39, unit="m/s^2/V", doc="first_order only: v gain per volt of u_v")
    b2: float = positive(17.3, unit="rad/s^2/V", doc="first_order only: omega gain per volt of u_w")


def derived(p: PlantParams) -> dict[str, float]:
    """The motor model's constants and its equivalent eq. 11 coefficients (docs/plant.md)."""
    d = 0.5 * p.b
    K_F = p.n * p.eta * p.ka / p.r                       # N per A, one track
    K_e = p.n * p.kb / p.r                               # V per m/s of track speed: back-EMF
    force_per_volt = K_F / p.Ra                          # N/V, one track
    damping = K_F * K_e / p.Ra + p.Be / p.r ** 2         # N per m/s, one track
    m_e = p.m + 2.0 * p.Je / p.r ** 2                    # eq. 8
    J_e = p.J + 2.0 * p.Je * d * d / p.r ** 2
    return dict(K_F=K_F, K_e=K_e, force_per_volt=force_per_volt, damping=damping, m_e=m_e, J_e=J_e,
                a1=-2.0 * damping / m_e, b1=2.0 * force_per_volt / m_e,
                a2=-2.0 * damping * d * d / J_e, b2=2.0 * force_per_volt * d / J_e,
                F_f=p.f * p.m * p.g, M_mu=p.mu * p.m * p.g * p.L / 4.0,
                v_no_load=p.u_max / K_e, F_max=K_F * p.i_max)


def load_plant_params(preset: str | Path) -> PlantParams:
    """A complete plant preset: a name under ``config/plant/`` (``'default'``) or a YAML path.

    Every field must be present (``require_all``): a preset that forgets or misspells one is
    refused with a ParameterError naming it.
    """
    path = preset_path(preset, "plant")
    return validate(PlantParams, load_yaml(path) or {}, where=str(path), require_all=True)


_EPS, _ZERO = np.array(1e-12), np.array(0.0)   # 0-d: see xp.step_constants


def _phi1(xp, z):
    """(1 - exp(-z)) / z, 1 at z = 0: the exponential-Euler factor of a decay z = h lambda."""
    if xp is np:
        return (_EPS - np.expm1(-z)) / (z + _EPS)
    return -math.expm1(-z) / z if z > 1e-12 else 1.0


def _soft_threshold(xp, free, impulse):
    """Backward Euler of a Coulomb term: move ``free`` toward 0 by ``impulse``, never past it."""
    if xp is np:
        return np.copysign(np.maximum(np.abs(free) - impulse, _ZERO), free)
    return math.copysign(max(abs(free) - impulse, 0.0), free)


# ------------------------------------------------------------- one sub-step, as plain functions
# Written once against ``xp`` for one track (floats) or both stacked ((2, N) arrays), one robot
# or a swarm: CrawlerPlant calls them, and the compiled swarm (core/compiled.py) calls the same
# functions on one robot's floats.

def driver_lag(cmd, lag, kappa, one_m_alpha):
    """The driver's first-order lag over one sub-step, exact for a held command: (the mean output
    over the sub-step, the lag state at its end)."""
    err = cmd - lag
    return cmd - kappa * err, cmd - one_m_alpha * err


def track_voltage(xp, u, vg, factor, Gu, De, Fmax, neg_Fmax, visc):
    """Voltage mode (eq. 7, 9) at ground speed ``vg`` and skid ``factor`` (None: none): (force N,
    slope -dF/d(ground speed), K_F i)."""
    vt = vg if factor is None else vg * factor            # track surface speed
    raw = Gu * u - De * vt                                # K_F (u - K_e v_t) / Ra, eq. 9
    Fi = xp.minimum(xp.maximum(raw, neg_Fmax), Fmax)      # driver current limit
    D = De * (xp.abs(raw) < Fmax)                         # limited: no back-EMF slope
    F = Fi
    if visc:
        F, D = Fi - visc * vt, D + visc
    if factor is not None:
        D = D * factor
    return F, D, Fi


def body_rates(xp, F_L, F_R, D_sum, F_c, M_c, hm, hJ, hJd, hJdd, d):
    """eq. 5 over one sub-step (times h / m_e, h / J_e), and the exponential-Euler factors of the
    two tracks' back-EMF damping: (dv, dw, q_v, q_w)."""
    if F_c is None:
        dv = (F_L + F_R) * hm
        dw = (F_R - F_L) * hJd
    else:
        dv = (F_L + F_R - F_c) * hm
        dw = ((F_R - F_L) * d - M_c) * hJ
    # Exponential Euler on the back-EMF damping of both tracks: exact for a linear system under
    # a held input, stable at any step.
    return dv, dw, _phi1(xp, hm * D_sum), _phi1(xp, hJdd * D_sum)


def body_step(xp, x, y, theta, v, omega, dv, dw, q_v, q_w, imp_v, imp_w, phi, half_h):
    """The body over one sub-step: eq. 6's Coulomb resistances by backward Euler (no chattering;
    exact sticking), then eq. 1 by the midpoint rule. Returns (x, y, theta, v, omega)."""
    v_new = _soft_threshold(xp, v + dv * q_v, imp_v * q_v)
    w_new = _soft_threshold(xp, omega + dw * q_w, imp_w * q_w)
    theta_new = theta + half_h * (omega + w_new)
    course = 0.5 * (theta + theta_new)
    if phi is not None:
        course = course + phi
    step_len = half_h * (v + v_new)
    return x + step_len * xp.cos(course), y + step_len * xp.sin(course), theta_new, v_new, w_new


def robot_substeps(xp, n, cmd_l, cmd_r, lag_l, lag_r, x, y, theta, v, omega, k_l, k_r, F_c, M_c,
                   phi, imp_v, imp_w, s_l, s_r, c):
    """``n`` sub-steps of one robot (floats), motor model in voltage mode, under the held command
    (cmd_l, cmd_r): each track's driver lag, force (eq. 3, 7, 9; skid factors k_l, k_r or None,
    drive scales s_l, s_r), then the body (eq. 1, 5, 6). ``c``: (kappa, 1 - alpha, d, h/2,
    h/m_e, h/J_e, h d/J_e, h d²/J_e, Gu, De, F_max, -F_max, visc). Returns (x, y, theta, v,
    omega, lag_l, lag_r, F_l, F_r, Fi_l, Fi_r, u_l, u_r)."""
    kappa, one_m_alpha, d, half_h, hm, hJ, hJd, hJdd, Gu, De, Fmax, neg_Fmax, visc = c
    F_l = F_r = Fi_l = Fi_r = u_l = u_r = 0.0
    for _ in range(n):
        u_l, lag_l = driver_lag(cmd_l, lag_l, kappa, one_m_alpha)
        u_r, lag_r = driver_lag(cmd_r, lag_r, kappa, one_m_alpha)
        F_l, D_l, Fi_l = track_voltage(xp, u_l, v - omega * d, k_l, Gu, De, Fmax, neg_Fmax, visc)
        F_r, D_r, Fi_r = track_voltage(xp, u_r, v + omega * d, k_r, Gu, De, Fmax, neg_Fmax, visc)
        if s_l != 1.0 or s_r != 1.0:                                  # eq. 7, per track
            F_l, D_l, Fi_l = F_l * s_l, D_l * s_l, Fi_l * s_l
            F_r, D_r, Fi_r = F_r * s_r, D_r * s_r, Fi_r * s_r
        dv, dw, q_v, q_w = body_rates(xp, F_l, F_r, D_l + D_r, F_c, M_c, hm, hJ, hJd, hJdd, d)
        x, y, theta, v, omega = body_step(xp, x, y, theta, v, omega, dv, dw, q_v, q_w, imp_v,
                                          imp_w, phi, half_h)
    return x, y, theta, v, omega, lag_l, lag_r, F_l, F_r, Fi_l, Fi_r, u_l, u_r


def clean_command(ul, ur, cmax):
    """One robot's command: a non-finite part replaced by 0, both clamped to ±cmax:
    (ul, ur, whether a part was non-finite)."""
    bad = not (math.isfinite(ul) and math.isfinite(ur))
    if bad:
        ul = ul if math.isfinite(ul) else 0.0
        ur = ur if math.isfinite(ur) else 0.0
    return min(max(ul, -cmax), cmax), min(max(ur, -cmax), cmax), bad


def robot_ground(resist, k_l, k_r, imp_v, imp_w, skid):
    """One robot's terrain terms: the resistance scale on eq. 6's impulses, the robot's own skid
    on the terrain's: (imp_v, imp_w, k_l, k_r)."""
    imp_v, imp_w = imp_v * resist, imp_w * resist
    if skid:
        k_l, k_r = k_l + skid, k_r + skid
    return imp_v, imp_w, k_l, k_r


def track_speeds(v, omega, d, k_l, k_r):
    """One robot's track surface speeds: eq. 3's ground speeds times the skid factors (None:
    none), what the encoders see."""
    vt_l, vt_r = v - omega * d, v + omega * d
    if k_l is None:
        return vt_l, vt_r
    return vt_l * k_l, vt_r * k_r

class CrawlerPlant:
    """One crawler (``shape=None``: floats) or a swarm (``shape=N``: arrays of shape (N,)).

    Read after :meth:`reset` / :meth:`step`: ``x, y, theta`` (m, m, rad; theta unwrapped),
    ``v, omega`` (body, m/s, rad/s), ``v_left, v_right`` (track surface speeds, m/s, skid included:
    what the encoders see), ``i_left, i_right`` (motor currents, A; 0 in first_order),
    ``u_left, u_right`` (driver output voltages, V), ``F_left, F_right`` (traction forces, N;
    0 in first_order), ``F_c, M_c, phi`` (terrain, last step), ``t`` (s since reset), ``steps``,
    ``nonfinite_commands`` (per robot: steps whose command had a NaN/inf, replaced by 0).
    Values of the last sub-step; the track quantities are views into (2, N) arrays when batched.
    """

    def __init__(self, params: PlantParams | None = None, terrain: Terrain | None = None,
                 dt: float = 0.01, shape=None, input_mode: str = "voltage"):
        self.params = p = params if params is not None else PlantParams()
        if not isinstance(p, PlantParams):
            raise ValueError(f"CrawlerPlant needs PlantParams, got {type(p).__name__}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if input_mode not in ("voltage", "speed"):
            raise ValueError(f"input_mode must be 'voltage' or 'speed', got {input_mode!r}")
        if input_mode == "speed" and p.model != "motor":
            raise ValueError("input_mode 'speed' needs model 'motor' (the driver's speed loop sets "
                             "a motor current)")
        if terrain is not None and not isinstance(terrain, Terrain):
            raise ValueError(f"terrain must be a Terrain or None, got {type(terrain).__name__}")
        if shape is not None:
            shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(s) for s in shape)
            if any(s < 1 for s in shape):
                raise ValueError(f"shape must have positive sizes, got {shape}")
        self.shape, self.dt, self.input_mode = shape, float(dt), input_mode
        self._batched = shape is not None
        self.terrain = None if terrain is None or terrain.is_flat else terrain
        self._c = c = derived(p)
        d = self._d = 0.5 * p.b
        h = self._h = self.dt / p.substeps
        # Driver lag over one sub-step, exact for a held command: the state moves by alpha of the
        # way to the command; the sub-step's mean output is the command - kappa (command - state).
        self._alpha = 1.0 - math.exp(-h / p.tau) if p.tau > 0 else 1.0
        self._kappa = p.tau / h * self._alpha if p.tau > 0 else 0.0
        # Per-track constants (force units: N, N per m/s).
        self._Gu, self._De, self._Fmax = c["force_per_volt"], c["K_F"] * c["K_e"] / p.Ra, c["F_max"]
        self._visc = p.Be / p.r ** 2
        # Per-track drive scale s (eq. 7): the track's force, its slope and its limit scale by s.
        self._scale = (p.drive_left, p.drive_right) if p.model == "motor" else (1.0, 1.0)
        self._scaled = self._scale != (1.0, 1.0)
        self._scol = np.array(self._scale).reshape((2,) + (1,) * len(shape or ()))
        self._skid = float(p.skid) if p.model == "motor" else 0.0
        self._skid_factor = (np.full(self._scol.shape, 1.0 + self._skid) if shape is not None
                             else (1.0 + self._skid, 1.0 + self._skid))
        # Speed-mode PI (A per m/s, A per m): the proportional part gives speed_tau on mass m/2.
        self._Kp = 0.5 * p.m / (c["K_F"] * p.speed_tau)
        self._Ki = self._Kp / p.speed_ti
        self._cmd_max = p.u_max if input_mode == "voltage" else c["v_no_load"]
        # Body step constants: h / mass, and the Coulomb impulses of eq. 6 over one sub-step.
        if p.model == "motor":
            m_e, J_e = c["m_e"], c["J_e"]
        else:
            m_e, J_e = p.m, p.J
        self._hm, self._hJ, self._hJd, self._hJdd = h / m_e, h / J_e, h * d / J_e, h * d * d / J_e
        self._imp_v, self._imp_w = h * c["F_f"] / m_e, h * c["M_mu"] / J_e
        self._q_first_order = (_phi1(_xp.SCALAR, -h * p.a1), _phi1(_xp.SCALAR, -h * p.a2))
        self._k = _xp.step_constants(
            self._batched, kappa=self._kappa, one_m_alpha=1.0 - self._alpha, d=d, half_h=0.5 * h,
            hm=self._hm, hJ=self._hJ, hJd=self._hJd, hJdd=self._hJdd, imp_v=self._imp_v,
            imp_w=self._imp_w, Gu=self._Gu, De=self._De, Fmax=self._Fmax, neg_Fmax=-self._Fmax,
            visc=self._visc, cmax=self._cmd_max, neg_cmax=-self._cmd_max)
        self._body = Body(p.m, d, p.g, c["F_f"], p.v_eps)
        #: robot_substeps' constants (one robot, motor model, voltage mode; else None)
        self._one_robot = None if (self._batched or p.model != "motor" or input_mode != "voltage") \
            else self._one_robot_constants()
        # (2, 1, ...): track ground speeds (2, *shape) = v + (∓d) omega, eq. 3.
        self._dcol = np.array([-d, d]).reshape((2,) + (1,) * len(shape or ()))
        self._track = {"voltage": self._track_voltage, "speed": self._track_speed}[input_mode]
        #: Per-robot scale of the Coulomb resistances of eq. 6 on top of the terrain's (None: 1):
        #: a float, or an array of ``shape``. Identification fits one per recorded segment (the
        #: ground under it, unknown to the model).
        self.resist_scale = None
        #: Per-robot (F_c, M_c) added to the terrain's in eq. 5 (None: none), N and N m: a ground
        #: force and yaw torque the model does not know (identification fits one per segment).
        self.external = None
        self.reset(0.0, 0.0, 0.0)

    def _one_robot_constants(self) -> tuple:
        """The constants :func:`robot_substeps` takes, as floats."""
        return (self._kappa, 1.0 - self._alpha, self._d, 0.5 * self._h, self._hm, self._hJ,
                self._hJd, self._hJdd, self._Gu, self._De, self._Fmax, -self._Fmax, self._visc)

    # ---- state ---------------------------------------------------------------------------------
    def _full(self, value, what):
        if not self._batched:
            out = float(value)
            if not math.isfinite(out):
                raise ValueError(f"reset: {what} must be finite, got {value!r}")
            return out
        arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), self.shape))
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"reset: {what} must be finite")
        return arr

    def _pair(self, left, right):
        """Per-track values: a (2, ...) array when batched, a (left, right) tuple otherwise."""
        return np.stack([left, right]) if self._batched else (left, right)

    def reset(self, x, y, theta, v=0.0, omega=0.0):
        """Place the robot at (x, y, theta), moving steadily at (v, omega) on flat ground.

        The driver lag, the delay buffer (and the speed loop's integrator) hold the command that
        keeps (v, omega) (:meth:`steady_command`): a robot reset in motion stays in motion until
        commanded otherwise. Clears time, step and non-finite counters.
        """
        f = self._full
        self.x, self.y, self.theta = f(x, "x"), f(y, "y"), f(theta, "theta")
        self.v, self.omega = f(v, "v"), f(omega, "omega")
        zero = f(0.0, "0")
        cmd = self._pair(*(f(u, "command") for u in self.steady_command(self.v, self.omega)))
        self._lag = cmd
        self._buffer = collections.deque([cmd] * self.params.delay_steps)
        d = self._d
        fs = 1.0 + self._skid
        self._vt_end = self._pair(fs * (self.v - self.omega * d), fs * (self.v + self.omega * d))
        self._factor = self._pair(zero + fs, zero + fs)
        self.F_c = self.M_c = self.phi = zero
        self.t, self.steps = 0.0, 0
        self.nonfinite_commands = np.zeros(self.shape, dtype=np.int64) if self._batched else 0
        i_l, i_r = self._steady_currents(self.v, self.omega)
        K_F = self._c["K_F"]
        s_l, s_r = self._scale
        self._Fi = self._pair(f(K_F * s_l * i_l, "current"), f(K_F * s_r * i_r, "current"))
        self._F = self._pair(self._Fi[0] - s_l * self._visc * self._vt_end[0],
                             self._Fi[1] - s_r * self._visc * self._vt_end[1])
        self._integ = self._pair(f(i_l / self._Ki, "current"), f(i_r / self._Ki, "current"))
        if self.input_mode == "speed":
            Ra, K_e = self.params.Ra, self._c["K_e"]
            self._u = self._pair(Ra * i_l + K_e * self._vt_end[0], Ra * i_r + K_e * self._vt_end[1])
        else:
            self._u = cmd

    def _steady_currents(self, v, omega):
        """Motor currents holding (v, omega) on flat ground (0 in the first_order model)."""
        p, c, d = self.params, self._c, self._d
        if p.model != "motor":
            return 0.0 * v, 0.0 * v
        xp = _xp.namespace(v, omega)
        F_sum = c["F_f"] * xp.sign(v)                                         # F_L + F_R
        F_diff = c["M_mu"] * xp.sign(omega) / d                               # F_R - F_L
        # each track's force s (K_F i - visc v_t) (eq. 7) carries its half
        fs, (s_l, s_r) = 1.0 + self._skid, self._scale
        return ((0.5 * (F_sum - F_diff) / s_l + self._visc * fs * (v - omega * d)) / c["K_F"],
                (0.5 * (F_sum + F_diff) / s_r + self._visc * fs * (v + omega * d)) / c["K_F"])

    def steady_command(self, v, omega):
        """(left, right) command holding (v, omega) on flat ground: volts, or m/s in speed mode.

        A feedforward for controllers; also the driver state :meth:`reset` starts from.
        """
        p, c, d = self.params, self._c, self._d
        xp = _xp.namespace(v, omega)
        if self.input_mode == "speed":
            return v - omega * d, v + omega * d
        if p.model == "first_order":
            u_v = (c["F_f"] / p.m * xp.sign(v) - p.a1 * v) / p.b1
            u_w = (c["M_mu"] / p.J * xp.sign(omega) - p.a2 * omega) / p.b2
            return track_commands(u_v, u_w)                                  # eq. 10
        i_l, i_r = self._steady_currents(v, omega)
        f = 1.0 + self._skid
        return (p.Ra * i_l + c["K_e"] * f * (v - omega * d),
                p.Ra * i_r + c["K_e"] * f * (v + omega * d))

    # ---- per-track readings -----------------------------------------------------------------------
    v_left = property(lambda self: self._vt_end[0], doc="left track surface speed (m/s)")
    v_right = property(lambda self: self._vt_end[1], doc="right track surface speed (m/s)")
    u_left = property(lambda self: self._u[0], doc="left driver output voltage (V)")
    u_right = property(lambda self: self._u[1], doc="right driver output voltage (V)")
    F_left = property(lambda self: self._F[0], doc="left traction force (N)")
    F_right = property(lambda self: self._F[1], doc="right traction force (N)")
    skid_left = property(lambda self: self._factor[0] - 1.0, doc="left track skid (terrain, last step)")
    skid_right = property(lambda self: self._factor[1] - 1.0, doc="right track skid (terrain, last step)")

    # ---- one control period --------------------------------------------------------------------
    def _command(self, u_left, u_right):
        """Clean a command (non-finite -> 0, counted; clamp), run it through the delay."""
        cmax = self._cmd_max
        if not self._batched:
            ul, ur, bad = clean_command(float(u_left), float(u_right), cmax)
            if bad:
                self.nonfinite_commands += 1
            cmd = (ul, ur)
        else:
            cmd = np.empty((2,) + self.shape)
            cmd[0], cmd[1] = u_left, u_right
            ok = np.isfinite(cmd)
            if not _xp.all_true(ok):
                self.nonfinite_commands = self.nonfinite_commands + ~ok.all(axis=0)
                cmd[~ok] = 0.0
            cmd = np.minimum(np.maximum(cmd, self._k.neg_cmax), self._k.cmax)
        if self.params.delay_steps:
            self._buffer.append(cmd)
            return self._buffer.popleft()
        return cmd

    def step(self, u_left, u_right):
        """Advance one control period ``dt`` under the command ``(u_left, u_right)``.

        Volts in voltage mode, track surface speed setpoints (m/s) in speed mode; floats, or
        arrays broadcastable to ``shape``. The command takes effect ``delay_steps`` calls later.
        """
        cmd = self._command(u_left, u_right)
        x, y, theta, v, omega = self.x, self.y, self.theta, self.v, self.omega
        batched = self._batched
        xp = np if batched else _xp.SCALAR
        k = self._k          # the constants below, as floats or 0-d arrays
        skid = self._skid    # the robot's own skid on top of the terrain's (below)
        if self.terrain is not None:
            e = self.terrain.effects(x, y, theta, v, omega, self._body)
            F_c, M_c, phi, factor = e.F_c, e.M_c, e.phi, e.skid_factor
            if batched:
                imp_v, imp_w = k.imp_v * e.resist_scale, k.imp_w * e.resist_scale
            else:
                imp_v, imp_w, k_l, k_r = robot_ground(e.resist_scale, *factor, k.imp_v, k.imp_w, skid)
                factor, skid = (k_l, k_r), 0.0      # added
            self.F_c, self.M_c, self.phi, self._factor = F_c, M_c, phi, factor
        else:
            F_c = M_c = phi = factor = None
            imp_v, imp_w = k.imp_v, k.imp_w
        if self.resist_scale is not None:
            imp_v, imp_w = imp_v * self.resist_scale, imp_w * self.resist_scale
        if self.external is not None:        # more force and torque from the ground, eq. 5
            F_x, M_x = self.external
            F_c, M_c = (F_x, M_x) if F_c is None else (F_c + F_x, M_c + M_x)
        if skid:
            factor = self._skid_factor if factor is None else factor + skid   # batched: (2, N)
            self._factor = factor
        kappa, one_m_alpha, h, d, p = k.kappa, k.one_m_alpha, self._h, k.d, self.params
        if not batched and self._one_robot is not None:      # motor model, voltage mode
            k_l, k_r = factor if factor is not None else (None, None)
            (x, y, theta, v, omega, lag_l, lag_r, F_l, F_r, Fi_l, Fi_r, u_l, u_r) = robot_substeps(
                xp, p.substeps, cmd[0], cmd[1], self._lag[0], self._lag[1], x, y, theta, v, omega,
                k_l, k_r, F_c, M_c, phi, imp_v, imp_w, *self._scale, self._one_robot)
            self._lag, self._F, self._Fi, self._u = (lag_l, lag_r), (F_l, F_r), (Fi_l, Fi_r), (u_l, u_r)
            self.x, self.y, self.theta, self.v, self.omega = x, y, theta, v, omega
            self._vt_end = track_speeds(v, omega, d, k_l, k_r)
            self.steps += 1
            self.t = self.steps * self.dt
            return
        for _ in range(p.substeps):
            # Driver lag, exact for the held command; u is its mean output over the sub-step.
            if batched:
                u, self._lag = driver_lag(cmd, self._lag, kappa, one_m_alpha)
            else:
                (u_l, lag_l), (u_r, lag_r) = (driver_lag(cmd[0], self._lag[0], kappa, one_m_alpha),
                                              driver_lag(cmd[1], self._lag[1], kappa, one_m_alpha))
                u, self._lag = (u_l, u_r), (lag_l, lag_r)
            if p.model == "motor":
                if batched:
                    vg = v + self._dcol * omega                           # eq. 3, (2, N)
                    F, D, self._Fi, self._u, self._integ = self._track(np, u, vg, factor, self._integ)
                    if self._scaled:                                      # eq. 7, per track
                        F, D, self._Fi = F * self._scol, D * self._scol, self._Fi * self._scol
                else:
                    k_l, k_r = factor if factor is not None else (None, None)
                    F, D, self._Fi, self._u, self._integ = zip(
                        self._track(xp, u[0], v - omega * d, k_l, self._integ[0]),
                        self._track(xp, u[1], v + omega * d, k_r, self._integ[1]))
                    if self._scaled:
                        (s_l, s_r) = self._scale
                        F, D = (F[0] * s_l, F[1] * s_r), (D[0] * s_l, D[1] * s_r)
                        self._Fi = (self._Fi[0] * s_l, self._Fi[1] * s_r)
                self._F = F
                dv, dw, q_v, q_w = body_rates(xp, F[0], F[1], D[0] + D[1], F_c, M_c, k.hm, k.hJ,
                                              k.hJd, k.hJdd, d)           # eq. 5
            else:
                u_v, u_w = channel_commands(u[0], u[1])                    # eq. 10
                dv = h * (p.a1 * v + p.b1 * u_v)                           # eq. 11
                dw = h * (p.a2 * omega + p.b2 * u_w)
                if F_c is not None:
                    dv = dv - F_c * self._hm
                    dw = dw - M_c * self._hJ
                q_v, q_w = self._q_first_order
                self._u = u
            x, y, theta, v, omega = body_step(xp, x, y, theta, v, omega, dv, dw, q_v, q_w,
                                              imp_v, imp_w, phi, k.half_h)   # eq. 6, eq. 1
        self.x, self.y, self.theta, self.v, self.omega = x, y, theta, v, omega
        if batched:
            vt = v + self._dcol * omega
            self._vt_end = vt if factor is None else vt * factor
        else:
            vt = (v - omega * d, v + omega * d)
            self._vt_end = vt if factor is None else (vt[0] * factor[0], vt[1] * factor[1])
        self.steps += 1
        self.t = self.steps * self.dt

    # ---- the two drivers (one track, or both stacked) ------------------------------------------
    def _track_voltage(self, xp, u, vg, factor, integ):
        """Voltage mode (eq. 7, 9): (force N, slope -dF/d(ground speed), K_F i, u, integ)."""
        k = self._k
        F, D, Fi = track_voltage(xp, u, vg, factor, k.Gu, k.De, k.Fmax, k.neg_Fmax,
                                 k.visc if self._visc else 0.0)
        return F, D, Fi, u, integ

    def _track_speed(self, xp, sp, vg, factor, integ):
        """Speed mode: the driver's PI on track speed sets the current (eq. 7); same returns."""
        p, c = self.params, self._c
        vt = vg if factor is None else vg * factor
        err = sp - vt
        demand = self._Kp * err + self._Ki * integ
        K_e, inv_Ra = c["K_e"], 1.0 / p.Ra
        hi = xp.minimum(p.i_max, (p.u_max - K_e * vt) * inv_Ra)   # the bus voltage bounds it too
        lo = xp.maximum(-p.i_max, (-p.u_max - K_e * vt) * inv_Ra)
        i = xp.minimum(xp.maximum(demand, lo), hi)
        free = (demand > lo) * (demand < hi)
        integ = integ + self._h * err * free                  # anti-windup: hold while limited
        Fi = c["K_F"] * i
        F = Fi - self._visc * vt if self._visc else Fi
        D = c["K_F"] * self._Kp * free + self._visc
        if factor is not None:
            D = D * factor
        return F, D, Fi, p.Ra * i + K_e * vt, integ

    @property
    def i_left(self):
        """Left motor current (A)."""
        return self._Fi[0] / (self._c["K_F"] * self._scale[0])

    @property
    def i_right(self):
        """Right motor current (A)."""
        return self._Fi[1] / (self._c["K_F"] * self._scale[1])
