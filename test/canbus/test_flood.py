"""Foreign traffic: 10,000 unknown, malformed and corrupted frames per second on the bridge's bus.
The bridge must keep its TX grid (every tick of its own clock sent, or counted as given up, and
every frame sent seen on the bus by an observer), decode every frame the board sent, count every
foreign frame by reason, and keep its memory flat (tracemalloc).

Nothing here asserts how fast this machine is: the flooder and the board are test equipment
and may fall behind their schedules on a slow or busy machine; the bridge must still account
for all of it. The longest gap between two command frames (what the board's own timeout sees)
is printed; benchmarks/bench_can_flood.py measures it flooded and not, idle and loaded."""

import random
import threading
import time
import tracemalloc

import can
import pytest
from can.interfaces.virtual import VirtualBus

from can_support import DBC, MAPPING
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams
from crawler_sm_adrc.canbus.bus import BusSupervisor, run_tx_loop
from crawler_sm_adrc.canbus.codec import M8Codec
from crawler_sm_adrc.core.params import validate
from machine_speed import guard


class RestOfTheBus(VirtualBus):
    """One virtual-bus participant standing for every other node: the board and the foreign ones.

    Test equipment, so it puts each frame in the other participants' queues without python-can's
    per-receiver deepcopy: under tracemalloc that copy alone would cap the flood far below
    10,000 frames/s on this machine. The bridge's side is an ordinary VirtualBus. It also counts
    the bridge's command frames it receives (the TX rate, seen on the bus).
    """

    def __init__(self, channel):
        super().__init__(channel=channel)
        self.tx_seen = 0
        self.tx_times: list[float] = []          # send time of each command frame seen
        self.notifier = can.Notifier(self, [self._on], timeout=0.05)

    def send(self, msg, timeout=None):
        msg.timestamp = time.time()
        for q in self.channel:
            if q is not self.queue:
                q.put(msg)

    def _on(self, msg):
        if msg.arbitration_id == 0x200 and not msg.is_extended_id:
            self.tx_seen += 1
            self.tx_times.append(msg.timestamp)   # VirtualBus.send stamps it when sent

    def close(self):
        self.notifier.stop()
        self.shutdown()


