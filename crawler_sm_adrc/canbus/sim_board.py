"""A simulated TrongLong M8 board: a python-can participant speaking the same DBC as the bridge.

It takes command frames (checked like the real board would: DLC, checksum, alive counter), drives
a plant with them (``plant.step(u_left, u_right)`` at ``plant.dt``; ``plant.v_left``,
``plant.v_right`` track speeds, optional ``plant.i_left``/``i_right`` currents and
``plant.input_mode``), and sends motor feedback (default 100 Hz) and board status (10 Hz). Like a
real board it zeroes its motors when commands stop for ``command_timeout`` or carry the wrong
mode, and says so in its status fault bits (by the names ``command_timeout`` and
``mode_rejected`` in the mapping, if the mapping has them).

Faults to inject (:class:`BoardFaults`): drop a fraction of the frames it sends, corrupt the
checksum of a fraction, fixed fault bits per side and in the status, and a silent period.

As a script (``m8_sim_board``) it runs :class:`~crawler_sm_adrc.core.plant.CrawlerPlant` on any
python-can bus (``--interface remote --channel ws://127.0.0.1:54701/`` with python-can-remote
here, ``socketcan``/``vcan0`` on Linux) and prints its counters as JSON when it stops.
"""

from __future__ import annotations

from .. import cli  # noqa: I001 (first: Ctrl-C and missing packages as one line)

import argparse
import json
import math
import random
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable

import can

from ..core.params import ParameterError, spec, validate
from .bridge import RateSchedule
from .codec import CommandFrame, M8Codec, Rejection
from .mapping import SIDES


@dataclass(frozen=True)
class BoardFaults:
    """What the simulated board does wrong, on purpose."""

    drop_fraction: float = spec(0.0, lo=0.0, hi=1.0, doc="fraction of sent frames silently dropped")
    bad_checksum_fraction: float = spec(0.0, lo=0.0, hi=1.0,
                                        doc="fraction of sent frames (with a checksum) corrupted")
    left_faults: int = spec(0, lo=0, doc="fault bits always set in the left feedback")
    right_faults: int = spec(0, lo=0, doc="fault bits always set in the right feedback")
    status_faults: int = spec(0, lo=0, doc="fault bits always set in the status frame")
    silence_start: float = spec(0.0, lo=0.0, unit="s", doc="board time at which it stops sending")
    silence_duration: float = spec(0.0, lo=0.0, unit="s", doc="how long it sends nothing (0: never)")
    seed: int = spec(0, doc="random seed of drops and corruption")


