"""Recorded series on the control period, and the stretches of them a fit can use.

A :class:`Series` is one run resampled onto its control period: the commands the plant received
(held, as the driver holds them), the measured body speeds and, when recorded, the track surface
speeds and motor currents. :func:`cut_segments` drops what would mislead a fit of the plant —
standstill (Coulomb sticking says nothing of the drive), estop (the bridge zeroed the drive
whatever track_cmd said), saturated commands (the driver's own limit, not the model's, and a
controller winding up against it), gaps in the commands — says so in notes, and cuts the rest
into segments of at most ``seg_len`` seconds; every ``hold_out_every``-th segment is held out
of the fit, to measure the fit on data it never saw.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Series:
    """One run on a uniform grid of period ``dt`` (s). Arrays (n,); NaN where not recorded."""

    name: str
    dt: float
    t: np.ndarray
    u_left: np.ndarray          # command at the driver: V (voltage mode) or m/s (speed mode)
    u_right: np.ndarray
    v: np.ndarray               # measured body speed (m/s) and yaw rate (rad/s)
    omega: np.ndarray
    vt_left: np.ndarray         # track surface speeds (m/s), encoders
    vt_right: np.ndarray
    i_left: np.ndarray          # motor currents (A)
    i_right: np.ndarray
    input_mode: str = "voltage"
    estop: np.ndarray | None = None     # bool (n,): the drive was held at zero
    gap: np.ndarray | None = None       # bool (n,): no fresh command (stale or missing)
    speed_source: str = "ground_truth"
    noise: dict = dataclasses.field(default_factory=dict)   # odom twist noise std vs ground truth
    notes: list = dataclasses.field(default_factory=list)
    caveats: list = dataclasses.field(default_factory=list)   # notes the console summary repeats

    def __len__(self) -> int:
        return len(self.t)


@dataclasses.dataclass
class Segment:
    """A usable stretch of one run (views of its series) and whether it is held out."""

    source: str
    t0: float
    dt: float
    u_left: np.ndarray
    u_right: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    vt_left: np.ndarray
    vt_right: np.ndarray
    i_left: np.ndarray
    i_right: np.ndarray
    held_out: bool = False

    def __len__(self) -> int:
        return len(self.v)


STILL_SPEED = 0.01      # m/s and rad/s: below both, the robot is standing still
STILL_TIME = 0.5        # s: a stop shorter than this is kept (it is part of a manoeuvre)
SATURATED = 0.98        # of the command limit
MARGIN = 0.2            # s: dropped on both sides of a saturated, estop or gap stretch


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of a bool array."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _grow(mask: np.ndarray, k: int) -> np.ndarray:
    if k <= 0 or not mask.any():
        return mask
    c = np.convolve(mask.astype(float), np.ones(2 * k + 1), mode="same")
    return c > 0.5


def skip_mask(s: Series, cmd_limit: float) -> tuple[np.ndarray, list[str]]:
    """Samples to drop and a note per reason: (bool (n,), notes)."""
    n, notes = len(s), []
    margin = int(round(MARGIN / s.dt))
    still = (np.abs(s.v) < STILL_SPEED) & (np.abs(s.omega) < STILL_SPEED)
    long_still = np.zeros(n, dtype=bool)
    for a, b in _runs(still):
        if (b - a) * s.dt >= STILL_TIME:
            long_still[a:b] = True
    sat = _grow((np.abs(s.u_left) >= SATURATED * cmd_limit) | (np.abs(s.u_right) >= SATURATED * cmd_limit),
                margin)
    estop = _grow(s.estop if s.estop is not None else np.zeros(n, dtype=bool), margin)
    gap = _grow(s.gap if s.gap is not None else np.zeros(n, dtype=bool), margin)
    bad = ~(np.isfinite(s.u_left) & np.isfinite(s.u_right) & np.isfinite(s.v) & np.isfinite(s.omega))
    unit = "V" if s.input_mode == "voltage" else "m/s"
    for mask, why in ((long_still, f"standstill (|v|, |w| < {STILL_SPEED} for >= {STILL_TIME} s)"),
                      (estop & ~long_still, "estop (the drive held at zero)"),
                      (sat & ~long_still, f"saturated command (|u| >= {SATURATED:g} x {cmd_limit:g} {unit})"),
                      (gap & ~long_still, "no fresh command (gap in track_cmd)"),
                      (bad, "missing samples")):
        if mask.any():
            notes.append(f"{s.name}: skipped {mask.sum() * s.dt:.1f} s of {n * s.dt:.1f} s: {why}, "
                         f"{len(_runs(mask))} stretch(es)")
    return long_still | sat | estop | gap | bad, notes


def cut_segments(series: list[Series], cmd_limit: float, *, seg_len: float = 5.0, min_len: float = 1.5,
                 hold_out_every: int = 4) -> tuple[list[Segment], list[str]]:
    """The usable segments of every run, and notes on what was skipped.

    Every ``hold_out_every``-th segment (counted over all runs, from the second) is held out.
    """
    segments, notes = [], []
    count = 0
    for s in series:
        skip, why = skip_mask(s, cmd_limit)
        notes.extend(why)
        L, lmin = int(round(seg_len / s.dt)), int(round(min_len / s.dt))
        short = 0.0
        for a, b in _runs(~skip):
            pieces = max(1, round((b - a) / L))
            bounds = np.linspace(a, b, pieces + 1).astype(int)
            for i, j in zip(bounds[:-1], bounds[1:]):
                if j - i < lmin:
                    short += (j - i) * s.dt
                    continue
                sl = slice(i, j)
                count += 1
                segments.append(Segment(
                    source=s.name, t0=float(s.t[i]), dt=s.dt, u_left=s.u_left[sl], u_right=s.u_right[sl],
                    v=s.v[sl], omega=s.omega[sl], vt_left=s.vt_left[sl], vt_right=s.vt_right[sl],
                    i_left=s.i_left[sl], i_right=s.i_right[sl],
                    held_out=hold_out_every > 1 and count % hold_out_every == 0))
        if short:
            notes.append(f"{s.name}: {short:.1f} s in stretches shorter than {min_len:g} s not used")
    return segments, notes
