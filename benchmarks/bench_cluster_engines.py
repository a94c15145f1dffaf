"""Dask (distributed) against Ray as the engine of `crawler_tune --cluster`, measured here.

For each engine that is installed (the package needs only the chosen one, `.[cluster]`; the
other is installed by hand to rerun this comparison), on two workers on 127.0.0.1:
  - install size (the engine's distribution and every dependency it pulls in, on disk);
  - import time (a fresh interpreter, median of 3);
  - cluster start: a scheduler and two worker processes on this machine, until a client sees both
    workers (Dask: `dask scheduler` and `dask worker` as subprocesses; Ray: `ray.init`);
  - per-task overhead: a round trip of a task that evaluates a chunk of 50 particles of the real
    fitness (U path, 0.5 s horizon; the fitness sent to the workers once), minus the same call in
    this process; and a no-op task's round trip;
  - result order: 8 tasks that finish in reverse order come back in submission order;
  - failure: a worker process killed (SIGKILL) while it runs a task; the time until the task's
    result is back from a retry, and whether it is the right result.

    PYTHONPATH=. python benchmarks/bench_cluster_engines.py

Ray moves a cluster off the loopback address unless RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (see
docs/cluster.md): this bench sets that, so every engine here talks on 127.0.0.1 only.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import pickle
import re
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from crawler_sm_adrc.tuning.problem import make_problem  # noqa: E402

from bench_tuning import machine_speed  # noqa: E402 (this folder's scripts: one speed loop)

ENGINES = {"dask": "distributed", "ray": "ray"}


def _requirements(dist: md.Distribution) -> list[str]:
    out = []
    for req in dist.requires or []:
        if ";" in req and "extra ==" in req.split(";", 1)[1]:
            continue   # extras are not installed by `pip install <engine>`
        out.append(re.split(r"[ ;<>=!~\[(]", req, maxsplit=1)[0])
    return out


def install_size_mb(name: str) -> tuple[float, int]:
    """MB on disk of a distribution and its dependency closure, and how many distributions."""
    seen, todo, total = set(), [name], 0
    while todo:
        n = todo.pop().lower().replace("_", "-")
        if n in seen:
            continue
        try:
            dist = md.distribution(n)
        except md.PackageNotFoundError:
            continue
        seen.add(n)
        for f in dist.files or []:
            try:
                total += os.path.getsize(f.locate())
            except OSError:
                pass
        todo.extend(_requirements(dist))
    return total / 1e6, len(seen)


def import_time(module: str) -> float:
    code = f"import time;t=time.perf_counter();import {module};print(time.perf_counter()-t)"
    times = [float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  check=True, env=dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0"))
                   .stdout) for _ in range(3)]
    return float(np.median(times))


# --- the work a task does -------------------------------------------------------------------

def noop(x):
    return x


def slow_identity(args):
    delay, value = args
    time.sleep(delay)
    return value


def pid_after(delay):
    time.sleep(delay)
    return os.getpid()


def pid_file_then_sleep(path, delay):
    """Writes this worker's pid to ``path``, then sleeps: the bench kills the worker meanwhile."""
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(delay)
    return os.getpid()


def evaluate(term, rows):
    return term(rows)


def fitness_chunk():
    problem = make_problem("u", horizon=0.5, workers=1)
    b = problem.space.bounds
    rows = b.lower + np.random.default_rng(0).random((50, b.dim)) * b.span
    return problem.fitness, rows


def median_time(fn, n):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


# --- engines ---------------------------------------------------------------------------------

class DaskEngine:
    name = "dask"

    def start(self):
        # `dask scheduler` and two `dask worker` processes on 127.0.0.1, as a cluster of machines runs
        from distributed import Client

        from crawler_sm_adrc.tuning.cluster import LocalCluster

        self.cluster = LocalCluster(workers=2)
        self.client = Client(self.cluster.address, set_as_default=False)
        self.client.wait_for_workers(2, timeout=60)

    def put(self, obj):
        # a task's result, not scattered data: lost with a worker, the scheduler recomputes it
        return self.client.submit(pickle.loads, pickle.dumps(obj), pure=False)

    def call(self, fn, *args):
        return self.client.submit(fn, *args, pure=False).result()

    def map_ordered(self, fn, items):
        return self.client.gather(self.client.map(fn, items, pure=False))

    def worker_pids(self):
        return list(self.client.run(os.getpid).values())

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def result(self, fut):
        return fut.result(timeout=120)

    def results(self, futs):
        return self.client.gather(futs)

    def stop(self):
        self.client.close()
        self.cluster.close()


