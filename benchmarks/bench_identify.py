"""crawler_identify on a 10-minute bag: the wall time of reading, cutting, fitting and reporting.

The bag: eight repeats of the open-loop excitation (config/excite.yaml's sequence, voltage
mode, 74 s each, ~10 min at 100 Hz) of the field_robot plant on grass, written without ROS
(ground_truth, odom, joint_states, track_cmd: about 240 000 messages). Timed: reading the bag
into a series (identify.data.load_series), then the whole of crawler_identify (read, cut, fit,
preset, report), with the machine-speed loop before and after.

Run: PYTHONPATH=. python benchmarks/bench_identify.py
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")        # as crawler_identify sets it
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "identify"))

from synthbag import write_bag  # noqa: E402

from crawler_sm_adrc.core.plant import load_plant_params  # noqa: E402
from crawler_sm_adrc.core.terrain import load_terrain_params  # noqa: E402
from crawler_sm_adrc.identify.data import load_series  # noqa: E402
from crawler_sm_adrc.identify.excitation import ExcitationParams  # noqa: E402
from crawler_sm_adrc.identify.fit import per_mass  # noqa: E402
from crawler_sm_adrc.identify.synthetic import open_loop_run  # noqa: E402
from crawler_sm_adrc.tools import identify  # noqa: E402


def machine_speed() -> float:
    t = time.perf_counter()
    sum(range(10_000_000))
    return time.perf_counter() - t


def main() -> int:
    truth = load_plant_params("field_robot")
    ex = ExcitationParams(mode="voltage", uv_amp=6.0, uw_amp=6.0, repeats=8, max_duration=700.0)
    run = open_loop_run(truth, ex, terrain=load_terrain_params("grass"), seed=5)
    with tempfile.TemporaryDirectory() as d:
        bag = write_bag(Path(d) / "ten_minutes", run)
        before = machine_speed()
        t0 = time.perf_counter()
        series = load_series(bag)
        read = time.perf_counter() - t0
        t0 = time.perf_counter()
        result, _, _ = identify.run([bag], Path(d) / "robot.yaml")
        wall = time.perf_counter() - t0
        after = machine_speed()
    a, b = per_mass(truth, 0.04), per_mass(result.params, 0.04)
    print(f"bag: {len(series) * series.dt / 60:.1f} min at {series.dt:g} s, {len(result.segments)} segments")
    print(f"reading the bag: {read:.1f} s")
    print(f"crawler_identify: {wall:.1f} s (target < 60 s), {result.nfev} residual evaluations; "
          f"machine-speed loop {before:.3f} s before, {after:.3f} s after (0.15 quiet, 0.5 busy)")
    print(f"held-out fit v {result.fit_held_out['v']:.1f} %, omega {result.fit_held_out['omega']:.1f} %")
    for k in a:
        if a[k]:
            print(f"  {k}: truth {a[k]:.4g}, identified {b[k]:.4g} ({(b[k] - a[k]) / a[k]:+.1%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
