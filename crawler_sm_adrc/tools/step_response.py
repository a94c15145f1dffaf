"""crawler_compare --step-response: the v and omega steps of gain sets on plant presets.

For every gain file, plant preset and terrain preset: a 0.4 m/s v step and a 0.6 rad/s omega step
from rest (the excitation's steps), closed loop in the core (tuning.step_response), with the
overshoot, the ringing (second peak), the settling time (5 % band) and the steady error, as
shares of the step. A row over a limit (--max-overshoot, --max-ringing) is marked and makes the
exit code 1. With --family the plants are that family's (tuning.family): every corner of its box
on each ground and --family-samples draws held out from tuning (seed 101); the table then gives,
per gain file and step, the member with the largest overshoot and the one with the largest
second peak, and how many members are over the limits (--all: every row).

    crawler_compare --step-response --gains config/gains/v_spsma_sim.yaml --plant default field_robot_slow
    crawler_compare --step-response --gains config/gains/*_sim.yaml --family first_day
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import math
import sys
from pathlib import Path as FilePath
from typing import Sequence

from crawler_sm_adrc.core.params import ParameterError

PROG = "crawler_compare --step-response"
#: The limits a shipped gain set is held to (docs/tuning.md).
MAX_OVERSHOOT, MAX_RINGING = 0.25, 0.10


def build_parser() -> argparse.ArgumentParser:
    ap = cli.parser(PROG, __doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gains", nargs="+", default=["config/gains/v_spsma_sim.yaml"], metavar="FILE",
                    help="gain files (relative: the working directory, else the package's share; "
                         "default: config/gains/v_spsma_sim.yaml)")
    ap.add_argument("--plant", nargs="+", default=["default"], metavar="PLANT",
                    help="plant presets under config/plant or YAML files, stand-in robots too "
                         "(config/standin/heavy_slow.yaml) (default: default)")
    ap.add_argument("--terrain", nargs="+", default=["grass"], metavar="TERRAIN",
                    help="terrain presets under config/terrain (default: grass)")
    ap.add_argument("--family", default=None, metavar="FAMILY",
                    help="instead of --plant/--terrain: a plant family's corners and draws, first_day "
                         "(config/tuning/first_day_family.yaml) or a YAML file")
    ap.add_argument("--family-samples", type=int, default=32, metavar="N",
                    help="--family: random members beside the corners, seed 101 (default: 32)")
    ap.add_argument("--all", action="store_true", help="--family: a row per member, not the worst")
    ap.add_argument("--seed", type=int, default=1, help="terrain seed (default: 1)")
    ap.add_argument("--duration", type=float, default=None, help="seconds after the step (default: 5)")
    ap.add_argument("--max-overshoot", type=float, default=MAX_OVERSHOOT,
                    help=f"limit on the overshoot, share of the step (default {MAX_OVERSHOOT})")
    ap.add_argument("--max-ringing", type=float, default=MAX_RINGING,
                    help=f"limit on the second peak, share of the step (default {MAX_RINGING})")
    return ap


def gains_file(name: str) -> FilePath:
    from crawler_sm_adrc.core.resources import share_dir

    path = FilePath(name)
    if path.is_file() or path.is_absolute():
        return path
    return share_dir() / path


def _pct(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{100.0 * x:.1f}"


#: --family: the draws' seed, apart from the members tuned on (tuning.family.TRAINING_SEED)
HELD_OUT_SEED = 101


def rows(gains: Sequence[str], cases, seed: int = 1, duration: float | None = None):
    """(gains, case label, channel, StepMetrics) for each gain file and (label, plant, terrain),
    the gain files as one batch per case."""
    from crawler_sm_adrc.core.gainfile import load_gains_file
    from crawler_sm_adrc.core.smadrc import stack_gains
    from crawler_sm_adrc.standin import StandinParams
    from crawler_sm_adrc.tuning.fitness import resolve_engine
    from crawler_sm_adrc.tuning.step_response import STEP_TIME, StepMetrics, step_check

    sets = [load_gains_file(gains_file(name)) for name in gains]
    lin, ang = stack_gains([s[0] for s in sets]), stack_gains([s[1] for s in sets])
    engine = resolve_engine("auto")
    out = []
    duration = STEP_TIME if duration is None else duration
    for label, plant, terrain in cases:
        if isinstance(plant, StandinParams):     # one robot at a time
            for name, (gl, ga) in zip(gains, sets):
                checks = step_check(plant, gl, ga, terrain=terrain, seed=seed, duration=duration)
                out.extend((name, label, ch, m) for ch, m in checks.items())
            continue
        checks = step_check(plant, lin, ang, terrain=terrain, seed=seed, shape=len(sets), engine=engine,
                            duration=duration)
        for j, name in enumerate(gains):
            out.extend((name, label, ch, StepMetrics(*(float(getattr(m, f)[j]) for f in m.__dataclass_fields__)))
                       for ch, m in checks.items())
    return sorted(out, key=lambda r: gains.index(r[0]))


def worst(found, max_overshoot: float, max_ringing: float):
    """Per gain file and step: the rows of the largest overshoot and of the largest second
    peak, and (over, members) counts."""
    out = []
    keys = dict.fromkeys((name, ch) for name, _, ch, _ in found)
    for name, ch in keys:
        mine = [r for r in found if r[0] == name and r[2] == ch]
        over = sum(not (m.overshoot <= max_overshoot and m.ringing <= max_ringing) for *_, m in mine)
        picks = [max(mine, key=lambda r: r[3].overshoot), max(mine, key=lambda r: r[3].ringing)]
        out.append((picks if picks[0] is not picks[1] else picks[:1], over, len(mine)))
    return out


def table(found, max_overshoot: float, max_ringing: float) -> tuple[str, int]:
    """A markdown table of ``rows`` and the number of rows over a limit."""
    lines = ["| gains | plant, terrain | step | overshoot % | ringing % | settling s | steady % | ok |",
             "|---|---|---|---|---|---|---|---|"]
    bad = 0
    for name, label, ch, m in found:
        ok = m.overshoot <= max_overshoot and m.ringing <= max_ringing
        bad += not ok
        settle = "never" if not math.isfinite(m.settling_time) else f"{m.settling_time:.2f}"
        lines.append(f"| {FilePath(name).stem} | {label} | {'v' if ch == 'linear' else 'omega'} | "
                     f"{_pct(m.overshoot)} | {_pct(m.ringing)} | {settle} | {_pct(m.steady_error)} | "
                     f"{'yes' if ok else 'NO'} |")
    return "\n".join(lines), bad


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run(PROG, lambda: _main(argv))


def _main(argv) -> int:
    argv = cli.ignore_ros_args(PROG, sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from crawler_sm_adrc.core.terrain import load_terrain_params
    from crawler_sm_adrc.standin import load_robot_params

    try:
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
            raise ParameterError(f"--duration must be a positive number of seconds, got {args.duration}")
        for name in args.gains:
            if not gains_file(name).is_file():
                raise ParameterError(f"gains file '{name}' not found")
        if args.family is not None:
            from crawler_sm_adrc.tuning.family import FIXED_MEMBERS, corners, load_family, members

            family = load_family(args.family)
            fixed = len(FIXED_MEMBERS)
            drawn = (members(family, args.family_samples + fixed, HELD_OUT_SEED)[fixed:]
                     if args.family_samples else [])
            cases = [(label, p, load_terrain_params(t)) for label, p, t in corners(family) + drawn]
        else:
            plants = [(p, load_robot_params(p)) for p in args.plant]
            grounds = [(t, load_terrain_params(t)) for t in args.terrain]
            cases = [(f"{p}, {t}", plant, ground) for p, plant in plants for t, ground in grounds]
        found = rows(args.gains, cases, args.seed, args.duration)
    except (ParameterError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if args.family is not None and not args.all:
        groups = worst(found, args.max_overshoot, args.max_ringing)
        text, _ = table([r for picks, _, _ in groups for r in picks], args.max_overshoot, args.max_ringing)
        text += "\n\n" + "\n".join(f"{FilePath(picks[0][0]).stem} {'v' if picks[0][2] == 'linear' else 'omega'}: "
                                   f"{over} of {n} members over the limits" for picks, over, n in groups)
        bad = sum(over for _, over, _ in groups)
    else:
        text, bad = table(found, args.max_overshoot, args.max_ringing)
    print(text)
    print(f"{bad} of {len(found)} steps over the limits (overshoot {100 * args.max_overshoot:g} %, "
          f"ringing {100 * args.max_ringing:g} %)", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