class RayEngine:
    name = "ray"

    def start(self):
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"   # keep the node on 127.0.0.1
        import ray

        self.ray = ray
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False,
                 configure_logging=False)
        self._remote = {}
        # workers start lazily: one round trip on each CPU makes "started" mean "ready to run"
        ray.get([ray.remote(num_cpus=1)(pid_after).remote(0.2) for _ in range(2)])

    def _r(self, fn):
        if fn not in self._remote:
            self._remote[fn] = self.ray.remote(num_cpus=1, max_retries=3)(fn)
        return self._remote[fn]

    def put(self, obj):
        return self.ray.put(obj)

    def call(self, fn, *args):
        return self.ray.get(self._r(fn).remote(*args))

    def map_ordered(self, fn, items):
        return self.ray.get([self._r(fn).remote(x) for x in items])

    def worker_pids(self):
        return sorted(set(self.ray.get([self._r(pid_after).remote(0.3) for _ in range(2)])))

    def submit(self, fn, *args):
        return self._r(fn).remote(*args)

    def result(self, fut):
        return self.ray.get(fut, timeout=120)

    def results(self, futs):
        return self.ray.get(futs, timeout=120)

    def stop(self):
        self.ray.shutdown()


def measure(engine) -> dict:
    out = {}
    t0 = time.perf_counter()
    engine.start()
    out["start_s"] = time.perf_counter() - t0
    try:
        term, rows = fitness_chunk()
        term(rows)
        local = median_time(lambda: term(rows), 15)
        ref = engine.put(term)
        expected = term(rows)
        for _ in range(3):   # warm both workers (a process's first evaluation costs ~1 s)
            for got in engine.results([engine.submit(evaluate, ref, rows) for _ in range(2)]):
                assert np.array_equal(np.asarray(got), expected), "the engine's fitness differs from this process's"
        remote = median_time(lambda: engine.call(evaluate, ref, rows), 15)
        out["chunk_local_ms"] = local * 1e3
        out["chunk_overhead_ms"] = (remote - local) * 1e3
        out["noop_ms"] = median_time(lambda: engine.call(noop, 1), 21) * 1e3
        items = [(0.05 * (8 - i), i) for i in range(8)]
        out["ordered"] = engine.map_ordered(slow_identity, items) == list(range(8))
        # failure: a task on a worker that is killed mid-task comes back from a retry
        marker = os.path.join(tempfile.mkdtemp(prefix="bench-cluster-"), "pid")
        fut = engine.submit(pid_file_then_sleep, marker, 1.0)
        deadline = time.monotonic() + 60
        while not os.path.exists(marker) and time.monotonic() < deadline:
            time.sleep(0.02)
        with open(marker) as f:
            victim = int(f.read())
        os.remove(marker)
        t1 = time.perf_counter()
        os.kill(victim, signal.SIGKILL)   # the worker that runs the task
        try:
            pid = engine.result(fut)
            assert pid != victim
            out["failure"] = f"retried, back {time.perf_counter() - t1:.1f} s after the kill (1 s task)"
        except Exception as exc:   # noqa: BLE001 - a bench reports what happened
            out["failure"] = f"FAILED: {type(exc).__name__}: {exc}"[:120]
    finally:
        engine.stop()
    return out


def main() -> int:
    speed0 = machine_speed()
    print(f"machine speed (sum(range(1e7)), best of 3): {speed0:.3f} s  (0.15 s quiet)")
    rows = []
    for name, module in ENGINES.items():
        try:
            version = md.version(module)
        except md.PackageNotFoundError:
            print(f"{name}: not installed, skipped (pip install {module})")
            continue
        size, ndist = install_size_mb(module)
        imp = import_time(module)
        res = measure(DaskEngine() if name == "dask" else RayEngine())
        rows.append((f"{name} {version}", size, ndist, imp, res))
        print(f"{name} {version}: measured (machine speed now {machine_speed():.3f} s)")
    if not rows:
        return 0
    print("\n| engine | install (MB, distributions) | import (s) | 2-worker cluster start (s) | "
          "fitness chunk here (ms) | per-task overhead, chunk (ms) | no-op round trip (ms) | "
          "results in order | worker killed mid-task |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, size, ndist, imp, r in rows:
        print(f"| {label} | {size:.0f} ({ndist}) | {imp:.2f} | {r['start_s']:.1f} | {r['chunk_local_ms']:.0f} | "
              f"{r['chunk_overhead_ms']:.1f} | {r['noop_ms']:.1f} | {'yes' if r['ordered'] else 'NO'} | "
              f"{r['failure']} |")
    print(f"\nmachine speed at the end: {machine_speed():.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
