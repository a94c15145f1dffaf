"""--cluster: the swarm's (scenario, chunk) tasks on a real Dask cluster of two workers on 127.0.0.1.

The same run gives bitwise the same gains and fitness history in this process, over a local pool
and on the cluster; a worker killed mid-iteration is replaced and the run is not corrupted;
Ctrl-C still writes the best so far; a cluster that cannot run the tasks is refused up front.
"""

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from crawler_sm_adrc.core.gainfile import load_gains_file  # noqa: E402
from crawler_sm_adrc.tuning.problem import make_problem  # noqa: E402
from crawler_sm_adrc.tools import compare, tune  # noqa: E402
from crawler_sm_adrc.tuning import optimise  # noqa: E402
from crawler_sm_adrc.tuning import cluster as cluster_mod  # noqa: E402
from crawler_sm_adrc.tuning.cluster import Cluster, ClusterError, ClusterEvaluator, LocalCluster  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: without early stopping (a cluster runs without it): the CSV's swarm medians are then exact,
#: not the lower bounds early stopping leaves in them, and compare row for row
RUN = ["u", "--particles", "4", "--iterations", "3", "--horizon", "0.5", "--quiet", "--terrain-seeds", "1", "2",
       "--no-early-stop"]
pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def local_cluster():
    with LocalCluster(workers=2, timeout=120) as lc:
        yield lc


def history(yaml_file):
    with open(Path(yaml_file).with_suffix(".csv")) as f:
        return [(r["best_fitness"], r["swarm_median_fitness"]) for r in csv.DictReader(f)]


def tuned(yaml_file):
    """The gains, the best fitness in full (the header's repr) and the per-iteration CSV."""
    best = Path(yaml_file).read_text().split("best fitness: ")[1].split("\n")[0]
    return load_gains_file(yaml_file), best, history(yaml_file)


def env():
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))


def tune_process(tmp_path, args):
    return subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.tune", *args], cwd=tmp_path, env=env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def rows_written(csv_file) -> int:
    return max(0, len(csv_file.read_text().splitlines()) - 1) if csv_file.exists() else 0


def wait_for_rows(proc, csv_file, n, timeout=120):
    deadline = time.monotonic() + timeout
    while rows_written(csv_file) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"fewer than {n} iterations within {timeout} s"
        time.sleep(0.05)


def stop(proc):
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=30)


def test_a_run_is_bitwise_the_same_in_process_on_a_pool_and_on_the_cluster(local_cluster, tmp_path):
    out = {k: tmp_path / f"{k}.yaml" for k in ("here", "pool", "cluster")}
    assert tune.main([*RUN, "--workers", "1", "--output", str(out["here"])]) == 0
    assert tune.main([*RUN, "--workers", "2", "--output", str(out["pool"])]) == 0
    assert tune.main([*RUN, "--cluster", local_cluster.address, "--output", str(out["cluster"])]) == 0
    here = tuned(out["here"])
    assert len(here[2]) == 3
    assert tuned(out["pool"]) == here
    assert tuned(out["cluster"]) == here       # == on floats: bitwise
    assert f"Dask cluster at {local_cluster.address} (2 worker threads)" in out["cluster"].read_text()


def test_robust_worst_case_over_plants_is_bitwise_the_same_on_the_cluster(local_cluster, tmp_path):
    robust = [*RUN, "--plant", "default", "field_robot", "--plant-fitness", "worst"]
    here, there = tmp_path / "here.yaml", tmp_path / "there.yaml"
    assert tune.main([*robust, "--workers", "1", "--output", str(here)]) == 0
    assert tune.main([*robust, "--cluster", local_cluster.address, "--output", str(there)]) == 0
    assert tuned(there) == tuned(here)


def test_the_swarm_history_is_bitwise_the_same_on_the_cluster(local_cluster):
    problem = make_problem("u", terrain_seeds=(1, 2), horizon=0.5, workers=1)
    run = dict(algorithm="spso", particles=5, iterations=3, seed=2, init=problem.init,
               penalty=2.0 * problem.fitness.penalty)
    here = optimise(problem.fitness, problem.space.bounds, **run)
    with ClusterEvaluator(problem.fitness.terms(), local_cluster.address, chunk_size=2) as ev:
        there = optimise(None, problem.space.bounds, evaluate=ev, **run)
    np.testing.assert_array_equal(there.history, here.history)
    np.testing.assert_array_equal(there.best_position, here.best_position)
    assert there.best_fitness == here.best_fitness


def test_scenario_by_chunk_tasks_equal_one_call(local_cluster):
    problem = make_problem("u", terrain_seeds=(1, 2), horizon=0.5, workers=1)
    b = problem.space.bounds
    x = b.lower + np.random.default_rng(3).random((7, b.dim)) * b.span
    terms = problem.fitness.terms()
    with Cluster(local_cluster.address) as c:
        with ClusterEvaluator(terms, c, chunk_size=2) as ev:
            parts, tasks = ev.tasks(x)
            assert [len(p) for p in parts] == [2, 2, 3]          # no one-row chunk
            assert [j for j, _ in tasks] == [0, 0, 0, 1, 1, 1]   # every scenario x every chunk
            np.testing.assert_array_equal(ev(x), problem.fitness(x))
        worst = ClusterEvaluator(terms, c, chunk_size=3, combine=lambda parts: np.maximum.reduce(parts))
        np.testing.assert_array_equal(worst(x), np.maximum(terms[0](x), terms[1](x)))
        worst.close()
        assert c.map(abs, [-3, 2, -1]) == [3, 2, 1]          # results in the items' order
        assert c.client.status == "running"                 # an open Cluster is left to its owner


