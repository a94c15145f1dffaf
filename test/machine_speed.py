"""How much slower this machine is just now than a quiet one: the factor by which the tests'
hang guards (wall-clock limits that only stop a test that would otherwise wait forever) are
stretched, so a busy or slow computer is never taken for a hang. No test asserts this figure.

The loop is the project's speed loop (``sum(range(10_000_000))``, about 0.15 s quiet) at a tenth
of its length; it is measured again when the last reading is older than ``_REFRESH`` s, since
the load on a shared machine comes and goes."""

from __future__ import annotations

import time

QUIET = 0.015          # s: ``sum(range(1_000_000))`` on a quiet computer of the kind CI uses
MAX_FACTOR = 10.0      # a guard stretched further than this is waiting for a hang anyway
_REFRESH = 20.0        # s
_last = [float("-inf"), 1.0]     # monotonic time of the reading, factor


def speed_factor() -> float:
    """This machine's slowness against a quiet one, at least 1 and at most ``MAX_FACTOR``."""
    now = time.monotonic()
    if now - _last[0] > _REFRESH:
        t = time.perf_counter()
        sum(range(1_000_000))
        _last[:] = [now, min(MAX_FACTOR, max(1.0, (time.perf_counter() - t) / QUIET))]
    return _last[1]


def guard(seconds: float) -> float:
    """A hang guard of ``seconds`` on a quiet machine, stretched by :func:`speed_factor`."""
    return seconds * speed_factor()
