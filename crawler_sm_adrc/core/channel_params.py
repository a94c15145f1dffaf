"""The SM-ADRC's parameter sets: :class:`ChannelGains` (one channel's gains, the paper's Table 3
defaults) and :class:`ControllerConfig` (timing, observer integration and limits shared by both
channels), with the validation of batched gains that :class:`~.channel.Channel` and
:class:`~.smadrc.VelocityController` accept."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from . import params
from .params import ParameterError, positive, spec


def _check_fields(instance) -> None:
    """Range-check every field of a parameter dataclass, also when built directly (not via
    params.validate), so a bad gain can never reach the equations."""
    problems = []
    for f in dataclasses.fields(instance):
        _, problem = params.check_field(f, getattr(instance, f.name))
        if problem:
            problems.append(f"'{f.name}' {problem}")
    if problems:
        raise ParameterError(f"{type(instance).__name__}: " + "; ".join(problems))


@dataclass(frozen=True)
class ChannelGains:
    """Gains of one SM-ADRC channel. Defaults: the paper's pre-optimisation values (Table 3)."""

    k1: float = positive(120.0, unit="1/s^2·(unit)", doc="NLSEF gain on the sliding surface S (eq. 34)")
    k2: float = positive(80.0, doc="NLSEF gain on the estimated error y_d - z1 (eq. 34)")
    k3: float = positive(50.0, doc="NLSEF gain on the estimated rate error dy_d/dt - z2 (eq. 34); "
                                   "unused with eso_order 2")
    b0: float = positive(20.0, doc="control gain estimate: u = (u0 - z3) / b0 (eq. 35)")
    beta1: float = positive(100.0, unit="1/s", doc="NLESO gain on e1 (eq. 30)")
    beta2: float = positive(450.0, unit="1/s^2", doc="NLESO gain on fal(e1, alpha1) (eq. 30)")
    beta3: float = positive(3000.0, unit="1/s^3", doc="NLESO gain on fal(e1, alpha2) (eq. 30); "
                                                      "unused with eso_order 2")
    c_s: float = positive(0.5, unit="(unit)^(1-gamma)/s",
                          doc="sliding surface integral gain (the paper's b1 in eq. 25)")
    gamma: float = spec(0.5, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                        doc="sliding surface exponent, 0 < gamma < 1 (the paper's b2, eq. 25)")
    alpha1: float = spec(0.5, lo=0.0, hi=1.0, lo_open=True,
                         doc="fal exponent on the NLESO's second state (paper prints '5': it is 0.5)")
    alpha2: float = spec(0.25, lo=0.0, hi=1.0, lo_open=True, doc="fal exponent on the NLESO's third state")
    delta: float = positive(0.1, doc="linear-region half width of fal/sfal (eq. 31-33)")
    a3: float = positive(0.75, doc="sfal exponent on S (eq. 34)")
    a4: float = positive(1.25, doc="sfal exponent on the estimated error (eq. 34)")
    a5: float = positive(1.5, doc="sfal exponent on the estimated rate error (eq. 34)")
    eps0: float = positive(1.0, doc="smooth-sign width (eq. 32); 1 is the paper's printed form, "
                                    "which has no width")

    def __post_init__(self):
        _check_fields(self)
        if self.alpha2 > self.alpha1:  # Han's ESO: the higher state gets the stronger nonlinearity
            raise ParameterError(f"ChannelGains: 'alpha2' ({self.alpha2}) must not exceed "
                                 f"'alpha1' ({self.alpha1})")


GAIN_NAMES = tuple(f.name for f in dataclasses.fields(ChannelGains))


