"""Does a retune beat the gains in use? One rule, on a model's widened plant set or on the robot.

A retune wins on the model it was tuned on; whether it wins on the robot depends on what the
model got wrong. :func:`compare` runs the retuned and the incumbent gains (the shipped ones, say)
on the same cases and :func:`judge` applies one rule (:class:`Criteria`) to the lateral error
after first convergence (core/metrics.py: from the first sample within 5 cm):

- no case worse by more than ``worse`` (5 %) in its mean;
- no case whose max is more than ``max_margin`` (1 cm) above the incumbent's;
- the mean over the cases at least ``gain`` (15 %) lower;
- every run of the retune finishes (no divergence) wherever the incumbent's does.

A case is one plant (its runs over the terrain seeds: the mean of their means, the largest of
their maxima) on the model, :func:`~crawler_sm_adrc.tuning.robust.widened_plants` of the
identified preset; on the robot (the field loop's check on the true plant) one terrain seed.
When the rule fails, the incumbent is kept: :func:`recommend` writes the incumbent's gains to the
recommendation file, says so in one line, and writes the retune aside.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path as FilePath
from typing import Mapping, Sequence

import numpy as np

from ..core.params import ParameterError


@dataclasses.dataclass(frozen=True)
class Criteria:
    """When a retune beats the incumbent (the field loop's targets)."""

    worse: float = 0.05        # no case's mean more than this fraction above the incumbent's
    max_margin: float = 0.01   # m: no case's max more than this above the incumbent's
    gain: float = 0.15         # the mean over the cases at least this fraction lower

    def __post_init__(self):
        for name in ("worse", "max_margin", "gain"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"criteria: {name} must be a finite number >= 0, got {value!r}")


@dataclasses.dataclass
class Verdict:
    """The rule applied: ``recommend`` and the one line that says why."""

    recommend: bool
    line: str
    reasons: list[str]          # the criteria that failed (empty when recommended)
    mean_change: float          # relative change of the mean over the cases
    worst_case: tuple[str, float]   # (label, relative change of its mean): the worst case
    max_excess: float           # m: the largest max above the incumbent's (negative: below)
    cases: int


#: The check's default size: the nominal, the widening's 6 edges and 6 widened draws, 2 grounds.
CHECK_PLANTS, CHECK_SEEDS = 13, 2


def run_rows(plant, gains_file, seeds: Sequence[int], path: str = "u", terrain: str = "grass",
             sensors: str = "default", latency: int = 0) -> list[dict]:
    """One row per terrain seed (the sensor seed alike) of ``gains_file`` on ``plant`` (a preset
    or PlantParams), core simulator: lateral error over the whole run and after convergence,
    mean and max (NaN when never within 5 cm), and whether it finished. ``latency``: the loop's
    command latency in periods (SimConfig.command_latency: 1 as the nodes run in real time)."""
    from ..core import simulate
    from ..core.gainfile import load_gains_file

    sc = simulate.make_scenario(path, plant=plant, terrain=terrain, sensors=sensors,
                                sim=dict(command_latency=latency))
    lin, ang = load_gains_file(gains_file)
    rows = []
    for s in seeds:
        r = simulate.run(sc, lin, ang, terrain_seed=s, sensor_seed=s)
        w, c = r.metrics["whole"], r.metrics["converged"]
        rows.append(dict(seed=s, mean_lateral=w["mean_lateral"], max_lateral=w["max_lateral"],
                         conv_mean_lateral=c["mean_lateral"] if c else float("nan"),
                         conv_max_lateral=c["max_lateral"] if c else float("nan"),
                         converge_time=r.metrics["converge_time"], done=bool(r.done)))
    return rows


def plant_case(label: str, rows: Sequence[dict]) -> dict:
    """A plant's runs as one case: the mean of their converged means, the largest converged max,
    finished only if every run finished (a run never within 5 cm: NaN, which fails the rule)."""
    mean = [r["conv_mean_lateral"] for r in rows]
    peak = [r["conv_max_lateral"] for r in rows]
    return dict(case=label, conv_mean_lateral=float(np.mean(mean)), conv_max_lateral=float(np.max(peak)),
                done=all(r["done"] for r in rows), runs=len(rows))


def seed_cases(rows: Sequence[dict]) -> list[dict]:
    """Runs on one plant as one case per terrain seed (the check on the robot)."""
    return [dict(case=f"seed {r['seed']}", conv_mean_lateral=r["conv_mean_lateral"],
                 conv_max_lateral=r["conv_max_lateral"], done=r["done"], runs=1) for r in rows]


def judge(retuned: Sequence[dict], incumbent: Sequence[dict], criteria: Criteria = Criteria(),
          *, where: str = "", incumbent_name: str = "the incumbent") -> Verdict:
    """:class:`Criteria` over paired cases (the same labels, in the same order)."""
    if not retuned or len(retuned) != len(incumbent):
        raise ValueError(f"judge: {len(retuned)} retuned cases against {len(incumbent)} of the incumbent")
    for a, b in zip(retuned, incumbent):
        if a["case"] != b["case"]:
            raise ValueError(f"judge: case '{a['case']}' paired with '{b['case']}'")
    a_mean = np.array([c["conv_mean_lateral"] for c in retuned], float)
    b_mean = np.array([c["conv_mean_lateral"] for c in incumbent], float)
    a_max = np.array([c["conv_max_lateral"] for c in retuned], float)
    b_max = np.array([c["conv_max_lateral"] for c in incumbent], float)
    with np.errstate(invalid="ignore", divide="ignore"):
        change = np.where(np.isfinite(a_mean), a_mean / b_mean - 1.0, np.inf)
    excess = np.where(np.isfinite(a_max), a_max - b_max, np.inf)
    both = np.isfinite(a_mean) & np.isfinite(b_mean)
    mean_change = float(a_mean[both].mean() / b_mean[both].mean() - 1.0) if both.all() else math.inf
    k = int(np.nanargmax(np.where(np.isnan(change), -np.inf, change)))
    worst = (retuned[k]["case"], float(change[k]))
    max_excess = float(np.nanmax(np.where(np.isnan(excess), -np.inf, excess)))
    reasons = []
    if mean_change > -criteria.gain:
        reasons.append(f"mean {_pct(mean_change)}, needs {_pct(-criteria.gain)}")
    if worst[1] > criteria.worse:
        reasons.append(f"{worst[0]} {_pct(worst[1])}, limit {_pct(criteria.worse)}")
    if max_excess > criteria.max_margin:
        reasons.append(f"max {_cm(max_excess)}, limit {_cm(criteria.max_margin)}")
    lost = [a["case"] for a, b in zip(retuned, incumbent) if b["done"] and not a["done"]]
    if lost:
        reasons.append(f"does not finish on {', '.join(lost[:3])}{' ...' if len(lost) > 3 else ''}")
    n = len(retuned)
    on = f" on {n} {where}" if where else f" on {n} cases"
    summary = (f"mean lateral error after convergence {_pct(mean_change)}, worst {worst[0]} {_pct(worst[1])}, "
               f"max {_cm(max_excess)}")
    if reasons:
        line = f"KEEPING {incumbent_name}: the retune does not beat it{on} ({'; '.join(reasons)})"
    else:
        line = f"the retune beats {incumbent_name}{on}: {summary}"
    return Verdict(recommend=not reasons, line=line, reasons=reasons, mean_change=mean_change,
                   worst_case=worst, max_excess=max_excess, cases=n)


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %" if math.isfinite(x) else "not converged"


def _cm(x: float) -> str:
    return f"{100 * x:+.2f} cm" if math.isfinite(x) else "not converged"


def check_seeds(count: int, avoid: Sequence[int], first: int = 51) -> list[int]:
    """``count`` terrain seeds from ``first`` up, none of ``avoid`` (the retune's own grounds)."""
    out, s = [], first
    while len(out) < count:
        if s not in avoid:
            out.append(s)
        s += 1
    return out


def compare(retuned, incumbent, plants: Sequence[tuple[str, object]], seeds: Sequence[int],
            criteria: Criteria = Criteria(), *, path: str = "u", terrain: str = "grass",
            sensors: str = "default", incumbent_name: str | None = None,
            where: str = "plants") -> tuple[Verdict, dict[str, list[dict]]]:
    """Both gain files on every (label, plant) over ``seeds``; the verdict and the cases
    ({'retuned': [...], 'incumbent': [...]}, one per plant, with their runs under 'rows')."""
    cases: dict[str, list[dict]] = {"retuned": [], "incumbent": []}
    for label, plant in plants:
        for key, file in (("retuned", retuned), ("incumbent", incumbent)):
            rows = run_rows(plant, file, seeds, path, terrain, sensors)
            cases[key].append({**plant_case(label, rows), "rows": rows})
    name = incumbent_name or str(incumbent)
    verdict = judge(cases["retuned"], cases["incumbent"], criteria,
                    where=f"{where} x {len(seeds)} terrain seeds", incumbent_name=name)
    return verdict, cases


def check_against(retuned, incumbent, preset: str, *, tuned_seeds: Sequence[int] = (), seed: int = 1,
                  plants: int = CHECK_PLANTS, seeds: int = CHECK_SEEDS, criteria: Criteria = Criteria(),
                  path: str = "u", terrain: str = "grass", sensors: str = "default"):
    """:func:`compare` on ``plants`` widened plants of ``preset``
    (:func:`~crawler_sm_adrc.tuning.robust.widened_plants`, drawn with ``seed``) over ``seeds``
    terrain seeds none of which the retune was tuned on (``tuned_seeds``)."""
    from .robust import widened_plants

    plant_list = widened_plants(preset, plants, seed)
    return compare(retuned, incumbent, plant_list, check_seeds(seeds, tuned_seeds), criteria, path=path,
                   terrain=terrain, sensors=sensors, incumbent_name=str(incumbent),
                   where=f"widened plants of {FilePath(str(preset)).name}")


def aside_file(output: FilePath) -> FilePath:
    """Where a retune that was not recommended is written: beside the recommendation."""
    output = FilePath(output)
    return output.with_name(output.stem + "_retune_not_better" + output.suffix)


def recommend(verdict: Verdict, retuned: FilePath, incumbent, output: FilePath,
              aside: FilePath | None = None) -> FilePath:
    """Write the recommendation to ``output``: the retune when the verdict recommends it (copied
    there from ``retuned`` unless it is already), else the incumbent's gains under a header
    that says why, with the retune at ``aside`` (default :func:`aside_file`; copied there
    unless it is already). Returns where the retune is."""
    from ..core.gainfile import load_gains_file, write_gains_file

    retuned, output = FilePath(retuned), FilePath(output)
    if verdict.recommend:
        if retuned.resolve() != output.resolve():
            shutil.copyfile(retuned, output)
        return output
    aside = FilePath(aside) if aside is not None else aside_file(output)
    if retuned.resolve() != aside.resolve():
        shutil.copyfile(retuned, aside)
    linear, angular = load_gains_file(incumbent)
    write_gains_file(output, linear, angular, header="\n".join([
        f"NOT a retune: the gains of {incumbent}, kept.", verdict.line,
        f"The retune that lost is {aside.name}."]))
    return aside


def case_table(cases: Mapping[str, Sequence[dict]]) -> list[str]:
    """Markdown rows: each case's converged mean and max, retune against incumbent."""
    lines = ["| case | incumbent mean | retune mean | change | incumbent max | retune max |",
             "|---|---|---|---|---|---|"]
    for a, b in zip(cases["retuned"], cases["incumbent"]):
        ch = a["conv_mean_lateral"] / b["conv_mean_lateral"] - 1.0
        lines.append(f"| {a['case']} | {100 * b['conv_mean_lateral']:.3f} | {100 * a['conv_mean_lateral']:.3f} | "
                     f"{_pct(ch)} | {100 * b['conv_max_lateral']:.2f} | {100 * a['conv_max_lateral']:.2f} |")
    return lines
