"""The swarm's (scenario, chunk) tasks on a Dask cluster: the engine of ``--cluster ADDRESS``.

A :class:`Cluster` is a client of a running Dask scheduler (``dask scheduler`` on one machine,
``dask worker ADDRESS`` on each of the others; docs/cluster.md). :class:`ClusterEvaluator` is the
:class:`~.parallel.ChunkedPoolEvaluator` whose tasks run there: each task evaluates one chunk of
particles for one scenario (fitness term), and the results are gathered in task order, so a run
gives bitwise the same result in this process, over a local pool or on the cluster.

Why it survives a lost worker: every fitness term is sent to the cluster once, as the result of
a task (not as scattered data), so when the worker holding it dies the scheduler recomputes it
elsewhere; a chunk task that was running on it is run again on another worker (the scheduler
gives up on a task after ``distributed.scheduler.allowed-failures`` lost workers, 3 by default).
The tasks are pure functions of (term, chunk): a rerun gives the same numbers.

Dask is an optional extra (``pip install 'crawler_sm_adrc[cluster]'``); nothing else in the
package imports this module.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import platform
import re
import time
import uuid
from pathlib import Path as FilePath
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from .parallel import ChunkedPoolEvaluator

#: Seconds to reach the scheduler, and to wait for its first worker.
CONNECT_TIMEOUT = 30.0
#: Seconds the cluster may have no worker at all during a run before the run is abandoned.
NO_WORKER_TIMEOUT = 120.0
_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


class ClusterError(RuntimeError):
    """The cluster cannot run the tasks: not reachable, no worker, or workers that differ."""


def check_address(address: str) -> str:
    """``tcp://host:port`` (or ``host:port``, ``tls://host:port``) of a Dask scheduler."""
    m = _ADDRESS.match(address.strip()) if isinstance(address, str) else None
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ClusterError(f"cluster address {address!r}: expected tcp://HOST:PORT of a Dask scheduler "
                           "(the address `dask scheduler` prints, port 8786 by default)")
    return address.strip() if m.group(1) else f"tcp://{address.strip()}"


