"""The CAN bridge's command frames under a flood of foreign frames, idle and with two busy loops.

    python benchmarks/bench_can_flood.py [--seconds 10] [--rate 10000]

The bridge's TX thread and receive path (BusSupervisor + python-can Notifier + BridgeCore) on a
python-can ``virtual`` bus, a simulated board sending feedback at 2 x 100 Hz, and a flooder of
``--rate`` unknown/malformed/corrupted frames per second (test/canbus/test_flood.py's rig).
Printed per case: the longest gap between two command frames (what the board's own command
timeout sees; the period is 20 ms), p99 of the gaps, the periods the TX grid gave up, and the
flood rate the (Python) flooder achieved. Cases: not flooded / flooded, tracemalloc off / on
(the test runs with it on), the interpreter's GIL switch interval 5 ms (default) / 1 ms, each
idle and beside two busy loops. Numbers only, no asserts.

The flooder and the board are Python threads in the bridge's own process: they hold the GIL
that the TX thread needs to wake up, which a real bus (frames from other devices, in the
kernel) does not. The case "flooded, 1 ms switch interval" shows how much of the gap is that.
``--fifo N`` adds, beside the busy loops, that case with the rig's threads at SCHED_FIFO
priority N (``chrt -f N``, docs/realtime.md; root or an rtprio limit): what is left is the GIL.
"""

from __future__ import annotations

import argparse
import os
import sys
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "test"), str(ROOT / "test" / "canbus"), str(ROOT / "benchmarks")]

from loadgen import busy_loops, machine_speed  # noqa: E402
from test_flood import flood  # noqa: E402


def case(seconds: float, rate: int, trace: bool, switch: float, fifo: int = 0) -> dict:
    old, policy = sys.getswitchinterval(), (os.sched_getscheduler(0), os.sched_getparam(0))
    sys.setswitchinterval(switch)
    if fifo:   # the threads the rig starts from here on inherit it
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))
    try:
        r = flood(f"bench-flood-{uuid.uuid4().hex}", seconds, rate=rate, trace=trace)
    finally:
        sys.setswitchinterval(old)
        os.sched_setscheduler(0, *policy)
    return r


def gaps(r) -> str:
    return f"longest gap {1e3 * r['longest_gap']:6.1f} ms"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=int, default=10_000)
    ap.add_argument("--fifo", type=int, default=0)
    opts = ap.parse_args()
    cases = [("not flooded", 0, False, 0.005), ("flooded", opts.rate, False, 0.005),
             ("flooded, tracemalloc (as the test)", opts.rate, True, 0.005),
             ("flooded, switch interval 1 ms", opts.rate, False, 0.001)]
    for load in (0, 2):
        with busy_loops(load):
            print(f"== {'two busy loops' if load else 'idle'}: machine-speed loop {machine_speed():.2f} s")
            extra = [("flooded, 1 ms, SCHED_FIFO %d" % opts.fifo, opts.rate, False, 0.001, opts.fifo),
                     ("not flooded, SCHED_FIFO %d" % opts.fifo, 0, False, 0.001, opts.fifo)] \
                if load and opts.fifo else []
            for name, rate, trace, switch, *fifo in [c + (0,) for c in cases] + extra:
                r = case(opts.seconds, rate, trace, switch, fifo[0])
                achieved = sum(r["flooder"].sent.values()) / max(r["elapsed"], 1e-9)
                print(f"{name:38s} {gaps(r)}, {r['tx_sent']} frames in {r['tx_window']:.1f} s, "
                      f"{r['skipped']} periods given up, flood {achieved:7,.0f}/s, "
                      f"every board frame decoded: {r['core'].counters.rx == r['board_sent']}")


if __name__ == "__main__":
    main()
