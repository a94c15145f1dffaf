"""The remote bus's share of the bridge's longest command gap: python-can-remote on 127.0.0.1
against the in-process ``virtual`` bus, flooded and not, idle and beside two busy loops.

    python benchmarks/bench_can_remote.py [--seconds 8] [--rate 10000]

The bridge's TX thread and receive path (BusSupervisor + python-can Notifier + BridgeCore, as
benchmarks/bench_can_flood.py) send command frames at 50 Hz. Three more participants are on the
same bus: a board (feedback 2 x 100 Hz, status 10 Hz), a flooder of ``--rate`` foreign frames
per second (unknown, malformed and corrupted: test/canbus/test_flood.py's mix) and an observer
that takes each command frame's arrival time. Cases:

- ``virtual``: every participant a python-can ``virtual`` bus in this process;
- ``remote``: the same participants in this process, each a python-can-remote client of a
  server on 127.0.0.1 (a separate process, as test/nodes/test_can_chain.py runs it);
- ``remote, peers apart``: the board, flooder and observer in a second process, so that the
  bridge's process holds only the bridge (and its remote client), as two programs on a bus;
- ``filters``: the flooded case again with every participant's ``can_filters`` set to the
  frames it reads (the bridge: the board's ids and 0x200; its ``bus_options`` parameter,
  docs/realtime.md): foreign ids are then dropped before the bridge's Python sees them (in the
  server for python-can-remote, in the kernel on socketcan; in Bus.recv, still in the bridge's
  process, for virtual).

Printed per case: the longest gap between two command frames as sent (TX thread, just after
``send`` returned) and as received (observer), the remote bus's share (received minus sent),
the worst single frame latency (received minus sent, CLOCK_MONOTONIC, shared by the processes),
and the flood rate achieved. The difference between the cases is the bus: the rig is the same.
Numbers only, no asserts; the machine-speed loop is printed beside each block.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "test"), str(ROOT / "test" / "canbus"), str(ROOT / "benchmarks")]

import can  # noqa: E402

import can_support  # noqa: E402
from can_support import DBC, MAPPING  # noqa: E402
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams  # noqa: E402
from crawler_sm_adrc.canbus.bus import BusSupervisor, run_tx_loop  # noqa: E402
from crawler_sm_adrc.canbus.codec import M8Codec  # noqa: E402
from crawler_sm_adrc.core.params import validate  # noqa: E402
from loadgen import busy_loops, machine_speed  # noqa: E402
from test_flood import Board, Flooder  # noqa: E402

COMMAND_ID = 0x200
# ``can_filters`` per participant (python-can: in the kernel on socketcan, in the server's bus
# for python-can-remote, in Bus.recv for virtual): the bridge takes the board's frames
# (feedback 0x281/0x282, status 0x290: config/m8.dbc) and 0x200 (another commander is counted);
# the observer takes 0x200; the board and the flooder read nothing.
STD = 0x7FF
BRIDGE_FILTERS = [dict(can_id=i, can_mask=STD, extended=False) for i in (0x200, 0x281, 0x282, 0x290)]
OBSERVER_FILTERS = [dict(can_id=COMMAND_ID, can_mask=STD, extended=False)]
NOTHING = [dict(can_id=0, can_mask=(1 << 29) - 1, extended=True)]


def alive(msg) -> int:
    return msg.data[6] & 0x0F              # CMD_AliveCounter: bits 48..51 (config/m8.dbc)


class Observer:
    """Arrival time (monotonic) and alive counter of every command frame on ``bus``."""

    def __init__(self, bus):
        self.bus, self.times, self.counters = bus, [], []
        self.notifier = can.Notifier(bus, [self._on], timeout=0.05)

    def _on(self, msg):
        if msg.arbitration_id == COMMAND_ID and not msg.is_extended_id:
            self.times.append(time.monotonic())
            self.counters.append(alive(msg))

    def close(self):
        self.notifier.stop()


class Peers:
    """Board, flooder and observer on buses from ``open_bus``; ``run(seconds)`` floods."""

    def __init__(self, open_bus, rate, filters=False):
        self.buses = [open_bus(NOTHING if filters else None) for _ in range(2)] + \
                     [open_bus(OBSERVER_FILTERS if filters else None)]
        self.board = Board(self.buses[0])
        self.observer = Observer(self.buses[2])
        self.rate = rate

    def start(self):
        self.board.start()

    def flood(self, seconds):
        flooder = Flooder(self.buses[1], self.rate, seconds)
        flooder.start()
        flooder.join()
        return sum(flooder.sent.values()) / max(flooder.elapsed, 1e-9)

    def close(self):
        self.board.close()
        time.sleep(0.3)                      # the last command frames arrive
        self.observer.close()
        for b in self.buses:
            b.shutdown()


def timed(bus, sent_times):
    """``bus`` whose every command frame's send time (after send returned) is kept."""
    send = bus.send

    def send_and_time(msg, timeout=None):
        send(msg, timeout)
        if msg.arbitration_id == COMMAND_ID:
            sent_times.append((time.monotonic(), alive(msg)))
    bus.send = send_and_time
    return bus


def longest_gap(times):
    return max((b - a for a, b in zip(times, times[1:])), default=float("nan"))


