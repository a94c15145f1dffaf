"""crawler_tune: bad input fails before any work, outputs load unchanged, Ctrl-C keeps the best."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from crawler_sm_adrc.core.resources import config_path
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.tools import tune
from machine_speed import guard

REPO = Path(__file__).resolve().parents[2]
TINY = ["--particles", "3", "--iterations", "2", "--horizon", "0.5", "--workers", "1", "--quiet"]


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("argv, message", [
    (["w", "--output", "OUT"], "unknown path 'w'"),
    (["u", "--particles", "0", "--output", "OUT"], "--particles: must be a positive integer"),
    (["u", "--iterations", "-3", "--output", "OUT"], "--iterations: must be a positive integer"),
    (["u", "--terrain-seeds", "-1", "--output", "OUT"], "--terrain-seeds: must be a non-negative"),
    (["u", "--algorithm", "ga", "--output", "OUT"], "invalid choice: 'ga'"),
    (["u", "--objective", "along", "--output", "OUT"], "--objective: invalid choice: 'along' (choose from"),
    (["u", "--horizon", "500", "--output", "OUT"], "horizon 500 s must be between"),
    (["u", "--output", "OUT.txt"], "--output must be a .yaml file"),
])
def test_bad_input_errors_before_any_work(argv, message, tmp_path, capsys, monkeypatch):
    out = tmp_path / "g.yaml"
    argv = [str(out) if a == "OUT" else (str(tmp_path / "g.txt") if a == "OUT.txt" else a) for a in argv]
    def no_simulation(*a, **k):
        raise AssertionError("a simulation ran before the input was refused")

    monkeypatch.setattr(tune, "evaluator", no_simulation)   # refused up front, no swarm built
    try:
        rc = tune.main(argv)
    except SystemExit as exc:   # argparse's own refusals
        rc = exc.code
    assert rc == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".csv").exists()


def test_bounds_low_above_high_is_refused_naming_the_gain(tmp_path, capsys):
    bounds = yaml.safe_load(config_path("tuning", "bounds.yaml").read_text())
    bounds["angular"]["b0"] = [60.0, 1.0]
    f = tmp_path / "bounds.yaml"
    f.write_text(yaml.safe_dump(bounds))
    assert tune.main(["u", "--bounds", str(f), "--output", str(tmp_path / "g.yaml"), *TINY]) == 2
    err = capsys.readouterr().err
    assert "'angular.b0': low 60.0 must be < high 1.0" in err and "bounds.yaml" in err
    assert not (tmp_path / "g.yaml").exists()


def test_output_loads_unchanged_with_header_and_csv(tmp_path):
    out = tmp_path / "deep" / "u_tuned.yaml"
    assert tune.main(["u", "--algorithm", "pso", "--seed", "4", "--output", str(out), *TINY]) == 0
    linear, angular = load_gains_file(out)       # the controller_node's own loader and validation
    text = out.read_text()
    for needle in ("algorithm: pso", "seed: 4", "best fitness: ", "fitness: J = ITAE", "date: ",
                   "command: crawler_tune u --algorithm pso --seed 4", "tuned: linear.k1"):
        assert needle in text, needle
    rows = read_csv(out.with_suffix(".csv"))
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    best = [float(r["best_fitness"]) for r in rows]
    assert best[1] <= best[0]
    recorded = float(text.split("best fitness: ")[1].split("\n")[0])
    assert recorded == pytest.approx(best[-1], rel=1e-5)     # the CSV rounds to 6 digits
    assert set(rows[0]) == {"iteration", "best_fitness", "swarm_median_fitness", "penalised_particles", "elapsed_s",
                            "lower_bound_particles", "robot_steps_saved"}
    assert all(len(r["best_fitness"].replace(".", "").lstrip("0")) <= 8 for r in rows)
    assert (out.parent / "u_tuned_fitness.png").stat().st_size > 10_000   # beside the CSV
    # the untuned fields keep the start file's values
    start = load_gains_file(config_path("gains", "u_sma.yaml"))
    assert linear.c_s == start[0].c_s and angular.eps0 == start[1].eps0


def test_existing_output_is_kept_without_force(tmp_path, capsys):
    out = tmp_path / "g.yaml"
    out.write_text("keep me\n")
    assert tune.main(["u", "--output", str(out), *TINY]) == 2
    assert "exists: not overwritten (give --force" in capsys.readouterr().err
    assert out.read_text() == "keep me\n" and not out.with_suffix(".csv").exists()
    assert tune.main(["u", "--output", str(out), "--force", *TINY]) == 0
    load_gains_file(out)


def test_abbreviations_are_refused_and_ros_args_ignored(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        tune.main(["u", "--particle", "3", "--output", str(tmp_path / "g.yaml")])
    assert exc.value.code == 2 and "unrecognized arguments: --particle" in capsys.readouterr().err
    assert tune.main(["u", "--output", str(tmp_path / "g.yaml"), *TINY, "--ros-args", "-r", "__ns:=/a"]) == 0
    assert "ignoring ROS arguments" in capsys.readouterr().err


def test_same_seed_same_gains_and_start_file_option(tmp_path):
    a, b, c = (tmp_path / f"{k}.yaml" for k in "abc")
    start = config_path("gains", "v_sma.yaml")
    for f, seed in ((a, 3), (b, 3), (c, 5)):
        assert tune.main(["v", "--seed", str(seed), "--start", str(start), "--output", str(f), *TINY]) == 0
    assert load_gains_file(a) == load_gains_file(b)
    assert load_gains_file(a) != load_gains_file(c)
    assert "start and untuned fields: config/gains/v_sma.yaml" in a.read_text()   # shown relative to share/


def test_waypoint_file_path(tmp_path):
    wp = tmp_path / "line.csv"
    wp.write_text("x,y\n0,0\n4,0\n4,3\n")
    out = tmp_path / "line.yaml"      # its CSV would be line.csv, the waypoint file: refused
    assert tune.main([str(wp), "--output", str(out), *TINY]) == 2
    assert wp.read_text() == "x,y\n0,0\n4,0\n4,3\n"
    out = tmp_path / "line_gains.yaml"
    assert tune.main([str(wp), "--output", str(out), *TINY]) == 0
    load_gains_file(out)


def test_workers_pool_gives_the_same_result(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    args = ["u", "--particles", "4", "--iterations", "2", "--horizon", "0.5", "--quiet",
            "--terrain-seeds", "1", "2"]
    assert tune.main([*args, "--workers", "1", "--output", str(a)]) == 0
    assert tune.main([*args, "--workers", "2", "--output", str(b)]) == 0
    # two seeds over two workers: one task per seed, the whole swarm each, summed in order
    ga, gb = load_gains_file(a), load_gains_file(b)
    for ch in range(2):
        for name in ("k1", "b0", "beta1"):
            assert getattr(ga[ch], name) == pytest.approx(getattr(gb[ch], name), rel=1e-12)


@pytest.mark.parametrize("signum, shown", [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")])
def test_ctrl_c_writes_the_best_gains_so_far(tmp_path, signum, shown):
    out = tmp_path / "interrupted.yaml"
    csv_file = out.with_suffix(".csv")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.tune", "u", "--particles", "3",
                             "--iterations", "100000", "--horizon", "0.3", "--workers", "1", "--quiet",
                             "--output", str(out)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + guard(60)
        while time.monotonic() < deadline:
            if csv_file.exists() and len(csv_file.read_text().splitlines()) >= 3:   # 2 iterations done
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.1)
        else:
            pytest.fail("no iteration finished within 60 s")
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=guard(60))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    linear, angular = load_gains_file(out)
    text = out.read_text()
    assert f"INTERRUPTED ({shown})" in text and "stopped: callback" in text
    rows = read_csv(csv_file)
    n = int(text.split("iterations: ")[1].split(" ")[0])
    assert len(rows) == n >= 2
    assert float(text.split("best fitness: ")[1].split("\n")[0]) == pytest.approx(float(rows[-1]["best_fitness"]), rel=1e-5)
    assert out.with_name("interrupted_fitness.png").is_file()
    assert np.isfinite([linear.k1, angular.k1]).all()


def test_sensors_preset_is_tuned_for_and_named_in_the_header(tmp_path):
    files = {s: tmp_path / f"{s}.yaml" for s in ("default", "rtk")}
    for s, f in files.items():
        assert tune.main(["u", "--sensors", s, "--output", str(f), *TINY]) == 0
    text = files["rtk"].read_text()
    assert "sensors 'rtk'" in text and "sensors 'default'" in files["default"].read_text()
    best = {s: float(f.read_text().split("best fitness: ")[1].split("\n")[0]) for s, f in files.items()}
    assert best["rtk"] != best["default"]     # the particles ran on the rtk sensors
    load_gains_file(files["rtk"])


def test_lateral_objective_is_tuned_for_and_named_in_the_header(tmp_path):
    out = tmp_path / "g.yaml"
    assert tune.main(["u", "--objective", "lateral", "--output", str(out), *TINY]) == 0
    text = out.read_text()
    assert "fitness: J = ITAE(lateral error)" in text and "--objective lateral" in text
    load_gains_file(out)


def test_start_takes_the_running_nodes_gains_file_or_its_dump(tmp_path, monkeypatch):
    """--start as the node's gains_file reads (relative: the package share), or a `ros2 param
    dump` of controller_node (its other parameters passed over)."""
    monkeypatch.chdir(tmp_path)                        # no config/ here: the share is used
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert tune.main(["v", "--start", "config/gains/v_sma.yaml", "--output", str(a), *TINY]) == 0
    assert "start and untuned fields: config/gains/v_sma.yaml" in a.read_text()
    linear, angular = load_gains_file(config_path("gains", "v_sma.yaml"))
    section = {"rate_hz": 100.0, "gains_file": "", "use_sim_time": False,
               "linear": {n: getattr(linear, n) for n in linear.__dataclass_fields__},
               "angular": {n: getattr(angular, n) for n in angular.__dataclass_fields__}}
    dump = tmp_path / "dump.yaml"
    dump.write_text(yaml.dump({"/controller_node": {"ros__parameters": section}}))
    assert tune.main(["v", "--start", "dump.yaml", "--output", str(b), *TINY]) == 0
    assert load_gains_file(a) == load_gains_file(b)    # the same start, the same swarm


def test_a_gains_file_given_as_a_plant_says_so(tmp_path, capsys):
    rc = tune.main(["u", "--plant", str(config_path("gains", "u_sma.yaml")),
                    "--output", str(tmp_path / "g.yaml"), *TINY])
    err = capsys.readouterr().err
    assert rc == 2 and "a gains file), not a PlantParams mapping" in err
    assert "missing parameter" not in err


def test_early_stopping_writes_the_same_gains_and_marks_its_bounds(tmp_path):
    files = {}
    for name, extra in (("early", []), ("full", ["--no-early-stop"])):
        files[name] = tmp_path / f"{name}.yaml"
        assert tune.main(["u", "--seed", "2", "--output", str(files[name]), *TINY, *extra]) == 0
    assert load_gains_file(files["early"]) == load_gains_file(files["full"])
    early, full = (read_csv(files[k].with_suffix(".csv")) for k in ("early", "full"))
    assert [r["best_fitness"] for r in early] == [r["best_fitness"] for r in full]
    assert all(r["lower_bound_particles"] == "" and r["robot_steps_saved"] == "" for r in full)
    assert all(0.0 <= float(r["robot_steps_saved"]) < 1.0 for r in early)
    assert early[0]["lower_bound_particles"] == "0"        # no personal best yet: nothing stops
    text = files["early"].read_text()
    assert "of the robot-steps" in text and "of the robot-steps" not in files["full"].read_text()
