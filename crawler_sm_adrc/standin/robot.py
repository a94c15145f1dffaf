"""A tracked robot of another structure than core/plant.py's, to stand in for a real one.

Equations S0-S9 of docs/standin.md, written here once:

- S0: each command waits ``delay_periods`` control periods, or one more with the chance
  ``delay_jitter`` (seeded); the driver takes the newest command that has arrived, clamps it to
  the bus voltage and follows it with the first-order lag ``tau_driver``;
- S1: armature ``L_a di/dt = u - R_a i - k_e ω_m``, ``ω_m = gear v_t / r``, |i| <= ``i_max``;
- S2: the track and sprocket as a moving mass ``M_t dv_t/dt = τ_j η gear k_t i / r - F_j - c_track v_t``,
  ``M_t = m_track + gear² J_rotor / r²``;
- S3: traction by the Janosi-Hanamoto shear law averaged over the contact length, a function of
  the slip ratio ``σ = (v_t - v_g) / sqrt(v_t² + v_slip²)`` that saturates at ``μ N``;
- S4-S8: the body in its own frame (forward v, side slip v_y, yaw ω) under traction, Coulomb
  plus viscous rolling, lateral and steering resistances, and the ground's grade;
- S9: the resistances and the peak traction vary with the seeded ground's softness under each
  track (core/terrain.py's fields: its softness and height gradient, not its effects).

The seven states (i_L, i_R, v_tL, v_tR, v, v_y, ω) advance by a linearly implicit (Rosenbrock)
Euler step, ``(I - h A) Δ = h f``, A the exact Jacobian: stable through the stiff armature, the
shear law's slope and the smooth Coulomb signs. The pose follows by the midpoint rule.

One robot, Python floats; the duck interface of core.plant.CrawlerPlant that the simulator,
sim_node and the simulated CAN board read (x, y, theta, v, omega, v_left, v_right, phi,
i_left, i_right, u_left, u_right, reset, step).
"""

from __future__ import annotations

import collections
import math

import numpy as np

from ..core.terrain import Terrain
from .params import StandinParams

_SIDES = (-1.0, 1.0)        # left track at +d: its ground speed is v - d ω (S3)


def shear_traction(sigma: float, a: float) -> tuple[float, float]:
    """S3's normalised traction G(σ) and dG/dσ for ``a = L / K``:
    ``G = sgn σ [1 - (1 - exp(-z)) / z]``, ``z = a |σ|`` (0 at no slip, -> ±1 at full slip)."""
    z = a * abs(sigma)
    if z < 1e-4:                                   # series: G = z/2 - z²/6, dG/dz = 1/2 - z/3
        g, dg = z * (0.5 - z / 6.0), 0.5 - z / 3.0
    else:
        e = math.exp(-z)
        g = 1.0 - (1.0 - e) / z
        dg = (1.0 - e * (1.0 + z)) / (z * z)
    return math.copysign(g, sigma), a * dg