class Board(threading.Thread):
    """Sends valid feedback for both sides at ``rate`` Hz, status at a tenth of it."""

    def __init__(self, bus, rate=100.0):
        super().__init__(daemon=True)
        self.bus, self.codec, self.period, self.sent = bus, M8Codec(DBC, MAPPING), 1.0 / rate, 0
        self.stop = threading.Event()

    def run(self):
        k, t = 0, time.monotonic()
        while not self.stop.is_set():
            for side in ("left", "right"):
                self.bus.send(self.codec.encode_feedback(side, 0.4, 3.0, 0, k))
                self.sent += 1
            if k % 10 == 0:
                self.bus.send(self.codec.encode_status(48.0, 0, k // 10))
                self.sent += 1
            k += 1
            t += self.period
            self.stop.wait(max(0.0, t - time.monotonic()))

    def close(self):
        self.stop.set()
        self.join()


class Flooder(threading.Thread):
    """``rate`` foreign frames per second, on schedule, of three kinds counted separately."""

    def __init__(self, bus, rate, seconds, seed=1):
        super().__init__(daemon=True)
        self.bus = bus
        self.rate, self.seconds = rate, seconds
        rng = random.Random(seed)
        codec = M8Codec(DBC, MAPPING)
        known = {0x200, 0x281, 0x282, 0x290}
        unknown = [can.Message(arbitration_id=i, data=rng.randbytes(rng.randint(0, 8)),
                               is_extended_id=ext)
                   for i, ext in ((rng.randrange(0x800), False) for _ in range(400)) if i not in known]
        unknown += [can.Message(arbitration_id=rng.randrange(0x800, 1 << 29), data=rng.randbytes(8))
                    for _ in range(100)]                               # 29-bit ids
        short = [can.Message(arbitration_id=0x281, data=rng.randbytes(n), is_extended_id=False)
                 for n in range(0, 8)]                                 # wrong DLC on a known id
        corrupt = []
        for k in range(50):                                            # bad checksum on a known id
            m = codec.encode_feedback("right", 0.1, 0.0, 0, k)
            m.data[7] ^= 0x5A
            corrupt.append(m)
        self.kinds = [("unknown", m) for m in unknown] + [("wrong_dlc", m) for m in short] * 5 + \
                     [("bad_checksum", m) for m in corrupt]
        rng.shuffle(self.kinds)
        self.sent = {"unknown": 0, "wrong_dlc": 0, "bad_checksum": 0}
        self.elapsed = 0.0

    def run(self):
        start = time.monotonic()
        n, total = 0, int(self.rate * self.seconds)
        if not total:                          # no flood: the same window, the board alone
            time.sleep(self.seconds)
        while n < total:
            due = min(total, int((time.monotonic() - start) * self.rate) + 50)
            while n < due:
                kind, msg = self.kinds[n % len(self.kinds)]
                self.bus.send(msg)
                self.sent[kind] += 1
                n += 1
            time.sleep(0.005)
        self.elapsed = time.monotonic() - start


def flood(channel, seconds, rate=10_000, trace=True):
    """Run the bridge's TX loop and receive path ``seconds`` under ``rate`` foreign frames/s
    (0: the board alone); ``trace``: tracemalloc on (the memory figures), which slows Python."""
    params = validate(BridgeParams, dict(interface="virtual", channel=channel, tx_rate_hz=50.0))
    core = BridgeCore(M8Codec(DBC, MAPPING), params)
    sup = BusSupervisor(core, lambda: can.Bus(interface="virtual", channel=channel))
    rest = RestOfTheBus(channel)
    board = Board(rest)
    stop = threading.Event()
    tx = threading.Thread(target=run_tx_loop, args=(core, sup, stop))
    tx.start()
    deadline = time.monotonic() + guard(5.0)
    while not core.bus_ok and time.monotonic() < deadline:
        time.sleep(0.005)
    board.start()
    time.sleep(0.3)
    if trace:
        tracemalloc.start()
    memory = (lambda: tracemalloc.get_traced_memory()[0]) if trace else (lambda: 0)
    try:
        flooder = Flooder(rest, rate, seconds)
        rx0, tx0, skip0, t0 = core.counters.rx, rest.tx_seen, core.tx_schedule.skipped, core.clock()
        sent0 = core.counters.tx
        flooder.start()
        time.sleep(min(1.0, seconds / 3))
        base = memory()
        samples, ages = [], []
        while flooder.is_alive():
            time.sleep(0.1)
            samples.append(memory())
            fb = core.feedback()
            ages.append(max(fb[side].age for side in ("left", "right")))
        flooder.join()
        rx1, skip1, t1, sent1 = core.counters.rx, core.tx_schedule.skipped, core.clock(), core.counters.tx
        total = sum(flooder.sent.values())
        counted = lambda: core.counters.unknown + core.counters.dropped_total()   # noqa: E731
        deadline = time.monotonic() + 120.0   # however slow this machine: it drains, then measures
        while counted() < total and time.monotonic() < deadline:   # the bridge drains its queue
            time.sleep(0.01)
        tx1 = rest.tx_seen
        end = memory()
    finally:
        if trace:
            tracemalloc.stop()
        board.close()
        deadline = time.monotonic() + guard(5.0)
        while core.counters.rx < board.sent and time.monotonic() < deadline:
            time.sleep(0.01)
        stop.set()
        tx.join(guard(5))
        deadline = time.monotonic() + guard(5.0)
        while rest.tx_seen < core.counters.tx and time.monotonic() < deadline:
            time.sleep(0.01)                                      # the observer drains its queue
        rest.close()
    times = rest.tx_times[tx0:tx1]
    return dict(core=core, flooder=flooder, rx=rx1 - rx0, tx=tx1 - tx0, tx_sent=sent1 - sent0,
                tx_seen_total=rest.tx_seen,
                skipped=skip1 - skip0, tx_window=t1 - t0, base=base, end=end,
                peak_growth=max(samples) - base, elapsed=flooder.elapsed, ages=ages,
                board_sent=board.sent,
                longest_gap=max(b - a for a, b in zip(times, times[1:])) if len(times) > 1 else None)


def check(result, seconds, rate):
    core, flooder, elapsed = result["core"], result["flooder"], result["elapsed"]
    assert sum(flooder.sent.values()) == int(rate * seconds)   # all sent (maybe late: it is Python)
    # every foreign frame counted under its reason
    c = core.counters
    assert c.unknown == flooder.sent["unknown"]
    assert c.dropped["wrong_dlc"] == flooder.sent["wrong_dlc"]
    assert c.dropped["bad_checksum"] == flooder.sent["bad_checksum"]
    assert c.dropped["stale_counter"] == 0
    # own frames: every feedback and status frame the board sent was decoded (none lost or
    # stale), and the feedback was mostly fresh (each sample: age of the older side)
    assert c.rx == result["board_sent"] and result["rx"] > 0
    # TX: each period of the bridge's own clock during the flood gave a frame, or was given up
    # and counted (a stall of more than two periods); +-3 for the window's edges (a catch-up
    # under way). Every frame sent, zeros included, was seen on the bus.
    periods = result["tx_window"] * core.params.tx_rate_hz
    assert abs(result["tx_sent"] + result["skipped"] - periods) <= 2 + 1, (result, periods)
    assert result["tx_seen_total"] == c.tx and c.tx_failed == 0
    print(f"flood {seconds:g} s: {int(rate * seconds) / elapsed:,.0f} foreign frames/s achieved, "
          f"{result['tx_sent']} command frames in {result['tx_window']:.2f} s "
          f"({result['skipped']} periods given up), longest gap between command frames "
          f"{1e3 * result['longest_gap']:.0f} ms, median feedback age "
          f"{1e3 * sorted(result['ages'])[len(result['ages']) // 2]:.0f} ms")
    # flat memory: once the queue is drained, what is traced is within 256 kB of the flood's start.
    # The peak is printed, not asserted: it is mostly the receive backlog (the virtual bus's queue
    # is unbounded), which is how far this machine let the receive thread fall behind.
    assert result["end"] - result["base"] < 256 * 1024, (result["base"], result["end"])
    print(f"peak traced growth during the flood {result['peak_growth'] / 1024:.0f} kB")


def test_flood_one_second(channel):
    check(flood(channel, 1.0), 1.0, 10_000)


@pytest.mark.slow
def test_flood_ten_seconds(channel):
    check(flood(channel, 10.0), 10.0, 10_000)
