"""The plant family a first-day robot may belong to, and a fitness over it with a step penalty.

A family (``config/tuning/first_day_family.yaml``) is a base plant preset and ranges of the
fields a robot nobody has identified yet may differ in: mass (J scaled with it), command delay,
driver lag, steering resistance, a weaker track, and the ground. :func:`members` draws plants
from it (its nominal and its slowest corner first, then seeded uniform draws); :func:`corners`
gives every corner of the box, on each ground, for the step check. :class:`FamilyFitness` is a
:class:`~.robust.RobustFitness` over members (each on its own ground) plus, per particle, a
:class:`StepPenalty` on the v and omega steps' overshoot and ringing over the members: a separate,
non-negative term added after the tracking fitness is combined.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from ..core.params import ParameterError, load_yaml, validate
from ..core.plant import PlantParams, load_plant_params
from ..core.resources import config_path
from ..core.terrain import TerrainParams, load_terrain_params
from .robust import RobustFitness
from .step_response import CHANNEL_STEPS, STEP_TIME, simulate_steps, step_metrics

#: The seed of the members a family fitness tunes on (the step check draws its own, apart).
TRAINING_SEED = 1
#: The members every draw starts with (:func:`members`).
FIXED_MEMBERS = ("nominal", "slowest corner", "liveliest corner")
RANGES = ("mass", "delay_steps", "tau", "mu_scale", "weaker_track")
FIELDS = ("base",) + RANGES + ("terrain",)


@dataclasses.dataclass(frozen=True)
class Family:
    """A base plant and the ranges its members vary over (see the module doc)."""

    name: str
    base_name: str
    base: PlantParams
    ranges: dict            # field of RANGES -> (low, high)
    terrains: tuple         # preset names

    def member(self, mass: float, delay_steps: int, tau: float, mu_scale: float, weaker_track: float,
               weaker: str = "left") -> PlantParams:
        b = self.base
        drive = {"drive_left": b.drive_left, "drive_right": b.drive_right}
        drive[f"drive_{weaker}"] = weaker_track
        return validate(PlantParams, dict(m=float(mass), J=b.J * float(mass) / b.m, delay_steps=int(delay_steps),
                                          tau=float(tau), mu=b.mu * float(mu_scale), **drive),
                        where=f"plant family '{self.name}' member", base=b)


def family_path(name: str | FilePath) -> FilePath:
    path = FilePath(name)
    if path.suffix.lower() in (".yaml", ".yml"):
        return path
    return config_path("tuning", f"{name}_family.yaml")


def load_family(name: str | FilePath = "first_day") -> Family:
    """A family by name (``config/tuning/<name>_family.yaml``) or YAML file; bad files are refused
    naming the field."""
    path = family_path(name)
    if not path.is_file():
        raise ParameterError(f"plant family '{name}' not found ({path})")
    data = load_yaml(path) or {}
    where = str(path)
    unknown, missing = sorted(set(data) - set(FIELDS)), [f for f in FIELDS if f not in data]
    if unknown or missing:
        raise ParameterError(f"{where}: " + "; ".join(
            ([f"unknown field(s) {unknown}"] if unknown else []) + ([f"missing {missing}"] if missing else [])))
    ranges = {}
    for key in RANGES:
        value = data[key]
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                or not 0 < value[0] <= value[1]):
            raise ParameterError(f"{where}: '{key}' must be [low, high] with 0 < low <= high, got {value!r}")
        ranges[key] = (float(value[0]), float(value[1]))
    if ranges["delay_steps"] != tuple(float(int(v)) for v in ranges["delay_steps"]):
        raise ParameterError(f"{where}: 'delay_steps' must be whole periods, got {data['delay_steps']!r}")
    terrains = data["terrain"]
    if isinstance(terrains, str) or not isinstance(terrains, (list, tuple)) or not terrains:
        raise ParameterError(f"{where}: 'terrain' must be a list of terrain presets, got {terrains!r}")
    for t in terrains:
        load_terrain_params(t)            # refuses an unknown preset, naming it
    family = Family(path.stem.removesuffix("_family"), str(data["base"]), load_plant_params(data["base"]),
                    ranges, tuple(str(t) for t in terrains))
    for corner in itertools.product(*(ranges[k] for k in RANGES)):
        family.member(*corner)            # a corner outside PlantParams' limits is refused here
    return family


def _label(values: dict, weaker: str, terrain: str) -> str:
    return (f"m {values['mass']:.0f} kg, delay {values['delay_steps']}, tau {1e3 * values['tau']:.0f} ms, "
            f"mu x{values['mu_scale']:.2f}, {weaker} track {values['weaker_track']:.2f}, {terrain}")


def members(family: Family, samples: int, seed: int = 1) -> list[tuple[str, PlantParams, str]]:
    """``samples`` (>= 3) members as (label, plant, terrain preset): the nominal (the base on the
    first ground); the slowest corner (heaviest, longest delay and lag, stiffest to turn, weakest
    track, on the last ground); the liveliest corner with the longest delay (lightest, shortest
    lag, easiest to turn, even tracks, on the last ground: the most gain per volt behind the most
    delay, where the omega loop rings first); then uniform draws (whole delays; the weaker side
    and the ground drawn too) from ``seed``."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < len(FIXED_MEMBERS):
        raise ParameterError(f"family samples must be an integer >= {len(FIXED_MEMBERS)} (nominal, "
                             f"slowest and liveliest corners, draws), got {samples!r}")
    b, r = family.base, family.ranges
    nominal = dict(mass=b.m, delay_steps=b.delay_steps, tau=b.tau, mu_scale=1.0,
                   weaker_track=min(b.drive_left, b.drive_right))
    slowest = dict(mass=r["mass"][1], delay_steps=int(r["delay_steps"][1]), tau=r["tau"][1],
                   mu_scale=r["mu_scale"][1], weaker_track=r["weaker_track"][0])
    liveliest = dict(mass=r["mass"][0], delay_steps=int(r["delay_steps"][1]), tau=r["tau"][0],
                     mu_scale=r["mu_scale"][0], weaker_track=r["weaker_track"][1])
    chosen = [(nominal, "left", family.terrains[0]), (slowest, "left", family.terrains[-1]),
              (liveliest, "left", family.terrains[-1])]
    rng = np.random.default_rng(seed)
    for _ in range(samples - len(FIXED_MEMBERS)):
        values = {k: float(rng.uniform(*r[k])) for k in RANGES}
        values["delay_steps"] = int(rng.integers(int(r["delay_steps"][0]), int(r["delay_steps"][1]) + 1))
        side = ("left", "right")[int(rng.integers(2))]
        chosen.append((values, side, family.terrains[int(rng.integers(len(family.terrains)))]))
    return [(_label(v, side, t), family.member(**v, weaker=side), t) for v, side, t in chosen]


