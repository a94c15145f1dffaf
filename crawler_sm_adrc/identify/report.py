"""The identification report: Markdown with figures (measured vs simulated, residuals).

Fit in % is the NRMSE fit ``100 (1 - |y - ŷ| / |y - mean y|)`` of the simulated v and omega on
the held-out segments (and the training ones beside it), after each segment's burn-in.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Sequence

import numpy as np

from ..core.plant import PlantParams
from ..trials.plots import pyplot, save_figure
from .fit import BURN_IN, FitResult, per_mass

UNITS = {"v": "m/s", "omega": "rad/s"}


def figures(result: FitResult, out: FilePath, shown: int = 4) -> list[FilePath]:
    out.mkdir(parents=True, exist_ok=True)
    return [save_figure(held_out_figure(result, shown), out / "identify_held_out.png"),
            save_figure(residuals_figure(result), out / "identify_residuals.png")]


def _short(name: str, width: int = 28) -> str:
    """A segment's source as a column title: a long bag name shortened in the middle."""
    return name if len(name) <= width else f"{name[:width // 2 - 1]}…{name[-(width // 2 - 1):]}"


def held_out_figure(result: FitResult, shown: int = 4):
    """Measured vs simulated v and omega of up to ``shown`` held-out segments, one column each:
    the segment's source as the column's title, t on the bottom row only, so no label of a
    panel runs into its neighbour's."""
    plt = pyplot()
    held = [j for j, s in enumerate(result.segments) if s.held_out][:shown] or [0]
    fig, axes = plt.subplots(2, len(held), figsize=(max(6.0, 3.6 * len(held)), 5.5), squeeze=False,
                             sharex="col")
    for c, j in enumerate(held):
        s = result.segments[j]
        t = s.t0 + np.arange(len(s)) * s.dt
        for r, ch in enumerate(("v", "omega")):
            ax = axes[r][c]
            ax.plot(t, getattr(s, ch), lw=0.8, label="measured")
            ax.plot(t, result.sim[ch][j], lw=0.8, label="simulated")
            ax.axvspan(t[0], t[0] + BURN_IN, color="0.9")
            ax.tick_params(labelsize=8)
            ax.grid(True, alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"{ch} ({UNITS[ch]})")
        axes[0][c].set_title(_short(s.source), fontsize=8)
        axes[1][c].set_xlabel("t (s)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Held-out segments: measured vs simulated (grey: burn-in)")
    fig.tight_layout()
    return fig


def residuals_figure(result: FitResult):
    """Residuals (measured - simulated) of all segments over time, and their histograms."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5))
    burn = int(round(BURN_IN / result.segments[0].dt))
    for r, ch in enumerate(("v", "omega")):
        res = [getattr(s, ch)[burn:] - result.sim[ch][j][burn:] for j, s in enumerate(result.segments)]
        t = [s.t0 + np.arange(burn, len(s)) * s.dt for s in result.segments]
        for ti, ri in zip(t, res):
            axes[r][0].plot(ti, ri, lw=0.5, color="C0")
        axes[r][0].set_ylabel(f"{ch} residual\n({UNITS[ch]})")
        axes[r][1].hist(np.concatenate(res), bins=60, color="C1")
        axes[r][1].set_ylabel("samples")
        axes[r][1].set_xlabel(f"{ch} residual ({UNITS[ch]})")
        for ax in axes[r]:
            ax.tick_params(labelsize=8)
    axes[1][0].set_xlabel("t (s)")
    fig.suptitle("Residuals (measured - simulated), all segments")
    fig.tight_layout()
    return fig


def markdown(result: FitResult, *, base: PlantParams, base_name: str, bags: Sequence[str],
             preset_file: FilePath, figure_files: Sequence[FilePath], out: FilePath, notes: Sequence[str],
             elapsed: float, terrain_skid: float = 0.0, noise: dict | None = None) -> str:
    held = sum(1 for s in result.segments if s.held_out)
    used = sum(len(s) for s in result.segments) * result.segments[0].dt
    lines = [f"# Plant identification: {preset_file.name}", "",
             f"Bags: {', '.join(bags)}. Base preset: {base_name}. Driver mode: {result.input_mode}. "
             f"{len(result.segments)} segments ({used:.0f} s), {held} held out. "
             f"{result.nfev} fit evaluations, {elapsed:.1f} s.", "",
             "## Fit (NRMSE, %)", "",
             "Held-out: the identified plant on segments the fit never saw, each with its ground's "
             "resistance scale fitted to it (one number per segment, the plant fixed); beside it on "
             "the mean ground (the resistance the preset holds).", "",
             "| channel | held-out | held-out, mean ground | training | residual std (held-out) |",
             "|---|---|---|---|---|"]
    for ch in ("v", "omega"):
        lines.append(f"| {ch} | {result.fit_held_out[ch]:.1f} | {result.fit_held_out_mean_ground[ch]:.1f} | "
                     f"{result.fit_train[ch]:.1f} | {result.residual_std[ch]:.4f} {UNITS[ch]} |")
    g = result.sim["ground"]
    lines += ["", f"Ground resistance scale per segment (fitted): {g.min():.2f} to {g.max():.2f}, "
              f"median {float(np.median(g)):.2f}."]
    lines += ["", "## Estimated parameters", "", "| parameter | base | identified | relative std |",
              "|---|---|---|---|"]
    for n, v in result.estimated.items():
        std = "-" if n == "delay_steps" else f"{result.rel_std[n]:.1%}"
        lines.append(f"| {n} | {getattr(base, n):.6g} | {v:.6g} | {std} |")
    for n, v in result.measured.items():
        lines.append(f"| {n} (measured) | {getattr(base, n):.6g} | {v:.6g} | - |")
    lines += ["", "Delay search (training cost per delay_steps; * a fit on all training segments, the "
              "others two iterations on their first seconds): "
              + ", ".join(f"{d}{'*' if d in result.delay_full_fits else ''}: {c:.4g}"
                          for d, c in result.delay_costs.items()), "",
              "## Per-mass dynamics (what the speeds determine)", "", "| quantity | base | identified |",
              "|---|---|---|"]
    a, b = per_mass(base, terrain_skid), per_mass(result.params, terrain_skid)
    for k in a:
        lines.append(f"| {k} | {a[k]:.5g} | {b[k]:.5g} |")
    lines += ["", "## Kept from the base preset", ""]
    lines += [f"- **{n}**: {why}" for n, why in result.kept.items()]
    if noise:
        lines += ["", "## Sensor noise (std, from the second differences of the recorded signals)", ""]
        lines += [f"- {k}: {v:.4g} {UNITS.get(k, 'm/s')}" for k, v in noise.items()]
    lines += ["", "## What limited the fit", ""] + [f"- {x}" for x in result.limits]
    lines += ["", "## Notes", ""] + ([f"- {n}" for n in notes] or ["- none"])
    lines += ["", "## Figures", ""] + [f"![{f.stem}]({f.relative_to(out) if f.is_relative_to(out) else f})"
                                        for f in figure_files]
    return "\n".join(lines) + "\n"
