"""An identified plant checked against what the robot did: the recorded trial replayed in simulation.

A good held-out fit says the model reproduces the speeds under the recorded commands, open
loop. Gains are tuned on the closed loop, which also depends on what the fit does not see (how
the ground fights the robot, the delay's jitter, the controller's answer to all of it). So
before a retune on the model is trusted: :func:`validate` replays the recorded trial (the gains
controller_node ran with, from the bag's /parameter_events; the path on the bag's ``path``
topic; the recorded start pose: its offset from the path and its heading) on the identified
plant in the core simulator (core/simulate.py) over a few terrain seeds, and compares what the
simulation predicts with what was recorded (trials/analysis.py):

- the lateral error after first convergence (from the first sample within 5 cm), mean and max;
- the track commands: their RMS (V), the share at saturation (≥ 98 % of ``u_max``, either
  track) and their total variation per second (|Δu_v| + |Δu_ω| summed, V/s: the chatter).

Each over the same window: from the first pose to the robot's own goal (guidance_node's "goal
reached" in the bag's /diagnostics; the replay's guidance latch on its measured pose), so time
parked at the end counts on neither side. A statistic
is consistent when the recorded value is within its tolerance of the predicted mean
(:class:`Tolerance`); the model is consistent when all are.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from ..core.kinematics import channel_commands

#: The statistics compared, with their units for the report.
STATS = {"conv_mean_lateral": "cm", "conv_max_lateral": "cm", "command_rms": "V",
         "saturation": "%", "command_tv": "V/s"}
LABELS = {"conv_mean_lateral": "lateral error after convergence, mean",
          "conv_max_lateral": "lateral error after convergence, max",
          "command_rms": "track command RMS", "saturation": "commands at saturation",
          "command_tv": "command total variation per second"}
CONVERGED = 0.05   # m: converged from the first sample within this (core/metrics.py's default)
SATURATED = 0.98   # of u_max: a command counts as saturated (as crawler_identify skips them)


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """How far the recorded value may be from the predicted mean (relative unless said).

    The lateral error after convergence is the ground and sensor noise on the gains' margin,
    and the trial ran on one ground where the replay runs on the model's: ±30 % on its mean
    (the replays' own spread over terrain seeds is about ±10 %), ±50 % or 2 cm on its max. The
    commands are the controller's answer to the plant: ±15 % RMS, ±10 points at saturation,
    ±30 % total variation (sensor noise passes into it)."""

    conv_mean_lateral: float = 0.3
    conv_max_lateral: float = 0.5
    conv_max_floor: float = 0.02      # m
    command_rms: float = 0.15
    saturation: float = 0.10          # absolute share
    command_tv: float = 0.3


@dataclasses.dataclass
class Validation:
    """The recorded trial against its replay on the identified plant."""

    bag: str
    preset: str
    recorded: dict[str, float]
    predicted: dict[str, float]              # mean over the seeds
    spread: dict[str, tuple[float, float]]   # min, max over the seeds
    within: dict[str, bool]
    seeds: list[int]
    start: tuple[float, float]               # offset (m, left > 0) and heading (rad) from the path
    notes: list[str]

    @property
    def consistent(self) -> bool:
        return all(self.within.values())

    def line(self) -> str:
        """One line for the console."""
        bad = [k for k, ok in self.within.items() if not ok]
        shown = ", ".join(f"{_short(k)} {_fmt(k, self.recorded[k])} vs {_fmt(k, self.predicted[k])}"
                          for k in STATS)
        head = ("the identified plant reproduces the recorded trial" if not bad else
                "the identified plant does NOT reproduce the recorded trial (" + ", ".join(map(_short, bad)) + ")")
        return f"{head}: recorded vs predicted {shown}"

    def markdown(self) -> list[str]:
        lines = ["## Validation: the recorded trial replayed on the identified plant", "",
                 f"Trial `{self.bag}` replayed on `{self.preset}` (core simulator, the gains controller_node "
                 f"ran with, the bag's path, the recorded start: {100 * self.start[0]:+.1f} cm off the path, "
                 f"heading {math.degrees(self.start[1]):+.1f}°), terrain seeds {self.seeds}. Window: first "
                 "pose to the robot's own goal (guidance_node's 'goal reached'; the replay's latch). "
                 "Tolerances: identify/validate.py `Tolerance`.", "",
                 "| statistic | recorded | predicted (mean) | predicted range | within |", "|---|---|---|---|---|"]
        for k in STATS:
            lo, hi = self.spread[k]
            lines.append(f"| {LABELS[k]} ({STATS[k]}) | {_fmt(k, self.recorded[k])} | {_fmt(k, self.predicted[k])} | "
                         f"{_fmt(k, lo)} – {_fmt(k, hi)} | {'yes' if self.within[k] else 'NO'} |")
        lines += ["", ("**Consistent**: the model reproduces the closed loop; a retune on it may be judged on it."
                       if self.consistent else
                       "**Not consistent**: the model does not reproduce the closed loop the robot ran; a retune "
                       "on it is not to be trusted on the robot (keep the gains in use).")]
        lines += [f"- {n}" for n in self.notes]
        return lines


def _short(k: str) -> str:
    return {"conv_mean_lateral": "mean lateral", "conv_max_lateral": "max lateral", "command_rms": "command RMS",
            "saturation": "saturation", "command_tv": "command TV"}[k]


def _fmt(k: str, v: float) -> str:
    if not math.isfinite(v):
        return "n/a"
    if STATS[k] == "cm":
        return f"{100 * v:.2f}"
    if STATS[k] == "%":
        return f"{100 * v:.1f}"
    return f"{v:.3g}"


def command_stats(t, u_left, u_right, u_max: float) -> dict[str, float]:
    """RMS of both tracks' commands, their share at saturation, and the total variation of the
    body commands (eq. 10: u_v = (u_r + u_l)/2, u_ω = (u_r − u_l)/2) per second."""
    t, ul, ur = (np.asarray(a, dtype=float) for a in (t, u_left, u_right))
    if len(t) < 2:
        return dict(command_rms=math.nan, saturation=math.nan, command_tv=math.nan)
    uv, uw = channel_commands(ul, ur)
    tv = float(np.abs(np.diff(uv)).sum() + np.abs(np.diff(uw)).sum())
    duration = float(t[-1] - t[0])
    return dict(command_rms=float(np.sqrt(np.mean(0.5 * (ul ** 2 + ur ** 2)))),
                saturation=float(np.mean(np.maximum(np.abs(ul), np.abs(ur)) >= SATURATED * u_max)),
                command_tv=tv / duration if duration > 0 else math.nan)


def _loop_stats(t, lateral, cmd_t, u_left, u_right, u_max, t_end) -> dict[str, float]:
    t = np.asarray(t, dtype=float)
    lat = np.asarray(lateral, dtype=float)[t <= t_end]
    inside = np.flatnonzero(np.abs(lat) < CONVERGED)
    cmd_t = np.asarray(cmd_t, dtype=float)
    keep = (cmd_t >= t[0]) & (cmd_t <= t_end)
    out = command_stats(cmd_t[keep], np.asarray(u_left)[keep], np.asarray(u_right)[keep], u_max)
    if inside.size:
        after = np.abs(lat[inside[0]:])
        out.update(conv_mean_lateral=float(after.mean()), conv_max_lateral=float(after.max()))
    else:
        out.update(conv_mean_lateral=math.nan, conv_max_lateral=math.nan)
    return out


def bag_gains(run):
    """The (linear, angular) gains controller_node ran with, and where they were read: its
    linear.* / angular.* in the bag's /parameter_events (declared or set while recording), else
    the ``gains_file`` its /diagnostics name (relative: against the package share). None when
    the bag holds neither."""
    from ..core.gainfile import gains_from_parameters, load_gains_file
    from ..core.resources import resolve_parameter_file

    flat: dict[str, float] = {}
    for topic in run.bag.find("parameter_events"):
        for _, ev in run.bag.messages.get(topic, []):
            if ev.node.rstrip("/").rsplit("/", 1)[-1] != "controller_node":
                continue
            for p in list(ev.new_parameters) + list(ev.changed_parameters):
                if p.name.split(".", 1)[0] in ("linear", "angular") and int(p.value.type) == 3:
                    flat[p.name] = float(p.value.double_value)
    if flat:
        return gains_from_parameters(flat, where=f"{run.name}: controller_node's gains in /parameter_events"), \
            "the bag's /parameter_events"
    files = []
    for topic in run.bag.find("diagnostics"):
        for _, msg in run.bag.messages.get(topic, []):
            for status in msg.status:
                if status.name.rstrip("/").rsplit("/", 1)[-1] == "controller_node":
                    files += [kv.value for kv in status.values if kv.key == "gains_file" and kv.value]
    if not files:
        return None
    if len(set(files)) > 1:
        raise ValueError(f"{run.name}: controller_node changed gains_file during the trial "
                         f"({sorted(set(files))}): one trial, one set of gains")
    path = resolve_parameter_file(files[0])
    return load_gains_file(path), f"gains_file {files[0]} (the bag's /diagnostics)"


def recorded_start(path, x0: float, y0: float, theta0: float) -> tuple[float, float, list[str]]:
    """(offset left of the path's start, heading relative to its tangent, notes) of a first pose."""
    alpha = float(path.alpha[0])
    dx, dy = x0 - float(path.x[0]), y0 - float(path.y[0])
    along = math.cos(alpha) * dx + math.sin(alpha) * dy
    offset = -math.sin(alpha) * dx + math.cos(alpha) * dy
    heading = math.atan2(math.sin(theta0 - alpha), math.cos(theta0 - alpha))
    notes = []
    if abs(along) > 0.05:
        notes.append(f"the trial starts {along:+.2f} m along the path from its first point; the replay "
                     "starts at the first point, at the recorded offset and heading")
    return offset, heading, notes


def validate(trial_bag, preset, *, seeds: Sequence[int] = (1, 2, 3), terrain: str = "grass",
             namespace: str | None = None, gains=None, tolerance: Tolerance = Tolerance()) -> Validation:
    """Replay ``trial_bag`` (a closed-loop path-following trial) on ``preset`` and compare.
    ``gains``: a (linear, angular) pair or a gains file instead of the bag's."""
    from ..core import metrics, simulate
    from ..core.gainfile import load_gains_file
    from ..core.plant import load_plant_params
    from ..trials.analysis import analyse
    from .fit import IdentifyError

    run = analyse(trial_bag, namespace=namespace)
    if run.path is None or run.errors is None:
        raise IdentifyError(f"--validate {trial_bag}: the bag has no reference path: it is not a "
                            "path-following trial")
    if "u_left" not in run.tracks:
        raise IdentifyError(f"--validate {trial_bag}: the bag has no track_cmd")
    if gains is None:
        found = bag_gains(run)
        if found is None:
            raise IdentifyError(f"--validate {trial_bag}: the bag names no controller_node gains (neither "
                                "linear.*/angular.* in /parameter_events nor gains_file in /diagnostics: "
                                "record both, crawler_record's default preset)")
        gains, source = found
    elif not isinstance(gains, tuple):
        gains, source = load_gains_file(gains), str(gains)
    else:
        source = "given"
    plant = load_plant_params(preset)
    notes: list[str] = [f"gains: {source}"]
    goal = run.metrics.get("goal_time") if run.metrics else None
    t_end = float(run.t[0]) + float(goal) if goal is not None else float(run.t[-1])   # goal_time: from the first pose
    if goal is None:
        notes.append("the recorded trial never reached the goal (no 'goal reached' from guidance_node): "
                     "its window runs to the bag's end")
    recorded = _loop_stats(run.t, run.errors["lateral"], run.tracks["t_cmd"], run.tracks["u_left"],
                           run.tracks["u_right"], plant.u_max, t_end)
    offset, heading, start_notes = recorded_start(run.path, run.x[0], run.y[0], run.theta[0])
    notes += start_notes
    sc = simulate.make_scenario(run.path, plant=plant, terrain=terrain,
                                sim=dict(initial_offset=offset, initial_heading=heading))
    dt = sc.controller.dt
    per_seed = []
    # The pose the recorded errors are of: the truth in a SIL bag (ground_truth), else the measured one.
    pose = ("x", "y", "theta") if run.source.rsplit("/", 1)[-1] == "ground_truth" else \
        ("x_meas", "y_meas", "theta_meas")
    for s in seeds:
        r = simulate.run(sc, *gains, terrain_seed=s, sensor_seed=s)
        e = metrics.path_errors(run.path, r.t, *(r.series[k] for k in pose), params=sc.guidance)
        # the end of the window: the robot's own goal latch, as the recorded trial's (trials/analysis)
        end = float(r.goal_time) if r.goal_time is not None else float(r.t[-1])
        if r.goal_time is None:
            notes.append(f"replay on terrain seed {s} does not reach the goal")
        # a command acts in the period after it is computed: stamped at the period's end
        per_seed.append(_loop_stats(r.t, e.lateral, r.t + dt, r.series["u_left"], r.series["u_right"],
                                    plant.u_max, end))
    predicted = {k: float(np.nanmean([p[k] for p in per_seed])) for k in STATS}
    spread = {k: (float(np.nanmin([p[k] for p in per_seed])), float(np.nanmax([p[k] for p in per_seed])))
              for k in STATS}
    within = {}
    for k in STATS:
        a, b = recorded[k], predicted[k]
        if not (math.isfinite(a) and math.isfinite(b)):
            within[k] = False
        elif k == "saturation":
            within[k] = abs(a - b) <= tolerance.saturation
        elif k == "conv_max_lateral":
            within[k] = abs(a - b) <= max(tolerance.conv_max_lateral * b, tolerance.conv_max_floor)
        else:
            within[k] = abs(a - b) <= getattr(tolerance, k) * abs(b)
    return Validation(bag=str(trial_bag), preset=str(preset), recorded=recorded, predicted=predicted,
                      spread=spread, within=within, seeds=list(seeds), start=(offset, heading), notes=notes)


def append_to_report(report: FilePath, validation: Validation) -> None:
    """Add the validation section to an identification report."""
    report = FilePath(report)
    text = report.read_text() if report.exists() else ""
    report.write_text(text.rstrip("\n") + "\n\n" + "\n".join(validation.markdown()) + "\n")