def run_case(kind: str, seconds: float, rate: int, filters: bool = False) -> dict:
    """One case: ``kind`` 'virtual', 'remote' or 'remote, peers apart'; ``filters``: every
    participant's can_filters set to what it reads."""
    server = can_support.can_remote_server() if kind != "virtual" else None
    url = server.__enter__() if server else None
    channel = f"bench-remote-{uuid.uuid4().hex}"
    def open_bus(can_filters=None):
        if kind == "virtual":
            return can.Bus(interface="virtual", channel=channel, can_filters=can_filters)
        return can.Bus(interface="remote", channel=url, can_filters=can_filters)
    sent: list[float] = []
    core = BridgeCore(M8Codec(DBC, MAPPING), validate(BridgeParams, dict(tx_rate_hz=50.0)))
    sup = BusSupervisor(core, lambda: timed(open_bus(BRIDGE_FILTERS if filters else None), sent))
    stop = threading.Event()
    tx = threading.Thread(target=run_tx_loop, args=(core, sup, stop))
    peers = proc = None
    try:
        tx.start()
        deadline = time.monotonic() + 30.0
        while not core.bus_ok and time.monotonic() < deadline:
            time.sleep(0.01)
        if kind == "remote, peers apart":
            proc = subprocess.Popen([sys.executable, __file__, "--peers", url, "--seconds", str(seconds),
                                     "--rate", str(rate), *(["--filters"] if filters else [])],
                                    stdout=subprocess.PIPE, text=True)
            out = json.loads(proc.communicate(timeout=600)[0].strip().splitlines()[-1])
            received, achieved = list(zip(out["times"], out["counters"])), out["achieved"]
        else:
            peers = Peers(open_bus, rate, filters)
            peers.start()
            time.sleep(0.5)
            achieved = peers.flood(seconds) if rate else (time.sleep(seconds) or 0.0)
            peers.close()
            received = list(zip(peers.observer.times, peers.observer.counters))
    finally:
        stop.set()
        tx.join(10)
        if server:
            server.__exit__(None, None, None)
    lat, matched = latencies(sent, received)
    return dict(sent_gap=longest_gap([t for t, _ in matched]),
                received_gap=longest_gap([t for t, _ in received]),
                max_latency=max(lat) if lat else float("nan"), frames=len(received),
                decoded=core.counters.rx, unknown=core.counters.unknown,
                matched=len(matched),
                achieved=achieved, skipped=core.tx_schedule.skipped)


def latencies(sent, received):
    """Per frame, received minus sent, and the sent frames the observer received: matched in
    order from the first one received, by alive counter (the last frame sent before it with its
    counter), then one for one (the observer sees every frame from its start on, in order; a
    counter that does not match ends the comparison)."""
    if not received:
        return [], []
    t0, c0 = received[0]
    k = max(i for i, (t, c) in enumerate(sent) if c == c0 and t <= t0)
    lat, matched = [], []
    for (ts, cs), (tr, cr) in zip(sent[k:], received):
        if cs != cr:
            break
        lat.append(tr - ts)
        matched.append((ts, cs))
    return lat, matched


def peers_main(url: str, seconds: float, rate: int, filters: bool) -> None:
    """The second process: board, flooder and observer on the remote bus; JSON on stdout."""
    peers = Peers(lambda f=None: can.Bus(interface="remote", channel=url, can_filters=f), rate, filters)
    peers.start()
    time.sleep(0.5)
    achieved = peers.flood(seconds) if rate else (time.sleep(seconds) or 0.0)
    peers.close()
    print(json.dumps(dict(times=peers.observer.times, counters=peers.observer.counters,
                          achieved=achieved)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rate", type=int, default=10_000)
    ap.add_argument("--peers", default="", help=argparse.SUPPRESS)   # the second process
    ap.add_argument("--filters", action="store_true", help=argparse.SUPPRESS)
    opts = ap.parse_args()
    if opts.peers:
        peers_main(opts.peers, opts.seconds, opts.rate, opts.filters)
        return
    print("longest command gap (period 20 ms): as sent / as received; remote share = received "
          "- sent; worst frame latency")
    for load in (0, 2):
        with busy_loops(load):
            print(f"== {'two busy loops' if load else 'idle'}: machine-speed loop {machine_speed():.2f} s")
            for kind in ("virtual", "remote", "remote, peers apart"):
                for rate, filters in ((0, False), (opts.rate, False), (opts.rate, True)):
                    r = run_case(kind, opts.seconds, rate, filters)
                    name = f"{kind}, {'flooded' if rate else 'not flooded'}{', filters' if filters else ''}"
                    print(f"{name:41s} sent {1e3 * r['sent_gap']:6.1f} ms, received "
                          f"{1e3 * r['received_gap']:6.1f} ms, remote share "
                          f"{1e3 * (r['received_gap'] - r['sent_gap']):6.1f} ms, worst latency "
                          f"{1e3 * r['max_latency']:6.1f} ms, {r['matched']}/{r['frames']} frames, "
                          f"{r['skipped']} periods given up, flood {r['achieved']:7,.0f}/s, "
                          f"bridge decoded {r['decoded']}, unknown {r['unknown']}",
                          flush=True)
            print(f"   machine-speed loop after: {machine_speed():.2f} s")


if __name__ == "__main__":
    main()