class StandinRobot:
    """One stand-in robot. Read after :meth:`reset` / :meth:`step`: ``x, y, theta`` (m, m, rad),
    ``v, omega`` (body forward speed and yaw rate), ``v_y`` (side slip, m/s), ``phi`` (slip
    angle, rad), ``v_left, v_right`` (track surface speeds: the encoders), ``i_left, i_right``
    (A), ``u_left, u_right`` (driver outputs, V), ``F_left, F_right`` (traction, N),
    ``delays`` (count of commands per delay in periods), ``t``, ``steps``,
    ``nonfinite_commands``."""

    def __init__(self, params: StandinParams | None = None, terrain: Terrain | None = None,
                 dt: float = 0.01, shape=None, input_mode: str = "voltage"):
        self.params = p = params if params is not None else StandinParams()
        if not isinstance(p, StandinParams):
            raise ValueError(f"StandinRobot needs StandinParams, got {type(p).__name__}")
        if shape is not None:
            raise ValueError("the stand-in robot simulates one robot: no batch (shape must be None)")
        if input_mode != "voltage":
            raise ValueError(f"the stand-in robot takes track volts only (input_mode 'voltage'), "
                             f"got {input_mode!r}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if terrain is not None and not isinstance(terrain, Terrain):
            raise ValueError(f"terrain must be a Terrain or None, got {type(terrain).__name__}")
        self.dt, self.shape, self.input_mode = float(dt), None, input_mode
        self.terrain = None if terrain is None or terrain.is_flat else terrain
        self._d = 0.5 * p.b
        self._h = self.dt / p.substeps
        self._M_t = p.m_track + p.gear ** 2 * p.J_rotor / p.r ** 2          # S2
        self._K_e = p.k_e * p.gear / p.r                                   # V per m/s of track
        self._A = tuple(tj * p.eta * p.gear * p.k_t / p.r for tj in (p.torque_left, p.torque_right))
        self._N = 0.5 * p.m * p.g                                          # S4, per track
        self._a_shear = p.L / p.shear_K
        self._lag_decay = math.exp(-0.5 * self._h / p.tau_driver) if p.tau_driver > 0 else 0.0
        self.reset(0.0, 0.0, 0.0)

    # ---- the ground under the robot (S9), held over a control period -----------------------------
    def _ground(self):
        """(grade ahead, grade to the left, softness under the left, right track, at the centre)."""
        if self.terrain is None:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        x, y, th, d = self.x, self.y, self.theta, self._d
        c, s = math.cos(th), math.sin(th)
        gx, gy = self.terrain.gradient(x, y)
        soft = self.terrain.softness
        s_l, s_r = soft(x - d * s, y + d * c), soft(x + d * s, y - d * c)
        return gx * c + gy * s, gy * c - gx * s, s_l, s_r, 0.5 * (s_l + s_r)

    # ---- S1-S8: the rates and their Jacobian ---------------------------------------------------------
    def _rates(self, z, u, ground):
        """f(z), its Jacobian A (7 x 7) for z = (i_L, i_R, v_tL, v_tR, v, v_y, ω), and the two
        traction forces."""
        p, d, N = self.params, self._d, self._N
        grade, cross, soft_l, soft_r, soft_c = ground
        i_l, i_r, vt_l, vt_r, v, vy, w = z
        f = [0.0] * 7
        A = np.zeros((7, 7))
        vc = p.v_coulomb
        sum_fx = 0.0            # F_L + F_R - R_L - R_R
        sum_m = 0.0             # d (F_R - F_L) - d (R_R - R_L)
        forces = []
        for j, (i, vt, s, soft, drag) in enumerate(((i_l, vt_l, -1.0, soft_l, p.track_drag_left),
                                                    (i_r, vt_r, 1.0, soft_r, p.track_drag_right))):
            vg = v + s * d * w                                             # S3: ground speed
            den = math.sqrt(vt * vt + p.v_slip * p.v_slip)
            sigma = (vt - vg) / den
            mu = p.mu_traction * (1.0 - p.soft_traction * soft)            # S9
            G, dG = shear_traction(sigma, self._a_shear)
            F = mu * N * G                                                 # S3
            dF_dvt = mu * N * dG * (1.0 / den - (vt - vg) * vt / den ** 3)
            dF_dvg = -mu * N * dG / den
            rho = 1.0 + p.soft_resist * soft
            th = math.tanh(vg / vc)
            Rr = p.f_roll * drag * rho * N                                 # S6, per track
            R, dR_dvg = Rr * th, Rr * (1.0 - th * th) / vc
            forces.append(F)
            # S1
            f[j] = (u[j] - p.R_a * i - self._K_e * vt) / p.L_a
            A[j, j] = -p.R_a / p.L_a
            A[j, 2 + j] = -self._K_e / p.L_a
            # S2
            M_t = self._M_t
            f[2 + j] = (self._A[j] * i - F - p.c_track * vt) / M_t
            A[2 + j, j] = self._A[j] / M_t
            A[2 + j, 2 + j] = (-dF_dvt - p.c_track) / M_t
            A[2 + j, 4] = -dF_dvg / M_t
            A[2 + j, 6] = -dF_dvg * s * d / M_t
            # the body's share (S5, S7)
            net, dnet = F - R, dF_dvg - dR_dvg
            sum_fx += net
            sum_m += s * d * net
            A[4, 2 + j] = dF_dvt / p.m
            A[6, 2 + j] = s * d * dF_dvt / p.Jz
            A[4, 4] += dnet / p.m
            A[4, 6] += s * d * dnet / p.m
            A[6, 4] += s * d * dnet / p.Jz
            A[6, 6] += d * d * dnet / p.Jz
        rho_c = 1.0 + p.soft_resist * soft_c
        mg = p.m * p.g
        # S5: forward
        f[4] = vy * w + (sum_fx - p.c_roll * v - mg * grade) / p.m
        A[4, 4] -= p.c_roll / p.m
        A[4, 5] = w
        A[4, 6] += vy
        # S6: side slip
        ty = math.tanh(vy / vc)
        Y = p.mu_lateral * rho_c * mg
        f[5] = -v * w + (-Y * ty - p.c_lateral * vy - mg * cross) / p.m
        A[5, 4], A[5, 6] = -w, -v
        A[5, 5] = -(Y * (1.0 - ty * ty) / vc + p.c_lateral) / p.m
        # S8: steering resistance, the track ends sliding sideways at ω L / 2
        wc = 2.0 * vc / p.L
        tw = math.tanh(w / wc)
        Ms = Y * p.L / 4.0
        f[6] = (sum_m - Ms * tw - p.c_turn * w) / p.Jz                     # S7
        A[6, 6] -= (Ms * (1.0 - tw * tw) / wc + p.c_turn) / p.Jz
        return f, A, forces

    # ---- state ------------------------------------------------------------------------------------------
    def reset(self, x, y, theta, v=0.0, omega=0.0):
        """Place the robot at (x, y, theta) moving steadily at (v, omega) on flat ground, the
        drivers and the delay line holding the command that keeps it so (:meth:`steady_command`).
        Restarts the delay jitter's stream; clears time and counters."""
        vals = [float(a) for a in (x, y, theta, v, omega)]
        if not all(math.isfinite(a) for a in vals):
            raise ValueError(f"reset: the pose and speeds must be finite, got {vals}")
        self.x, self.y, self.theta, self.v, self.omega = vals
        state = self._steady_state(self.v, self.omega)
        self.v_y = state["v_y"]
        self._i = list(state["i"])
        self._vt = list(state["v_t"])
        cmd = tuple(state["u"])
        self._lag = list(cmd)
        self._u = list(cmd)
        self._F = list(state["F"])
        self._rng = np.random.default_rng(self.params.seed)
        self._sent = 0                                   # commands sent so far
        self._active_seq = -1
        self._active = cmd
        self._pending: collections.deque = collections.deque()   # (arrival step, seq, command)
        self.delays = collections.Counter()
        self.phi = math.atan2(self.v_y, max(abs(self.v), 1e-3))
        self.t, self.steps, self.nonfinite_commands = 0.0, 0, 0

    def _steady_state(self, v, omega):
        """S1-S8 at rest in their derivatives on flat ground, solved for (v, omega): side slip,
        traction, slip, track speeds, currents and the driver volts."""
        p, d, N = self.params, self._d, self._N
        mg, vc = p.m * p.g, p.v_coulomb
        # S6: -Y tanh(vy/vc) - c_lat vy = m v ω (Newton; monotone)
        Y, vy = p.mu_lateral * mg, 0.0
        for _ in range(60):
            t = math.tanh(vy / vc)
            g = -Y * t - p.c_lateral * vy - p.m * v * omega
            dg = -Y * (1 - t * t) / vc - p.c_lateral
            vy -= g / dg
        vg = [v + s * d * omega for s in _SIDES]
        R = [p.f_roll * dr * N * math.tanh(g / vc)
             for dr, g in zip((p.track_drag_left, p.track_drag_right), vg)]
        M = Y * p.L / 4.0 * math.tanh(omega * p.L / (2.0 * vc)) + p.c_turn * omega
        # S5, S7 with v̇ = ω̇ = 0: F_L + F_R = R_L + R_R + c_roll v - m vy ω; d (F_R - F_L) = d (R_R - R_L) + M
        F_sum = R[0] + R[1] + p.c_roll * v - p.m * vy * omega
        F_diff = R[1] - R[0] + M / d
        F = [0.5 * (F_sum - F_diff), 0.5 * (F_sum + F_diff)]
        vt, i, u = [], [], []
        for j in range(2):
            G_need = F[j] / (p.mu_traction * N)
            if abs(G_need) >= 0.999:
                raise ValueError(f"reset: ({v}, {omega}) needs more traction than the ground gives")
            sigma = 0.0                                    # S3 inverted (Newton on a monotone G)
            for _ in range(100):
                G, dG = shear_traction(sigma, self._a_shear)
                sigma -= (G - G_need) / dG
            # σ sqrt(vt² + vs²) = vt - vg for vt: Newton
            x = vg[j]
            for _ in range(100):
                den = math.sqrt(x * x + p.v_slip ** 2)
                h = x - vg[j] - sigma * den
                x -= h / (1.0 - sigma * x / den)
            vt.append(x)
            i.append((F[j] + p.c_track * x) / self._A[j])             # S2
            u.append(p.R_a * i[j] + self._K_e * x)                    # S1
        if max(abs(a) for a in i) > p.i_max or max(abs(a) for a in u) > p.u_bus:
            raise ValueError(f"reset: ({v}, {omega}) is beyond the motors' current or voltage")
        return dict(v_y=vy, F=F, v_t=vt, i=i, u=u)

    def steady_command(self, v, omega):
        """(left, right) volts that hold (v, omega) on flat ground (S1-S8 at rest)."""
        u = self._steady_state(float(v), float(omega))["u"]
        return u[0], u[1]

    # ---- readings ---------------------------------------------------------------------------------------
    v_left = property(lambda self: self._vt[0], doc="left track surface speed (m/s)")
    v_right = property(lambda self: self._vt[1], doc="right track surface speed (m/s)")
    i_left = property(lambda self: self._i[0], doc="left motor current (A)")
    i_right = property(lambda self: self._i[1], doc="right motor current (A)")
    u_left = property(lambda self: self._u[0], doc="left driver output (V)")
    u_right = property(lambda self: self._u[1], doc="right driver output (V)")
    F_left = property(lambda self: self._F[0], doc="left traction force (N)")
    F_right = property(lambda self: self._F[1], doc="right traction force (N)")

    # ---- one control period -----------------------------------------------------------------------------
    def _command(self, u_left, u_right):
        """S0: queue the command with its seeded delay; return the newest one that has arrived."""
        p = self.params
        ul, ur = float(u_left), float(u_right)
        if not (math.isfinite(ul) and math.isfinite(ur)):
            self.nonfinite_commands += 1
            ul, ur = (ul if math.isfinite(ul) else 0.0), (ur if math.isfinite(ur) else 0.0)
        lim = p.u_bus
        cmd = (min(max(ul, -lim), lim), min(max(ur, -lim), lim))
        delay = p.delay_periods + (1 if self._rng.random() < p.delay_jitter else 0)
        self.delays[delay] += 1
        self._pending.append((self.steps + delay, self._sent, cmd))
        self._sent += 1
        keep = collections.deque()
        for arrival, seq, c in self._pending:
            if arrival <= self.steps:
                if seq > self._active_seq:
                    self._active_seq, self._active = seq, c
            else:
                keep.append((arrival, seq, c))
        self._pending = keep
        return self._active

    def step(self, u_left, u_right):
        """Advance one control period under the track volts (u_left, u_right)."""
        p = self.params
        cmd = self._command(u_left, u_right)
        ground = self._ground()
        h, decay = self._h, self._lag_decay
        z = np.array(self._i + self._vt + [self.v, self.v_y, self.omega])
        eye = np.eye(7)
        x, y, th = self.x, self.y, self.theta
        for _ in range(p.substeps):
            # S0 driver lag: its output at the sub-step's middle, then its state at the end
            u = [c + (l - c) * decay for c, l in zip(cmd, self._lag)]
            self._lag = [c + (l - c) * decay * decay for c, l in zip(cmd, self._lag)]
            f, A, self._F = self._rates(z, u, ground)
            v0, vy0, w0 = z[4], z[5], z[6]
            z = z + np.linalg.solve(eye - h * A, h * np.asarray(f))
            z[0] = min(max(z[0], -p.i_max), p.i_max)                       # S1: current limit
            z[1] = min(max(z[1], -p.i_max), p.i_max)
            # pose, midpoint rule (the body frame turned into the world's)
            vm, vym, wm = 0.5 * (v0 + z[4]), 0.5 * (vy0 + z[5]), 0.5 * (w0 + z[6])
            mid = th + 0.5 * h * wm
            c, s = math.cos(mid), math.sin(mid)
            x += h * (vm * c - vym * s)
            y += h * (vm * s + vym * c)
            th += h * wm
        self._u = u
        self._i, self._vt = [float(z[0]), float(z[1])], [float(z[2]), float(z[3])]
        self.v, self.v_y, self.omega = float(z[4]), float(z[5]), float(z[6])
        self.x, self.y, self.theta = x, y, th
        self.phi = math.atan2(self.v_y, max(abs(self.v), 1e-3))
        if self.v < 0.0:
            self.phi = -self.phi
        self.steps += 1
        self.t = self.steps * self.dt