class SimBoard:
    """The board on ``bus``; drive it with :meth:`handle` + :meth:`tick` or run it in a thread."""

    def __init__(self, bus: can.BusABC, codec: M8Codec, plant, *, feedback_rate_hz: float = 100.0,
                 status_rate_hz: float = 10.0, command_timeout: float = 0.25, battery: float = 48.0,
                 battery_resistance: float = 0.02, faults: BoardFaults = BoardFaults(),
                 clock: Callable[[], float] = time.monotonic):
        if not (command_timeout > 0 and feedback_rate_hz > 0 and status_rate_hz > 0):
            raise ValueError("feedback_rate_hz, status_rate_hz and command_timeout must be positive")
        self.bus, self.codec, self.plant, self.faults = bus, codec, plant, faults
        self.clock = clock
        self.input_mode = getattr(plant, "input_mode", "voltage")
        self.command_timeout = command_timeout
        self.battery, self.battery_resistance = battery, battery_resistance
        self._fb_rate, self._st_rate = feedback_rate_hz, status_rate_hz
        self._rng = random.Random(faults.seed)
        status_bits = {name: bit for bit, name in codec.mapping.frames["status"].fault_bits.items()}
        self._bit = lambda name: 1 << status_bits[name] if name in status_bits else 0
        self._cmd: CommandFrame | None = None
        self._cmd_time = -math.inf
        self._start: float | None = None
        self._plant_time = 0.0
        self._fb_sched = self._st_sched = None
        self._counters = {"left": 0, "right": 0, "status": 0}
        self.u = (0.0, 0.0)
        self.status_flags = 0
        self.received = 0                 # command frames accepted
        self.rejected: Counter[str] = Counter()
        self.sent = self.dropped = self.corrupted = self.silenced = self.send_errors = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ------------------------------------------------------------------ receive
    def handle(self, msg: can.Message, now: float | None = None):
        """Take one received frame; command frames become the motors' input."""
        event = self.codec.decode(msg)
        if isinstance(event, Rejection):
            self.rejected[event.reason.value] += 1
        elif isinstance(event, CommandFrame):
            self.received += 1
            self._cmd, self._cmd_time = event, self.clock() if now is None else now
        return event

    def _input(self, now: float) -> tuple[float, float, int]:
        """Motor input and board fault flags for the present command."""
        flags = self.faults.status_faults
        cmd = self._cmd
        if cmd is None or now - self._cmd_time > self.command_timeout:
            return 0.0, 0.0, flags | self._bit("command_timeout")
        if cmd.mode != self.input_mode:
            return 0.0, 0.0, flags | self._bit("mode_rejected")
        if not cmd.enable:
            return 0.0, 0.0, flags
        return cmd.left, cmd.right, flags

    # ------------------------------------------------------------------ time
    def tick(self, now: float | None = None) -> int:
        """Advance the plant to ``now`` and send the frames due; returns frames put on the bus."""
        now = self.clock() if now is None else now
        if self._start is None:
            self._start = self._plant_time = now
            self._fb_sched = RateSchedule(self._fb_rate, now)
            self._st_sched = RateSchedule(self._st_rate, now)
        ul, ur, self.status_flags = self._input(now)
        self.u = (ul, ur)
        dt = self.plant.dt
        steps = int((now - self._plant_time) / dt + 1e-9)
        if steps > round(1.0 / dt):      # paused for over a second (debugger, suspended): resync
            steps, self._plant_time = 1, now - dt
        for _ in range(steps):
            self.plant.step(ul, ur)
        self._plant_time += steps * dt
        out = 0
        if self._fb_sched.due(now):
            for side in SIDES:
                current = getattr(self.plant, f"i_{side}", 0.0)
                current = float(current) if math.isfinite(current) else 0.0
                msg = self.codec.encode_feedback(side, float(getattr(self.plant, f"v_{side}")), current,
                                                 getattr(self.faults, f"{side}_faults"),
                                                 self._next(side))
                out += self._send(msg, now)
        if self._st_sched.due(now):
            current = sum(abs(getattr(self.plant, f"i_{s}", 0.0)) for s in SIDES)
            battery = self.battery - self.battery_resistance * current
            out += self._send(self.codec.encode_status(battery, self.status_flags, self._next("status")), now)
        return out

    def _next(self, key: str) -> int:
        c = self._counters[key]
        self._counters[key] = c + 1
        return c

    def _send(self, msg: can.Message, now: float) -> int:
        f = self.faults
        t = now - self._start
        if f.silence_duration > 0 and f.silence_start <= t < f.silence_start + f.silence_duration:
            self.silenced += 1
            return 0
        if f.drop_fraction and self._rng.random() < f.drop_fraction:
            self.dropped += 1
            return 0
        if f.bad_checksum_fraction and self._rng.random() < f.bad_checksum_fraction:
            spec_ = next(s for s in self.codec.mapping.frames.values() if s.frame_id == msg.arbitration_id)
            if spec_.checksum_byte is not None:
                msg.data[spec_.checksum_byte] ^= 0xA5
                self.corrupted += 1
        try:
            self.bus.send(msg)
        except can.CanError:
            self.send_errors += 1
            return 0
        self.sent += 1
        return 1

    # ------------------------------------------------------------------ threads
    def run(self, stop: threading.Event, duration: float = 0.0) -> None:
        """Receive and tick until ``stop`` is set (or ``duration`` s have passed, if > 0)."""
        end = self.clock() + duration if duration > 0 else math.inf
        self.tick()
        while not stop.is_set() and self.clock() < end:
            now = self.clock()
            wait = min(self._fb_sched.wait_time(now), self._st_sched.wait_time(now), 0.05)
            try:
                msg = self.bus.recv(timeout=wait) if wait > 0 else self.bus.recv(timeout=0.0)
            except can.CanError:
                msg = None
                stop.wait(0.01)
            if msg is not None:
                self.handle(msg)
            self.tick()

    def start(self) -> "SimBoard":
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, args=(self._stop,), name="m8-sim-board",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def summary(self) -> dict:
        return dict(received=self.received, rejected=dict(self.rejected), sent=self.sent,
                    dropped=self.dropped, corrupted=self.corrupted, silenced=self.silenced,
                    send_errors=self.send_errors, x=float(self.plant.x), y=float(self.plant.y),
                    theta=float(self.plant.theta), v_left=float(self.plant.v_left),
                    v_right=float(self.plant.v_right))