def corners(family: Family) -> list[tuple[str, PlantParams, str]]:
    """Every corner of the box on every ground (the weaker track on the left), the nominal first."""
    out = [members(family, len(FIXED_MEMBERS))[0]]
    r = family.ranges
    for corner in itertools.product(*(r[k] for k in RANGES)):
        values = dict(zip(RANGES, corner))
        values["delay_steps"] = int(values["delay_steps"])
        for t in family.terrains:
            out.append((_label(values, "left", t), family.member(**values), t))
    return out


# ------------------------------------------------------------------------------- step penalty

@dataclasses.dataclass(frozen=True)
class StepLimits:
    """Where the step penalty starts and its weight (fitness units per unit share of the step)."""

    overshoot: float = 0.15    # below the 0.25 target: a margin for members not tuned on
    ringing: float = 0.05      # below the 0.10 target
    weight: float = 10.0


class StepPenalty:
    """Per particle: ``weight * max over members and steps of (excess overshoot + 2 excess
    ringing)``, zero for a particle whose every step is within the limits. Callable
    (P, D) -> (P,), picklable; a blown-up step counts as an overshoot of 10."""

    CAP = 10.0

    def __init__(self, space, plants: Sequence[tuple[PlantParams, TerrainParams]],
                 limits: StepLimits = StepLimits(), seed: int = 1, duration: float = STEP_TIME,
                 engine: str = "numpy"):
        self.space, self.plants, self.limits, self.seed, self.duration = space, tuple(plants), limits, seed, duration
        self.engine = engine

    def excess(self, X) -> np.ndarray:
        """(P,) the worst excess over the limits (shares of the step), before the weight."""
        X = np.asarray(X, dtype=float)
        lin, ang = self.space.arrays(X)
        worst = np.zeros(len(X))
        lim = self.limits
        for plant, ground in self.plants:
            for channel, amplitude in CHANNEL_STEPS.items():
                t, y = simulate_steps(plant, lin, ang, channel, amplitude, terrain=ground, seed=self.seed,
                                      duration=self.duration, shape=len(X), engine=self.engine)
                m = step_metrics(t, y, amplitude)
                over = np.minimum(m.overshoot, self.CAP)
                ring = np.minimum(m.ringing, self.CAP)
                worst = np.maximum(worst, np.maximum(over - lim.overshoot, 0.0)
                                   + 2.0 * np.maximum(ring - lim.ringing, 0.0))
        return worst

    def __call__(self, X) -> np.ndarray:
        return self.limits.weight * self.excess(X)


