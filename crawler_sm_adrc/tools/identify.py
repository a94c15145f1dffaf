"""crawler_identify: fit a plant preset to recorded bags (no ROS needed), with a report.

    crawler_identify excite.mcap-dir u_trial [--out plant/robot.yaml] [--base default] [--report DIR]

Reads every bag (``crawler_sm_adrc.identify.data``), skips standstill, estop, saturated and
command-gap stretches, fits the base preset's parameters that the data determines by a
simulation-error least-squares fit of the package's own plant, writes the complete preset (a
header names what was estimated, measured or kept, and why) and a Markdown report with figures
(held-out fit per channel, residuals, uncertainty, limits). Exit 2 when the data cannot identify
anything (the message says why). docs/identify.md.
"""

from __future__ import annotations

from crawler_sm_adrc import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import os
import shlex
import sys
import time
from pathlib import Path as FilePath
from typing import Sequence

PROG = "crawler_identify"
# One BLAS thread (before numpy loads): the fit's vectors are a few 10^4 long, where threads
# gain nothing, and on a loaded machine OpenBLAS's spinning threads made each norm in the
# least-squares solver 10-100x slower. A value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _parser() -> argparse.ArgumentParser:
    ap = cli.parser(PROG, __doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bags", nargs="+", help="bag directories (or storage files); several are joined")
    ap.add_argument("--out", default=None,
                    help="plant preset YAML to write, outside the package's own config/ (default: "
                         "plant/<first bag's name>.yaml in the current directory); give that path "
                         "to --plant")
    ap.add_argument("--base", default="default",
                    help="base preset: what the data cannot determine is kept from it (default: default)")
    ap.add_argument("--terrain", default="grass",
                    help="terrain preset the bags were recorded on: its mean skid is not the robot's "
                         "(default: grass; 'flat' for none)")
    ap.add_argument("--report", default=None, help="report directory (default: beside --out, <stem>_report)")
    ap.add_argument("--output-mode", choices=("voltage", "speed"), default=None,
                    help="what track_cmd carries when the bag does not say (default: the bag's, else voltage)")
    ap.add_argument("--namespace", default=None, help="the robot's namespace when a bag has several")
    ap.add_argument("--hold-out", type=int, default=4, metavar="K",
                    help="every K-th segment is held out of the fit (default: 4)")
    ap.add_argument("--segment", type=float, default=5.0, metavar="S", help="segment length, s (default: 5)")
    ap.add_argument("--control-period", type=float, default=None, metavar="S",
                    help="the control period of the commands, s (default: the rate_hz of controller_node "
                         "or excite_node in the bags' /parameter_events, else estimated from the commands)")
    ap.add_argument("--force", action="store_true", help="overwrite an existing --out preset")
    ap.add_argument("--validate", default=None, metavar="TRIAL",
                    help="a path-following trial bag replayed on the identified plant (its gains, path "
                         "and start): predicted lateral error and command statistics against the "
                         "recorded ones, in the report and one line here (identify/validate.py)")
    return ap


def output_file(out: str | None, bags: Sequence[str]) -> FilePath:
    """``--out``, or plant/<first bag's name>.yaml; refused inside the package's own data (its
    config/, or anywhere in an installed share): a robot's preset is the user's, and an update
    or reinstall of the package would lose it."""
    from crawler_sm_adrc.core.resources import share_dir
    path = FilePath(out) if out else FilePath("plant", FilePath(bags[0]).stem + ".yaml")
    share = share_dir().resolve()
    checkout = (share / "setup.py").is_file()
    own = share / "config" if checkout else share
    target = path.expanduser().resolve()
    if target == own or own in target.parents:
        where = "config/" if checkout else "share"
        raise ValueError(f"--out '{path}' is inside the package's own {where} ({own}): write "
                         f"the robot's preset elsewhere, e.g. --out plant/{path.name} (the "
                         f"default folder), and give that path to --plant")
    return path


def run(bags: Sequence[str], out, *, base="default", terrain="grass", report=None, output_mode=None,
        namespace=None, hold_out=4, segment=5.0, command="", control_period=None, progress=None):
    """Everything the CLI does; returns (FitResult, preset file, report file). Raises on bad data.

    The result's ``caveats`` hold every caveat of the report (the bags' and the fit's)."""
    from crawler_sm_adrc.core.plant import load_plant_params
    from crawler_sm_adrc.core.terrain import load_terrain_params
    from crawler_sm_adrc.identify import cut_segments, identify
    from crawler_sm_adrc.identify.data import join_periods, read_run, resample
    from crawler_sm_adrc.identify.fit import IdentifyError
    from crawler_sm_adrc.identify.preset import write_preset
    from crawler_sm_adrc.identify.report import figures, markdown

    t0 = time.monotonic()
    out = FilePath(out)
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise IdentifyError(f"--out must be a .yaml file, got '{out}'")
    base_params = load_plant_params(base)
    terrain_skid = load_terrain_params(terrain).skid_mean
    runs = [read_run(b, namespace=namespace, output_mode=output_mode) for b in bags]
    series = [resample(r, p) for r, p in zip(runs, join_periods(runs, control_period))]
    modes = {s.input_mode for s in series}
    if len(modes) > 1:
        raise IdentifyError(f"the bags mix driver modes {sorted(modes)}: identify each mode apart")
    mode = modes.pop()
    limit = base_params.u_max if mode == "voltage" else base_params.u_max / (base_params.n * base_params.kb / base_params.r)
    segments, notes = cut_segments(series, limit, seg_len=segment, hold_out_every=hold_out)
    notes = [n for s in series for n in s.notes] + notes
    result = identify(segments, base_params, input_mode=mode,
                      ground_speed=all(s.speed_source == "ground_truth" for s in series),
                      terrain_skid=terrain_skid, notes=notes, progress=progress)
    result.caveats[:0] = [c for s in series for c in s.caveats]
    names = [str(b) for b in bags]
    write_preset(out, result, str(base), names, command)
    rdir = FilePath(report) if report else out.with_name(out.stem + "_report")
    figs = figures(result, rdir)
    noise = {}
    for s in series:
        for k, v in s.noise.items():
            noise[k] = max(noise.get(k, 0.0), v)
    md = rdir / "identify.md"
    md.write_text(markdown(result, base=base_params, base_name=str(base), bags=names, preset_file=out,
                           figure_files=figs, out=rdir, notes=result.notes, elapsed=time.monotonic() - t0,
                           terrain_skid=terrain_skid, noise=noise))
    return result, out, md


def main(argv: Sequence[str] | None = None) -> int:
    return cli.run(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    argv = cli.ignore_ros_args(PROG, list(sys.argv[1:] if argv is None else argv))
    args = _parser().parse_args(argv)
    from crawler_sm_adrc.core.params import ParameterError

    from tqdm import tqdm

    t0 = time.monotonic()
    # the fit's simulations as they run (stderr; shown on a terminal only)
    with tqdm(desc=f"{PROG}: fit", unit=" sim", file=sys.stderr, disable=None, leave=False) as bar:
        try:
            out = output_file(args.out, args.bags)
            cli.check_new_file(out, args.force, "plant preset")
            result, out, md = run(args.bags, out, base=args.base, terrain=args.terrain, report=args.report,
                                  output_mode=args.output_mode, namespace=args.namespace,
                                  hold_out=args.hold_out, segment=args.segment,
                                  command=shlex.join([PROG, *argv]), control_period=args.control_period,
                                  progress=bar)
            validation = None
            if args.validate is not None:
                from crawler_sm_adrc.identify import validate

                # a relative --out is in the current directory; presets resolve against the share
                validation = validate.validate(args.validate, FilePath(out).resolve(), terrain=args.terrain,
                                               namespace=args.namespace)
                validate.append_to_report(md, validation)
        except (ParameterError, ValueError, OSError) as exc:
            bar.close()
            print(f"{PROG}: error: {exc}", file=sys.stderr)
            return 2
    if validation is not None:
        print(f"{PROG}: {validation.line()}", file=sys.stderr)
    h = result.fit_held_out
    print(f"{PROG}: held-out fit v {h['v']:.1f} %, omega {h['omega']:.1f} %; estimated "
          f"{', '.join(result.estimated)}; kept {', '.join(result.kept)}; wrote {out} and {md} "
          f"({time.monotonic() - t0:.1f} s)", file=sys.stderr)
    for caveat in result.caveats:
        print(f"{PROG}: caveat: {caveat}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