def code_digest() -> str:
    """SHA-256 of this package's Python source: workers must run the very same code."""
    top = FilePath(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(top.rglob("*.py")):
        h.update(str(f.relative_to(top)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def environment() -> dict[str, str]:
    """What must match between this machine and every worker for bitwise-equal results."""
    return {"crawler_sm_adrc": code_digest(), "numpy": np.__version__, "python": platform.python_version()}


def _load(blob: bytes):
    return pickle.loads(blob)


def _evaluate(term, rows: np.ndarray) -> np.ndarray:
    return np.asarray(term(rows), dtype=float)


class Cluster:
    """A client of the Dask scheduler at ``address``, checked before any work.

    Refuses (:class:`ClusterError`) a scheduler that is not reachable, that has no worker within
    ``timeout`` s, or whose workers run other code, numpy or Python than this machine (their
    results would differ). ``map(fn, items)`` runs ``fn`` on every item there and returns the
    results in the items' order. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, address: str, timeout: float | None = None):
        self.address = check_address(address)
        timeout = CONNECT_TIMEOUT if timeout is None else timeout
        self._checked: set[str] = set()
        try:
            from distributed import Client
        except ImportError as exc:
            raise ClusterError("--cluster needs Dask's 'distributed' package: "
                               "pip install 'crawler_sm_adrc[cluster]' (here and on every worker)") from exc
        try:
            self.client = Client(self.address, timeout=f"{timeout}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"no Dask scheduler reachable at {self.address} within {timeout:g} s "
                               f"({exc}); start one with `dask scheduler`") from exc
        try:
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except TimeoutError:
                raise ClusterError(f"the scheduler at {self.address} has no worker after {timeout:g} s: "
                                   f"start `dask worker {self.address}` on the worker machines") from None
            self.check_workers()
        except BaseException:
            self.client.close()
            raise

    def check_workers(self) -> None:
        """Refuse workers that run other code, numpy or Python: all of them on the first call, then
        those that joined since (a restarted worker has a new address and is checked again)."""
        new = [w for w in self.client.nthreads() if w not in self._checked]
        if not new:
            return
        here = environment()
        theirs = self.client.run(environment, workers=new, on_error="return")
        present = self.client.nthreads()
        for w, v in sorted(theirs.items()):
            if isinstance(v, BaseException) and w in present:   # (a worker that left meanwhile is not)
                raise ClusterError(f"worker {w} of {self.address} cannot run crawler_sm_adrc "
                                   f"({type(v).__name__}: {v}): install the same revision of the package "
                                   "on every worker")
        theirs = {w: v for w, v in theirs.items() if not isinstance(v, BaseException)}
        bad = [f"{w}: {', '.join(f'{k} {v.get(k)} (here {here[k]})' for k in here if v.get(k) != here[k])}"
               for w, v in sorted(theirs.items()) if v != here]
        if bad:
            raise ClusterError(f"workers of {self.address} differ from this machine, their results would "
                               "differ: " + "; ".join(bad) + " (install the same package revision, numpy "
                               "and Python on every worker)")
        self._checked.update(theirs)

    @property
    def workers(self) -> int:
        """Worker threads (task slots) of the cluster now."""
        return max(1, sum(self.client.nthreads().values()))

    def put(self, obj: Any):
        """``obj`` on the cluster as a task result (recomputed if its worker is lost), a future."""
        return self.client.submit(_load, pickle.dumps(obj), key=f"crawler-term-{uuid.uuid4().hex}", pure=False)

    def gather(self, futures: list, timeout: float = NO_WORKER_TIMEOUT) -> list:
        """The futures' results in order; waits while workers come and go, raises if none is left
        for ``timeout`` s, or a task's own exception."""
        from distributed import as_completed

        # Waits through as_completed (a polled condition), not Future.result(timeout=...), whose
        # timeout path in distributed can fail with UnboundLocalError on a loaded machine.
        pending, alone_since = list(futures), None
        while pending:
            try:
                for fut in as_completed(pending, loop=self.client.loop, timeout=2.0):
                    if fut.status == "error":
                        return self.client.gather(futures)   # raises the task's own exception
                pending = []
            except TimeoutError:
                pending = [f for f in pending if not f.done()]
                if self.client.nthreads():
                    alone_since = None
                elif alone_since is None:
                    alone_since = time.monotonic()
                elif time.monotonic() - alone_since > timeout:
                    raise ClusterError(f"the cluster at {self.address} has had no worker for {timeout:g} s") from None
        return self.client.gather(futures)

    def map(self, fn: Callable, items: Iterable) -> list:
        items = list(items)
        return self.gather(self.client.map(fn, items, key=[f"crawler-{uuid.uuid4().hex}" for _ in items],
                                           pure=False))

    def close(self) -> None:
        self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class ClusterEvaluator(ChunkedPoolEvaluator):
    """:class:`~.parallel.ChunkedPoolEvaluator` whose (term, chunk) tasks run on a Dask cluster.

    ``cluster``: an address (a :class:`Cluster` is opened, and closed by :meth:`close`) or an
    open :class:`Cluster` (left to its owner). The chunk sizes follow the cluster's worker threads
    when it connects, at least ``min_chunk`` rows. The terms are sent once, on the first call.
    """

    def __init__(self, objective: Callable | Sequence[Callable], cluster: "str | Cluster",
                 chunk_size: int | None = None, *, min_chunk: int = 1,
                 combine: Callable[[list], np.ndarray] | None = None):
        own = not isinstance(cluster, Cluster)
        self.cluster = Cluster(cluster) if own else cluster
        try:
            super().__init__(objective, workers=self.cluster.workers, chunk_size=chunk_size,
                             min_chunk=min_chunk, combine=combine)
        except BaseException:
            if own:
                self.cluster.close()
            raise
        self._own_cluster = own
        self._terms_on_cluster: list | None = None

    def run_tasks(self, tasks: list[tuple[int, np.ndarray]]) -> list:
        if self._terms_on_cluster is None:
            self._terms_on_cluster = [self.cluster.put(term) for term in self.terms]
        client = self.cluster.client
        self.cluster.check_workers()   # those that joined since the last iteration
        futures = [client.submit(_evaluate, self._terms_on_cluster[j], part, pure=False,
                                 key=f"crawler-chunk-{uuid.uuid4().hex}") for j, part in tasks]
        results = self.cluster.gather(futures)
        self.cluster.check_workers()   # and those that joined while it ran, before using its results
        return results

    def close(self) -> None:
        self._terms_on_cluster = None
        if self._own_cluster:
            self.cluster.close()

    def describe(self) -> str:
        return f"Dask cluster at {self.cluster.address} ({self.workers} worker threads)"


class LocalCluster:
    """A Dask scheduler and ``workers`` worker processes on 127.0.0.1, as subprocesses.

    The very commands a cluster of several machines runs (``dask scheduler``, ``dask worker``,
    each worker under its nanny, which restarts it if it dies), on this machine: for the tests,
    the benchmarks and trying ``--cluster`` out. ``address`` is the scheduler's. Use as a context
    manager: on exit every process it started is stopped (its own process group, by id).
    """

    def __init__(self, workers: int = 2, threads: int = 1, timeout: float = 60.0):
        import subprocess
        import sys
        import tempfile

        self._tmp = tempfile.TemporaryDirectory(prefix="crawler-dask-")
        self.scheduler_file = os.path.join(self._tmp.name, "scheduler.json")
        self.procs: list = []
        self.timeout = timeout
        common = dict(stdout=subprocess.DEVNULL, stderr=open(os.path.join(self._tmp.name, "log"), "ab"),
                      start_new_session=True, cwd=self._tmp.name)
        try:
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                 "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", self.scheduler_file], **common))
            self.address = self._wait_for_scheduler()
            for i in range(workers):
                self.procs.append(subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", self.address, "--host", "127.0.0.1",
                     "--nthreads", str(threads), "--nworkers", "1", "--no-dashboard", "--dashboard-address",
                     "127.0.0.1:0", "--name", f"local-{i}",
                     "--death-timeout", str(int(timeout)), "--local-directory", self._tmp.name], **common))
            with Cluster(self.address, timeout=timeout) as c:
                c.client.wait_for_workers(workers, timeout=timeout)
        except BaseException:
            self.close()
            raise
        finally:
            common["stderr"].close()   # the processes keep their own descriptor

    def _wait_for_scheduler(self) -> str:
        import json

        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.procs[0].poll() is not None:
                raise ClusterError(f"dask scheduler exited ({self.procs[0].returncode}); log in {self._tmp.name}")
            try:
                with open(self.scheduler_file) as f:
                    return json.load(f)["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.05)
        raise ClusterError(f"dask scheduler did not start within {self.timeout:g} s")

    def log(self) -> str:
        """What the scheduler and workers wrote (their stderr)."""
        try:
            return FilePath(self._tmp.name, "log").read_text(errors="replace")
        except OSError:
            return ""

    def close(self) -> None:
        import signal
        import subprocess

        for proc in reversed(self.procs):   # workers first, then the scheduler
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(timeout=15)
        self.procs = []
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
