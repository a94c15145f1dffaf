"""The stand-in robot's parameters (docs/standin.md gives each equation they enter)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..core.params import load_yaml, positive, spec, validate
from ..core.terrain import preset_path

MODEL = "standin"


@dataclasses.dataclass(frozen=True)
class StandinParams:
    """One stand-in robot: armature motors, sprocket-and-track masses, shear-law traction."""

    model: str = spec(MODEL, choices=(MODEL,), doc="marks a stand-in preset (config/standin/)")
    # body
    m: float = positive(105.0, unit="kg", doc="body mass, tracks included (S5)")
    Jz: float = positive(5.2, unit="kg*m^2", doc="yaw moment of inertia (S7)")
    b: float = positive(0.5, unit="m", doc="track gauge, centre to centre; d = b/2")
    L: float = positive(0.7, unit="m", doc="track-ground contact length (S3, S8)")
    g: float = positive(9.81, unit="m/s^2", doc="gravity")
    # motors and drivers
    u_bus: float = positive(48.0, unit="V", doc="bus voltage: bound on each driver's output")
    R_a: float = positive(0.2, unit="ohm", doc="armature resistance (S1)")
    L_a: float = positive(5e-4, unit="H", doc="armature inductance (S1)")
    k_t: float = positive(0.12, unit="N*m/A", doc="motor torque constant (S2)")
    k_e: float = positive(0.0286, unit="V*s/rad", doc="motor back-EMF constant (S1)")
    i_max: float = positive(39.0, unit="A", doc="driver current limit: |i| never exceeds it (S1)")
    gear: float = positive(30.0, doc="gear ratio motor : sprocket")
    eta: float = spec(0.89, lo=0.0, lo_open=True, hi=1.0, doc="gearbox efficiency (S2)")
    r: float = positive(0.09, unit="m", doc="sprocket pitch radius")
    J_rotor: float = spec(5e-5, unit="kg*m^2", lo=0.0, doc="rotor inertia at the motor shaft (S2)")
    m_track: float = positive(8.0, unit="kg", doc="moving mass of one track and its sprocket (S2)")
    c_track: float = spec(15.0, unit="N*s/m", lo=0.0, doc="viscous loss inside one track (S2)")
    torque_left: float = spec(1.0, lo=0.0, lo_open=True, hi=2.0, doc="left motor's torque per "
                              "amp relative to k_t (a weak motor, a worn gearbox) (S2)")
    torque_right: float = spec(1.0, lo=0.0, lo_open=True, hi=2.0, doc="right motor's, as "
                               "torque_left")
    tau_driver: float = spec(0.02, unit="s", lo=0.0, doc="driver lag: first order on the "
                             "commanded voltage (S0)")
    delay_periods: int = spec(1, lo=0, hi=100, doc="control periods a command waits at least "
                              "before the driver takes it (S0)")
    delay_jitter: float = spec(0.3, lo=0.0, hi=1.0, doc="chance that a command waits one period "
                               "more (S0)")
    # traction (Janosi-Hanamoto shear law, S3)
    mu_traction: float = positive(0.8, doc="peak traction per unit normal load")
    shear_K: float = positive(0.025, unit="m", doc="shear deformation modulus of the ground")
    v_slip: float = positive(0.05, unit="m/s", doc="speed scale of the slip ratio near standstill")
    # resistance (S4, S6, S8)
    f_roll: float = spec(0.045, lo=0.0, hi=1.0, doc="Coulomb rolling resistance per unit normal "
                         "load, per track")
    c_roll: float = spec(20.0, unit="N*s/m", lo=0.0, doc="viscous rolling resistance of the body")
    track_drag_left: float = spec(1.0, lo=0.0, hi=3.0, doc="left track's rolling resistance "
                                  "relative to f_roll (a tighter track)")
    track_drag_right: float = spec(1.0, lo=0.0, hi=3.0, doc="right track's, as track_drag_left")
    mu_lateral: float = spec(0.6, lo=0.0, hi=2.0, doc="Coulomb lateral friction per unit normal "
                             "load: side slip and the steering moment mu m g L / 4")
    c_turn: float = spec(5.0, unit="N*m*s/rad", lo=0.0, doc="viscous steering resistance")
    c_lateral: float = spec(50.0, unit="N*s/m", lo=0.0, doc="viscous side-slip resistance")
    v_coulomb: float = positive(0.01, unit="m/s", doc="speed scale of the smooth Coulomb sign "
                                "(tanh) of the sliding speeds")
    soft_resist: float = spec(0.3, lo=0.0, hi=0.9, doc="relative rise of every resistance per "
                              "unit ground softness (the terrain's seeded field, S9)")
    soft_traction: float = spec(0.2, lo=0.0, hi=0.9, doc="relative loss of peak traction per "
                                "unit ground softness (S9)")
    # numerics
    substeps: int = spec(5, lo=1, hi=1000, doc="linearly implicit Euler steps per control period")
    seed: int = spec(0, lo=0, doc="seed of the delay jitter (the same seed, the same delays)")


def is_standin_preset(preset) -> bool:
    """Whether ``preset`` (a StandinParams, a name under config/standin/, or a YAML path whose
    ``model`` is 'standin') names a stand-in robot rather than a core plant preset."""
    if isinstance(preset, StandinParams):
        return True
    if not isinstance(preset, (str, Path)):
        return False
    text = str(preset)
    if "/" not in text and not text.endswith((".yaml", ".yml")):
        return False          # a bare name is a core plant preset (config/plant/)
    path = preset_path(text, "standin")
    if not path.is_file():
        return False
    values = load_yaml(path) or {}
    return isinstance(values, dict) and values.get("model") == MODEL


def load_standin_params(preset: str | Path) -> StandinParams:
    """A complete stand-in preset: a YAML path (``config/standin/heavy_slow.yaml``) or a name
    under config/standin/ (``'heavy_slow'``). Every field must be present."""
    path = preset_path(preset, "standin")
    return validate(StandinParams, load_yaml(path) or {}, where=str(path), require_all=True)