def test_a_worker_killed_mid_iteration_is_replaced_and_the_run_is_not_corrupted(local_cluster, tmp_path):
    args = ["u", "--particles", "4", "--iterations", "12", "--horizon", "2.0", "--quiet", "--terrain-seeds", "1", "2",
            "--no-early-stop"]   # as on the cluster: exact medians in the CSV
    clean = tmp_path / "clean.yaml"
    assert tune.main([*args, "--workers", "1", "--output", str(clean)]) == 0
    out = tmp_path / "killed.yaml"
    proc = tune_process(tmp_path, [*args, "--cluster", local_cluster.address, "--output", str(out)])
    try:
        wait_for_rows(proc, out.with_suffix(".csv"), 1)
        with Cluster(local_cluster.address) as c:
            deadline = time.monotonic() + 60
            while True:   # a worker that is running one of the run's chunk tasks right now
                busy = [w for w, keys in c.client.processing().items()
                        if any(str(k).startswith("crawler-chunk-") for k in keys)]
                if busy:
                    break
                assert proc.poll() is None and time.monotonic() < deadline, "no chunk task seen running"
                time.sleep(0.01)
            pid = c.client.run(os.getpid, workers=busy[:1])[busy[0]]
            done_before = rows_written(out.with_suffix(".csv"))
            os.kill(pid, signal.SIGKILL)
            _, err = proc.communicate(timeout=240)
            assert proc.returncode == 0, err
            assert done_before < 12   # killed while the run still had iterations to go
            c.client.wait_for_workers(2, timeout=120)   # the nanny started a new worker
            assert pid not in c.client.run(os.getpid).values()
    finally:
        stop(proc)
    assert "Restarting worker" in local_cluster.log()   # the kill hit a worker of this run
    assert tuned(out) == tuned(clean)


def test_ctrl_c_on_the_cluster_writes_the_best_gains_so_far(local_cluster, tmp_path):
    out = tmp_path / "interrupted.yaml"
    proc = tune_process(tmp_path, ["u", "--particles", "3", "--iterations", "100000", "--horizon", "0.3",
                                   "--quiet", "--cluster", local_cluster.address, "--output", str(out)])
    try:
        wait_for_rows(proc, out.with_suffix(".csv"), 2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    text = out.read_text()
    assert "INTERRUPTED (Ctrl-C)" in text and "Dask cluster at" in text
    load_gains_file(out)
    assert int(text.split("iterations: ")[1].split(" ")[0]) == len(history(out)) >= 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address, message", [
    ("nonsense", "expected tcp://HOST:PORT"),
    ("tcp://127.0.0.1:99999", "expected tcp://HOST:PORT"),
    ("FREE", "no Dask scheduler reachable at tcp://127.0.0.1:"),
])
def test_a_cluster_that_cannot_be_reached_is_refused_before_any_work(address, message, tmp_path, capsys,
                                                                      monkeypatch):
    monkeypatch.setattr(cluster_mod, "CONNECT_TIMEOUT", 2.0)
    out = tmp_path / "g.yaml"
    address = f"tcp://127.0.0.1:{_free_port()}" if address == "FREE" else address
    assert tune.main([*RUN, "--cluster", address, "--output", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".csv").exists()


def test_without_the_extra_the_message_names_it(local_cluster, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)   # import distributed -> ImportError
    assert tune.main([*RUN, "--cluster", local_cluster.address, "--output", str(tmp_path / "g.yaml")]) == 2
    assert "pip install 'crawler_sm_adrc[cluster]'" in capsys.readouterr().err


def test_workers_that_run_other_code_are_refused(local_cluster, monkeypatch):
    monkeypatch.setattr(cluster_mod, "code_digest", lambda: "0123456789abcdef")   # this side only
    with pytest.raises(ClusterError, match=r"differ from this machine.*crawler_sm_adrc .* \(here 0123456789abcdef\)"):
        Cluster(local_cluster.address)


@pytest.mark.slow
def test_compare_on_the_cluster_equals_in_process(local_cluster, tmp_path):
    base = ["--quick", "--paths", "u"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert compare.main([*base, "--workers", "1", "--out", str(a)]) == 0
    assert compare.main([*base, "--cluster", local_cluster.address, "--out", str(b)]) == 0
    for name in ("u_psma_sim.yaml", "u_spsma_sim.yaml"):
        assert load_gains_file(b / "gains" / name) == load_gains_file(a / "gains" / name)
    assert (b / "u_metrics.csv").read_text() == (a / "u_metrics.csv").read_text()   # the held-out trials

