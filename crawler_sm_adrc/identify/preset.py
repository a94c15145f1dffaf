"""Write an identified plant as a complete preset (``config/plant`` format, every field).

The header says where it came from, which parameters were estimated (with their relative
uncertainty), which were measured directly and which are the base preset's, and why. The file
loads with :func:`crawler_sm_adrc.core.plant.load_plant_params` like any preset, so sim_node,
crawler_demo, crawler_tune --plant and crawler_compare take it unchanged; the tuner reads the
``# rel_std`` lines back to sample plants from the uncertainty (:func:`read_uncertainty`).
"""

from __future__ import annotations

import dataclasses
import datetime
import re
from pathlib import Path as FilePath
from typing import Sequence

from ..core.plant import PlantParams
from .fit import FitResult

_REL = re.compile(r"^#\s+rel_std\s+(\w+)\s+([0-9.eE+-]+)\s*$")


def _value(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(round(v, 7)) if abs(v) >= 1e-3 or v == 0 else f"{v:.6g}"
    return str(v)


def preset_text(result: FitResult, base_name: str, bags: Sequence[str], command: str = "") -> str:
    p = result.params
    lines = [f"# Plant preset identified by crawler_identify (crawler_sm_adrc) from {len(bags)} bag(s):"]
    lines += [f"#   {b}" for b in bags]
    lines += [f"# base preset: {base_name}; driver mode of the bags: {result.input_mode}",
              f"# held-out fit (NRMSE): v {result.fit_held_out['v']:.1f} %, "
              f"omega {result.fit_held_out['omega']:.1f} %",
              "# estimated (simulation-error fit, cluster-robust relative std):"]
    for n, v in result.estimated.items():
        lines.append(f"#   {n} = {_value(v)}" + (f"  ± {result.rel_std[n]:.1%}" if n != "delay_steps" else ""))
    if result.measured:
        lines.append("# measured directly:")
        lines += [f"#   {n} = {_value(v)}" for n, v in result.measured.items()]
    lines.append("# kept from the base preset:")
    lines += [f"#   {n}: {why}" for n, why in result.kept.items()]
    lines.append("#   every other parameter: not a property the speeds and commands show (geometry, "
                 "motor data, integration)")
    lines.append("# uncertainty, read by crawler_tune --plant-samples:")
    lines += [f"#   rel_std {n} {result.rel_std[n]:.6g}" for n in result.estimated if n != "delay_steps"]
    if command:
        lines.append(f"# command: {command}")
    lines.append(f"# date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    lines.append("")
    for f in dataclasses.fields(PlantParams):
        unit = f.metadata.get("unit")
        tag = ("estimated" if f.name in result.estimated else "measured" if f.name in result.measured
               else "base")
        lines.append(f"{f.name}: {_value(getattr(p, f.name))}    # {tag}" + (f" [{unit}]" if unit else ""))
    return "\n".join(lines) + "\n"


def write_preset(file, result: FitResult, base_name: str, bags: Sequence[str], command: str = "") -> FilePath:
    file = FilePath(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    file.write_text(preset_text(result, base_name, bags, command))
    return file


def read_uncertainty(file) -> dict[str, float]:
    """The ``rel_std`` header lines of an identified preset: {parameter: relative std}; {} if none."""
    out = {}
    for line in FilePath(file).read_text().splitlines():
        if not line.startswith("#"):
            break
        m = _REL.match(line.replace("#   ", "# ", 1))
        if m:
            out[m.group(1)] = float(m.group(2))
    return out