@dataclass(frozen=True)
class ControllerConfig:
    """Timing, observer integration and output limits, shared by both channels."""

    dt: float = positive(0.01, unit="s", hi=1.0, doc="control period (the paper's loop ran at 100 Hz)")
    observer_substeps: int = spec(4, lo=1, hi=1000,
                                  doc="minimum NLESO Euler sub-steps per period; more are taken "
                                      "automatically so that beta1 * dt / substeps <= 1")
    eso_order: int = spec(2, choices=(2, 3), doc="3: Han's third-order NLESO (loop treated as second "
                                                 "order); 2: second-order ESO, first-order loop")
    u_max: float = positive(24.0, unit="V", hi=48.0,
                            doc="per-track voltage limit in voltage mode: 11 V holds the top speed "
                                "of 1.2 m/s, 24 V leaves 2x for acceleration and steering while a "
                                "runaway is capped near 2.5 m/s (the 48 V battery allows 5 m/s)")
    output_mode: str = spec("voltage", choices=("voltage", "speed"),
                            doc="'voltage': track commands in V; 'speed': in m/s (b0 then in m/s^2 per m/s)")
    speed_max: float = positive(1.2, unit="m/s", doc="per-track limit in speed mode")
    ref_tau: float = spec(0.03, unit="s", lo=0.0, hi=1.0,
                          doc="time constant of the reference prefilter (ADRC's tracking "
                              "differentiator in first-order form; not in the paper): the "
                              "reference's rate comes from the filter, not from a finite "
                              "difference of a stepping cmd_vel; 0 = off (the paper)")

    def __post_init__(self):
        _check_fields(self)

    @property
    def limit(self) -> float:
        """The per-track command limit in the output's unit."""
        return self.u_max if self.output_mode == "voltage" else self.speed_max


def stack_gains(gains: Sequence[ChannelGains]) -> dict[str, np.ndarray]:
    """[ChannelGains, ...] -> {field: array (N,)}, the batched form a Channel accepts."""
    if not gains or not all(isinstance(g, ChannelGains) for g in gains):
        raise ValueError("stack_gains needs a non-empty sequence of ChannelGains")
    return {name: np.array([getattr(g, name) for g in gains], dtype=float) for name in GAIN_NAMES}


class ValidatedGains(dict):
    """Gain arrays already validated by :func:`validated_gains` (a stacked channel's halves)."""


def validated_gains(gains, shape) -> dict:
    """Validated gains as floats (shape None) or arrays of ``shape``; names every bad field."""
    if isinstance(gains, ValidatedGains):
        return gains
    if gains is None:
        gains = ChannelGains()
    if isinstance(gains, ChannelGains):
        values = params.as_dict(gains)
        return values if shape is None else {k: np.full(shape, v) for k, v in values.items()}
    if not isinstance(gains, Mapping):
        raise ParameterError(f"ChannelGains: expected a ChannelGains or a mapping, got {type(gains).__name__}")
    if shape is None:
        if any(isinstance(v, np.ndarray) and v.ndim > 0 for v in gains.values()):
            raise ValueError("array gains need a batched channel: pass shape=(N,)")
        return params.as_dict(params.validate(ChannelGains, gains, where="ChannelGains"))
    unknown = [k for k in gains if k not in GAIN_NAMES]
    if unknown:
        raise ParameterError(f"ChannelGains: unknown parameter(s) {unknown}")
    base = params.as_dict(ChannelGains())
    arrays = {}
    for name in GAIN_NAMES:
        try:
            arrays[name] = np.broadcast_to(np.asarray(gains.get(name, base[name]), dtype=float),
                                           shape).copy()
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"ChannelGains: '{name}' must be numbers broadcastable to "
                                 f"{shape}: {exc}") from exc
    problems = []
    for i in range(shape[0]):  # one validation path: every particle is a ChannelGains
        try:
            ChannelGains(**{k: float(v[i]) for k, v in arrays.items()})
        except ParameterError as exc:
            problems.append(f"particle {i}: {str(exc).removeprefix('ChannelGains: ')}")
    if problems:
        more = f" (and {len(problems) - 5} more particles)" if len(problems) > 5 else ""
        raise ParameterError("ChannelGains: " + "; ".join(problems[:5]) + more)
    return ValidatedGains(arrays)
