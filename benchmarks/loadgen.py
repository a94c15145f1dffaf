"""Load for the benchmarks: busy loops beside a measurement, and the machine-speed loop.

    with busy_loops(2):      # two processes spinning ``while True: pass`` (a 2-core machine full)
        ...

The loops are child processes of the benchmark, ended by their own pid on exit.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time


def machine_speed() -> float:
    """Seconds for a fixed Python loop (0.15 s on a quiet development machine)."""
    t = time.perf_counter()
    sum(range(10_000_000))
    return time.perf_counter() - t


@contextlib.contextmanager
def busy_loops(n: int = 2):
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        time.sleep(0.5 if n else 0.0)
        yield procs
    finally:
        for p in procs:
            p.kill()
            p.wait()
