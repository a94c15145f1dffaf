"""crawler_identify on a 10-minute bag: the wall time of reading, cutting, fitting and reporting.

The bag: eight repeats of the open-loop excitation (config/excite.yaml's sequence, voltage
mode, 74 s each, ~10 min at 100 Hz) of the field_robot plant on grass, written without ROS
(ground_truth, odom, joint_states, track_cmd: about 240 000 messages).

Run: PYTHONPATH=. python benchmarks/bench_identify.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "identify"))

from synthbag import write_bag  # noqa: E402

from crawler_sm_adrc.core.plant import load_plant_params  # noqa: E402
from crawler_sm_adrc.core.terrain import load_terrain_params  # noqa: E402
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
        speed = machine_speed()
        t0 = time.perf_counter()
        result, _, _ = identify.run([bag], Path(d) / "robot.yaml")
        wall = time.perf_counter() - t0
    a, b = per_mass(truth, 0.04), per_mass(result.params, 0.04)
    print(f"bag: {run['t'][-1] / 60:.1f} min, {len(result.segments)} segments")
    print(f"crawler_identify: {wall:.1f} s (target < 60 s); machine-speed loop {speed:.3f} s "
          f"(0.15 quiet, 0.5 busy)")
    print(f"held-out fit v {result.fit_held_out['v']:.1f} %, omega {result.fit_held_out['omega']:.1f} %")
    for k in a:
        if a[k]:
            print(f"  {k}: truth {a[k]:.4g}, identified {b[k]:.4g} ({(b[k] - a[k]) / a[k]:+.1%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