def _parser() -> argparse.ArgumentParser:
    p = cli.parser("m8_sim_board", __doc__.split("\n\n")[0])
    p.add_argument("--interface", default="virtual", help="python-can interface (default: virtual)")
    p.add_argument("--channel", default="m8", help="python-can channel (default: m8)")
    p.add_argument("--bitrate", type=int, default=0, help="bit/s (0: adapter default)")
    p.add_argument("--rate", type=float, default=100.0, help="feedback frames per second per side")
    p.add_argument("--status-rate", type=float, default=10.0, help="status frames per second")
    p.add_argument("--dbc", default="config/m8.dbc", help="DBC file (relative: package share)")
    p.add_argument("--mapping", default="config/m8_mapping.yaml", help="mapping file (relative: package share)")
    p.add_argument("--mode", choices=("voltage", "speed"), default="voltage", help="plant input mode")
    p.add_argument("--plant", default="", help="plant preset name or YAML (default: PlantParams defaults)")
    p.add_argument("--command-timeout", type=float, default=0.25, help="board watchdog, s")
    p.add_argument("--battery", type=float, default=48.0, help="battery voltage, V")
    p.add_argument("--drop", type=float, default=0.0, help="fraction of frames dropped")
    p.add_argument("--bad-checksum", type=float, default=0.0, help="fraction of frames with a bad checksum")
    p.add_argument("--fault-left", type=lambda s: int(s, 0), default=0, help="left fault bits (e.g. 0x1)")
    p.add_argument("--fault-right", type=lambda s: int(s, 0), default=0, help="right fault bits")
    p.add_argument("--status-faults", type=lambda s: int(s, 0), default=0, help="status fault bits")
    p.add_argument("--silence", nargs=2, type=float, metavar=("START", "DURATION"), default=(0.0, 0.0),
                   help="send nothing from START s for DURATION s")
    p.add_argument("--seed", type=int, default=0, help="seed of drops and corruption")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run until signalled)")
    return p


def main(argv: list[str] | None = None) -> int:
    return cli.run("m8_sim_board", lambda: _main(argv))


def _main(argv) -> int:
    args = _parser().parse_args(cli.ignore_ros_args("m8_sim_board", sys.argv[1:] if argv is None else argv))
    from ..core.plant import CrawlerPlant, PlantParams, load_plant_params
    from .bus import BusUnavailable, open_bus

    try:
        faults = validate(BoardFaults, dict(
            drop_fraction=args.drop, bad_checksum_fraction=args.bad_checksum,
            left_faults=args.fault_left, right_faults=args.fault_right,
            status_faults=args.status_faults, silence_start=args.silence[0],
            silence_duration=args.silence[1], seed=args.seed), where="m8_sim_board")
        codec = M8Codec(args.dbc, args.mapping)
        params = load_plant_params(args.plant) if args.plant else PlantParams()
        plant = CrawlerPlant(params, None, 1.0 / args.rate, input_mode=args.mode)
        bus = open_bus(args.interface, args.channel, args.bitrate)
    except (ParameterError, ValueError, BusUnavailable) as exc:
        print(f"m8_sim_board: {exc}", file=sys.stderr)
        return 2
    board = SimBoard(bus, codec, plant, feedback_rate_hz=args.rate, status_rate_hz=args.status_rate,
                     command_timeout=args.command_timeout, battery=args.battery, faults=faults)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"m8_sim_board: {args.interface} {args.channel}, feedback {args.rate:g} Hz, "
          f"status {args.status_rate:g} Hz, {args.mode} mode", file=sys.stderr, flush=True)
    try:
        board.run(stop, args.duration)
    finally:
        bus.shutdown()
    print(json.dumps(board.summary()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