class FamilyFitness(RobustFitness):
    """The tracking fitness over the members (mean or worst), plus the step penalty if any."""

    def __init__(self, fitnesses, labels, combine: str = "mean", step_penalty: StepPenalty | None = None,
                 family: str = ""):
        super().__init__(fitnesses, labels, combine)
        self.step_penalty, self.family = step_penalty, family
        if step_penalty is not None:
            self.penalty = self.penalty + step_penalty.limits.weight * StepPenalty.CAP * 3.0

    def terms(self) -> list:
        """The plants' (plant, seed) terms, then the step penalty's (a pool runs it as a task)."""
        return super().terms() + ([self.step_penalty] if self.step_penalty is not None else [])

    def term_groups(self) -> list[list[int]]:
        """The members' groups, then the step penalty alone (it is not a path run)."""
        groups = super().term_groups()
        return groups + ([[len(super().terms())]] if self.step_penalty is not None else [])

    def run_terms(self, group, X, stop=None) -> list[np.ndarray]:
        if self.step_penalty is not None and list(group) == [len(super().terms())]:
            return [self.step_penalty(X)]
        return super().run_terms(group, X, stop=stop)

    def combine(self, parts) -> np.ndarray:
        n = len(super().terms())
        out = super().combine(parts[:n])
        return out + parts[n] if self.step_penalty is not None else out

    def describe(self) -> str:
        text = f"family '{self.family}': " + super().describe()
        if self.step_penalty is not None:
            lim = self.step_penalty.limits
            text += (f"; + step penalty {lim.weight:g} x max over the members' v {CHANNEL_STEPS['linear']:g} m/s "
                     f"and omega {CHANNEL_STEPS['angular']:g} rad/s steps of (overshoot - {lim.overshoot:g})+ "
                     f"+ 2 (second peak - {lim.ringing:g})+")
        return text


def family_fitness(path_arg, space, family: Family, samples: int, seed: int = TRAINING_SEED, *, terrain_seeds=(1,),
                   horizon="auto", weights=None, engine="auto", combine: str = "mean",
                   sensors="default", limits: StepLimits | None = StepLimits()) -> FamilyFitness:
    """A :class:`FamilyFitness` over ``members(family, samples, seed)``; ``limits`` None: no
    step penalty."""
    from ..core import simulate
    from .fitness import GainFitness

    chosen = members(family, samples, seed)
    fitnesses = [GainFitness(simulate.make_scenario(path_arg, plant=p, terrain=t, sensors=sensors), space,
                             seeds=terrain_seeds, horizon=horizon, weights=weights, engine=engine)
                 for _, p, t in chosen]
    penalty = None if limits is None else StepPenalty(
        space, [(p, load_terrain_params(t)) for _, p, t in chosen], limits, engine=fitnesses[0].engine)
    return FamilyFitness(fitnesses, [label for label, _, _ in chosen], combine, penalty, family.name)
