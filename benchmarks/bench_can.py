"""CAN bridge timing. Prints numbers; asserts nothing.

    PYTHONPATH=. python benchmarks/bench_can.py [--quick]

1. track_cmd -> command frame latency: ``on_track_cmd`` + ``next_command`` (clamp, watchdog,
   slew, encode, checksum), median and p99, and the same up to the frame arriving at a second
   participant on a python-can virtual bus (targets: median under 1 ms);
2. decode throughput: ``M8Codec.decode`` alone, ``BridgeCore.on_frame`` (decode + accounting +
   odometry), and end to end through a virtual bus and a python-can Notifier (target: at least
   20,000 frames/s).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import can

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams  # noqa: E402
from crawler_sm_adrc.canbus.bus import BridgeListener  # noqa: E402
from crawler_sm_adrc.canbus.codec import M8Codec  # noqa: E402

DBC, MAPPING = ROOT / "config" / "m8.dbc", ROOT / "config" / "m8_mapping.yaml"


def percentiles(samples_us):
    s = sorted(samples_us)
    return statistics.median(s), s[min(len(s) - 1, int(0.99 * len(s)))]


def latency(n: int) -> None:
    clock = [0.0]
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(slew_rate=100.0), lambda: clock[0])
    core.bus_up()
    samples = []
    for k in range(n):
        clock[0] += 0.02
        t0 = time.perf_counter()
        core.on_track_cmd([3.0 + 1e-3 * (k % 7), -2.0])
        core.next_command()
        samples.append((time.perf_counter() - t0) * 1e6)
    med, p99 = percentiles(samples)
    print(f"track_cmd -> command frame (in process), {n} frames: median {med:6.1f} us, p99 {p99:6.1f} us")

    a = can.Bus(interface="virtual", channel="bench-latency")
    b = can.Bus(interface="virtual", channel="bench-latency")
    samples = []
    for k in range(n // 4):
        clock[0] += 0.02
        t0 = time.perf_counter()
        core.on_track_cmd([3.0, -2.0])
        a.send(core.next_command())
        b.recv(1.0)
        samples.append((time.perf_counter() - t0) * 1e6)
    med, p99 = percentiles(samples)
    print(f"track_cmd -> frame received on a virtual bus, {n // 4} frames: median {med:6.1f} us, p99 {p99:6.1f} us")
    a.shutdown()
    b.shutdown()


def throughput(n: int) -> None:
    sender = M8Codec(DBC, MAPPING)
    frames = [sender.encode_feedback("left" if k % 2 else "right", 0.5, 2.0, 0, k // 2) for k in range(n)]
    codec = M8Codec(DBC, MAPPING)
    t0 = time.perf_counter()
    for m in frames:
        codec.decode(m)
    dt = time.perf_counter() - t0
    print(f"M8Codec.decode, {n} feedback frames:            {n / dt:9.0f} frames/s ({dt / n * 1e6:.1f} us each)")

    unknown = [can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)] * n
    t0 = time.perf_counter()
    for m in unknown:
        codec.decode(m)
    dt = time.perf_counter() - t0
    print(f"M8Codec.decode, {n} unknown-id frames:          {n / dt:9.0f} frames/s")

    clock = [0.0]
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams(), lambda: clock[0])
    t0 = time.perf_counter()
    for m in frames:
        clock[0] += 0.005
        core.on_frame(m)
    dt = time.perf_counter() - t0
    print(f"BridgeCore.on_frame, {n} feedback frames:       {n / dt:9.0f} frames/s")

    # end to end: virtual bus -> Notifier thread -> BridgeListener -> BridgeCore
    core = BridgeCore(M8Codec(DBC, MAPPING), BridgeParams())
    tx = can.Bus(interface="virtual", channel="bench-throughput")
    rx = can.Bus(interface="virtual", channel="bench-throughput")
    fresh = [sender.encode_feedback("left" if k % 2 else "right", 0.5, 2.0, 0, k // 2 + n) for k in range(n)]
    for m in fresh:                      # queued first, so the timing is the receiving side's
        tx.send(m)
    done = threading.Event()
    listener = BridgeListener(core)
    t0 = time.perf_counter()
    notifier = can.Notifier(rx, [listener, lambda m: done.set() if core.counters.rx >= n else None],
                            timeout=0.05)
    done.wait(60)
    dt = time.perf_counter() - t0
    notifier.stop()
    print(f"virtual bus + Notifier + BridgeCore, {n} frames: {core.counters.rx / dt:9.0f} frames/s "
          f"(dropped {core.counters.dropped_total()})")
    tx.shutdown()
    rx.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames")
    args = ap.parse_args()
    n = 5000 if args.quick else 50000
    latency(n // 5)
    throughput(n)


if __name__ == "__main__":
    main()
