"""The identification sequence crawler_excite drives: steps, a chirp and a PRBS in v and omega.

Pure and repeatable (the PRBS from a seed): :meth:`Excitation.at` gives the sequence's two
channel values at time t, as speed references (m/s, rad/s: ``mode: reference``, through
controller_node) or as channel voltages (V of u_v, u_omega, eq. 10: ``mode: voltage``, open loop,
track volts ``u_v ∓ u_omega``). Every phase has zero mean and both signs, so the robot moves back
and forth near its start; :func:`limit_reason` is the safety check of every tick (speed, turn
rate, voltage, duration, radius from the start): a reason stops the run at zero.

A closed loop that rings (gains tuned on another plant: a slower board, a heavier robot) would
stop the run at its first step, on the turn-rate limit, with nothing recorded about turning. By the
time a ringing response shows its overshoot, its first peak is already on its way (a delay
and a driver lag of 150 ms), so in reference mode each channel's first step is a probe at
``probe_scale`` of the amplitude, and a :class:`ChannelWatch` per channel watches the response:
a clean probe (no overshoot, no ringing) and the channel goes on at its full amplitude after
its steps (so the steps keep their zero mean); when the
response overshoots the asked level by more than ``overshoot_limit`` (50 %) or, while a step is
held, falls back below it by as much (it rings), that channel's amplitude is scaled by
``ring_scale`` for the rest of the run, down to ``min_scale`` of the configured one; from there
on only the limits apply. The
robot's own ringing at the smaller amplitude is excitation too: identification fits the plant
to the track commands, whatever produced them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..core.kinematics import track_commands
from ..core.params import positive, spec

PHASES = ("v steps", "omega steps", "v chirp", "omega chirp", "prbs")


@dataclasses.dataclass(frozen=True)
class ExcitationParams:
    """The sequence and the user's limits (config/excite.yaml)."""

    mode: str = spec("reference", choices=("reference", "voltage"),
                     doc="'reference': cmd_vel to controller_node; 'voltage': track_cmd volts, open loop")
    v_amp: float = positive(0.4, unit="m/s", doc="reference mode: amplitude of the v channel")
    w_amp: float = positive(0.5, unit="rad/s", doc="reference mode: amplitude of the omega channel")
    uv_amp: float = positive(6.0, unit="V", doc="voltage mode: amplitude of u_v (eq. 10)")
    uw_amp: float = positive(4.0, unit="V", doc="voltage mode: amplitude of u_omega (eq. 10)")
    step_time: float = positive(2.5, unit="s", doc="length of each step (+, 0, -, 0)")
    chirp_time: float = positive(12.0, unit="s", doc="length of each chirp")
    chirp_f0: float = positive(0.1, unit="Hz", doc="chirp start frequency")
    chirp_f1: float = positive(2.0, unit="Hz", doc="chirp end frequency")
    prbs_time: float = positive(30.0, unit="s", doc="length of the PRBS phase (both channels)")
    prbs_hold: float = positive(0.3, unit="s", doc="PRBS: shortest hold of a level")
    seed: int = spec(1, lo=0, doc="PRBS seed: the same seed drives the same sequence")
    repeats: int = spec(1, lo=1, hi=100, doc="times the whole sequence is driven")
    max_speed: float = positive(0.6, unit="m/s", doc="limit: stop when |v| measured exceeds it")
    max_turn_rate: float = positive(0.8, unit="rad/s", doc="limit: stop when |omega| exceeds it")
    max_voltage: float = positive(24.0, unit="V", doc="limit: track commands are clipped to it")
    max_duration: float = positive(180.0, unit="s", doc="limit: stop after this long")
    max_radius: float = positive(3.0, unit="m", doc="limit: stop beyond this distance from the start")
    overshoot_limit: float = positive(0.5, hi=10.0, doc="reference mode: a response beyond (1 + this) x "
                                      "the asked amplitude, or falling back by as much in a held step, "
                                      "scales that channel's amplitude by ring_scale")
    probe_scale: float = positive(0.5, hi=1.0, doc="reference mode: each channel's first step, of the "
                                  "amplitude (the probe the watch judges)")
    ring_scale: float = positive(0.5, hi=0.95, doc="reference mode: amplitude factor per overshoot or ringing")
    min_scale: float = positive(0.25, hi=1.0, doc="reference mode: the smallest amplitude, of the "
                                "configured one; below it the watch stops and only the limits apply")

    def __post_init__(self):
        if self.chirp_f1 <= self.chirp_f0:
            raise ValueError(f"chirp_f1 ({self.chirp_f1}) must exceed chirp_f0 ({self.chirp_f0})")
        if self.mode == "reference" and (self.v_amp > self.max_speed or self.w_amp > self.max_turn_rate):
            raise ValueError(f"v_amp {self.v_amp} / w_amp {self.w_amp} exceed max_speed {self.max_speed} / "
                             f"max_turn_rate {self.max_turn_rate}: the first step would stop the run")
        if self.mode == "voltage" and self.uv_amp + self.uw_amp > self.max_voltage:
            raise ValueError(f"uv_amp + uw_amp ({self.uv_amp + self.uw_amp} V) exceed max_voltage "
                             f"{self.max_voltage} V: the track volts would be clipped")


