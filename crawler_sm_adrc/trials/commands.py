"""What the track commands did: saturation and total variation, beside the tracking tables.

A set of gains can track well while its commands sit at the limit or chatter; the errors alone
hide that (only the tracks figure shows it). Per track, over the same window as the tracking
metrics (start to goal):

- **saturation**: the share of the time the command is at the limit (|u| >= limit, within a
  part per million), each sample held until the next one;
- **total variation** ``TV = sum |u[k+1] - u[k]|`` (the fitness's control term), and TV per
  second, which compares runs of different lengths.

Used by crawler_report (bags) and crawler_demo (simulated runs).
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

import numpy as np

from crawler_sm_adrc.core import metrics

#: |u| at or above limit * (1 - AT_LIMIT) counts as at the limit (the clamp returns the limit
#: itself; a float round trip through a message keeps it within this).
AT_LIMIT = 1e-6
TRACKS = ("left", "right")


@dataclasses.dataclass(frozen=True)
class CommandStats:
    """Saturation share (0..1) and total variation of each track's command over a window."""

    limit: float
    unit: str
    saturated: dict          # track -> share of the time at the limit
    tv: dict                 # track -> total variation (unit)
    duration: float          # s
    samples: int

    def tv_rate(self, track: str) -> float:
        return self.tv[track] / self.duration if self.duration > 0.0 else 0.0


def command_stats(t, u_left, u_right, limit: float, unit: str = "V", t_start: float | None = None,
                  t_end: float | None = None) -> CommandStats | None:
    """The statistics of the samples with ``t_start <= t <= t_end`` (None: no bound); None when
    fewer than two samples fall in the window. ValueError for a limit that is not > 0."""
    if not (np.isfinite(limit) and limit > 0.0):
        raise ValueError(f"command limit must be a finite number > 0, got {limit!r}")
    t = np.asarray(t, dtype=float)
    u = {"left": np.asarray(u_left, dtype=float), "right": np.asarray(u_right, dtype=float)}
    for k, v in u.items():
        if v.shape != t.shape:
            raise ValueError(f"u_{k} has {v.size} samples, t has {t.size}")
    keep = np.isfinite(t)
    if t_start is not None:
        keep &= t >= t_start
    if t_end is not None:
        keep &= t <= t_end
    t = t[keep]
    if len(t) < 2:
        return None
    order = np.argsort(t, kind="stable")
    t = t[order]
    held = np.diff(t)                      # each sample lasts until the next
    duration = float(t[-1] - t[0])
    saturated, tv = {}, {}
    for k in TRACKS:
        v = u[k][keep][order]
        at = np.abs(v[:-1]) >= limit * (1.0 - AT_LIMIT)
        saturated[k] = float(held[at].sum() / duration) if duration > 0.0 else float(at.mean())
        tv[k] = float(np.nansum(np.abs(np.diff(v))))
    return CommandStats(limit=float(limit), unit=unit, saturated=saturated, tv=tv,
                        duration=duration, samples=int(len(t)))


HEAD = ("Run", "limit", "at limit left (%)", "at limit right (%)", "TV left", "TV right",
        "TV/s left", "TV/s right")


def format_table(rows: Iterable[tuple[str, CommandStats | str | None]]) -> str:
    """Markdown: one row per run (a string or None: the reason there are no numbers)."""
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "|".join("---" for _ in HEAD) + "|"]
    for name, s in rows:
        if not isinstance(s, CommandStats):
            lines.append("| " + " | ".join([name, s or "no track commands"] + [""] * (len(HEAD) - 2)) + " |")
            continue
        cells = [f"±{s.limit:g} {s.unit}",
                 *(f"{100.0 * s.saturated[k]:.1f}" for k in TRACKS),
                 *(f"{s.tv[k]:.1f} {s.unit}" for k in TRACKS),
                 *(f"{s.tv_rate(k):.2f} {s.unit}/s" for k in TRACKS)]
        lines.append("| " + " | ".join([name] + cells) + " |")
    return "\n".join(lines) + "\n"


CSV_HEAD = ("run", "limit", "unit", "saturated_left_share", "saturated_right_share", "tv_left",
            "tv_right", "tv_left_per_s", "tv_right_per_s", "duration_s", "samples")


def csv_rows(rows: Iterable[tuple[str, CommandStats | str | None]]) -> list[list[str]]:
    out = []
    for name, s in rows:
        if not isinstance(s, CommandStats):
            out.append([name] + [""] * (len(CSV_HEAD) - 1))
            continue
        out.append([name, metrics.csv_number(s.limit), s.unit]
                   + [metrics.csv_number(s.saturated[k]) for k in TRACKS]
                   + [metrics.csv_number(s.tv[k]) for k in TRACKS]
                   + [metrics.csv_number(s.tv_rate(k)) for k in TRACKS]
                   + [metrics.csv_number(s.duration), str(s.samples)])
    return out