class Excitation:
    """The sequence of :class:`ExcitationParams` as a function of time since the start."""

    def __init__(self, p: ExcitationParams):
        self.p = p
        # per channel (v, omega): the amplitude's scale, set by the watch (a probe at first)
        self.scale = [p.probe_scale, p.probe_scale] if p.mode == "reference" else [1.0, 1.0]
        self.spans = (4 * p.step_time, 4 * p.step_time, p.chirp_time, p.chirp_time, p.prbs_time)
        self.period = float(sum(self.spans))
        rng = np.random.default_rng(p.seed)
        n = int(math.ceil(p.prbs_time / p.prbs_hold)) + 1
        # levels held for 1-3 holds: a broad band without long drifts in one direction
        self._prbs = rng.choice((-1.0, 1.0), size=(n, 2)).repeat(rng.integers(1, 4, size=n), axis=0)

    @property
    def duration(self) -> float:
        return self.period * self.p.repeats

    def amplitudes(self) -> tuple[float, float]:
        """The two channels' amplitudes now (the configured ones times ``scale``)."""
        p = self.p
        a = (p.v_amp, p.w_amp) if p.mode == "reference" else (p.uv_amp, p.uw_amp)
        return a[0] * self.scale[0], a[1] * self.scale[1]

    def at(self, t: float) -> tuple[float, float, str]:
        """(v channel, omega channel, phase name) at t s; (0, 0, 'done') after the sequence."""
        if t < 0 or t >= self.duration:
            return 0.0, 0.0, "done"
        t = t % self.period
        a_v, a_w = self.amplitudes()
        p = self.p
        for k, span in enumerate(self.spans):
            if t < span:
                break
            t -= span
        if k in (0, 1):
            level = (1.0, 0.0, -1.0, 0.0)[min(int(t // p.step_time), 3)]
            return (a_v * level, 0.0, PHASES[k]) if k == 0 else (0.0, a_w * level, PHASES[k])
        if k in (2, 3):
            # linear chirp, phase 2 pi (f0 t + (f1 - f0) t^2 / 2T); zero at both ends
            ph = 2 * math.pi * (p.chirp_f0 * t + 0.5 * (p.chirp_f1 - p.chirp_f0) * t * t / p.chirp_time)
            s = math.sin(ph)
            return (a_v * s, 0.0, PHASES[k]) if k == 2 else (0.0, a_w * s, PHASES[k])
        i = min(int(t // p.prbs_hold), len(self._prbs) - 1)
        return a_v * self._prbs[i, 0], a_w * self._prbs[i, 1], PHASES[4]

    def track_volts(self, u_v: float, u_w: float) -> tuple[float, float]:
        """Voltage mode: (left, right) track volts of the channel voltages (eq. 10), clipped."""
        lim = self.p.max_voltage
        u_l, u_r = track_commands(u_v, u_w)
        return (min(max(u_l, -lim), lim), min(max(u_r, -lim), lim))


CHANNEL_NAMES = ("v", "omega")
CHANNEL_UNITS = ("m/s", "rad/s")


class ChannelWatch:
    """One channel's watch in reference mode: overshoot or ringing -> a smaller amplitude.

    :meth:`check` is called every tick with the asked level, the measured response and the
    sequence's phase; it returns a sentence saying what it did, or None. After a
    reduction it judges again once the response is back within the new bound: the swing of the
    old amplitude is not held against the new one.
    """

    def __init__(self, sequence: Excitation, channel: int):
        self.sequence, self.channel = sequence, channel
        self.active = sequence.p.mode == "reference"
        self._level = 0.0             # the held step level being watched (0: none)
        self._reached = False         # the response has reached the held level
        self._wait = False            # after a reduction: until the response is within bound
        self._probing = self.active   # the first step: at probe_scale
        self._clean = False           # the probe step ended clean: full amplitude after the steps
        self.reduced = False          # the response overshot or rang: the amplitude was scaled down

    def check(self, asked: float, measured: float, phase: str) -> str | None:
        if not self.active:
            return None
        p, seq, ch = self.sequence.p, self.sequence, self.channel
        steps = phase == PHASES[ch]                 # this channel's steps: "v steps", "omega steps"
        holding = steps and asked != 0.0
        if self._clean and not steps:
            self._clean = False
            seq.scale[ch] = 1.0
            return (f"{CHANNEL_NAMES[ch]} loop: first step clean: going on at the full amplitude "
                    f"{seq.amplitudes()[ch]:.3g} {CHANNEL_UNITS[ch]}")
        amp = seq.amplitudes()[ch]
        bound = (1.0 + p.overshoot_limit) * amp
        level = asked if holding else 0.0
        if level != self._level:
            ended, self._level, self._reached = self._level, level, False
            if self._probing and ended != 0.0:      # the probe step ended clean
                self._probing, self._clean = False, True
        if self._wait:
            if abs(measured) > bound:
                return None
            self._wait = False
        why = None
        if abs(measured) > bound:
            why = f"overshoots: |{CHANNEL_NAMES[ch]}| {abs(measured):.2f} {CHANNEL_UNITS[ch]} for {amp:.2f} asked"
        elif holding and self._level != 0.0:
            ratio = measured / self._level
            if ratio >= 1.0:
                self._reached = True
            elif self._reached and ratio < 1.0 - p.overshoot_limit:
                why = (f"rings: {CHANNEL_NAMES[ch]} fell back to {measured:.2f} {CHANNEL_UNITS[ch]} in a "
                       f"held step of {self._level:.2f}")
        if why is None:
            return None
        self._probing, self._clean, self.reduced = False, False, True
        seq.scale[ch] = max(seq.scale[ch] * p.ring_scale, p.min_scale)
        self._wait = True
        if seq.scale[ch] <= p.min_scale:
            self.active = False
            tail = "the smallest allowed (min_scale): the limits alone watch it now"
        else:
            tail = "the watch goes on"
        return (f"{CHANNEL_NAMES[ch]} loop {why} (> {p.overshoot_limit:.0%}): going on at "
                f"{seq.amplitudes()[ch]:.3g} {CHANNEL_UNITS[ch]} ({seq.scale[ch]:.3g} of the amplitude), "
                f"{tail}")


def limit_reason(p: ExcitationParams, t: float, v: float, omega: float, dx: float, dy: float) -> str | None:
    """Why the run must stop now (None: within every limit). Non-finite readings stop it too."""
    if not all(math.isfinite(x) for x in (v, omega, dx, dy)):
        return "non-finite odometry"
    if t >= p.max_duration:
        return f"duration {t:.1f} s reached max_duration {p.max_duration:g} s"
    if abs(v) > p.max_speed:
        return f"|v| {abs(v):.2f} m/s above max_speed {p.max_speed:g} m/s"
    if abs(omega) > p.max_turn_rate:
        return f"|omega| {abs(omega):.2f} rad/s above max_turn_rate {p.max_turn_rate:g} rad/s"
    r = math.hypot(dx, dy)
    if r > p.max_radius:
        return f"{r:.2f} m from the start, beyond max_radius {p.max_radius:g} m"
    return None
