"""python-can plumbing for the bridge: open, watch, reconnect, send, listen, capture.

- :func:`open_bus`: a ``can.Bus`` from (interface, channel, bitrate, extra kwargs); any failure
  becomes a :class:`BusUnavailable` whose message says which bus and why.
- :class:`Backoff`: the reconnect policy (pure: doubling delays up to a cap, reset on success).
- :class:`BridgeListener`: a ``can.Listener`` feeding received frames into :class:`BridgeCore`
  (thread-safe there) and recording receive errors instead of spinning on them.
- :class:`CanLog`: raw capture through python-can's writers (.asc/.blf/.log), size-rotated by
  ``can.SizedRotatingLogger``, flushed at least once a second.
- :class:`BusSupervisor`: keeps the bus open for a BridgeCore; detects open failures, send and
  receive errors, a dead Notifier thread and bus-off (``bus.state is BusState.ERROR``), reports
  them (``core.bus_down``), tears down and reopens with backoff, then ``core.bus_up``.
- :func:`run_tx_loop`: the TX thread body: steady ``tx_rate_hz`` command frames, supervision,
  and zero frames last when stopped.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import can
import yaml

from ..core.params import ParameterError
from .bridge import BridgeCore, BridgeParams

LOG = logging.getLogger(__name__)
LOG_SUFFIXES = (".asc", ".blf", ".log")


class BusUnavailable(RuntimeError):
    """A bus could not be opened; the message names interface, channel and cause."""


def parse_bus_options(text: str) -> dict[str, Any]:
    """The ``bus_options`` parameter (a YAML mapping, may be empty) as Bus keyword arguments."""
    if not text or not text.strip():
        return {}
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"bus_options: not valid YAML: {exc}") from exc
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise ParameterError(f"bus_options: must be a mapping of keyword arguments, got {text!r}")
    reserved = {"interface", "channel", "bitrate", "bustype"} & set(value)
    if reserved:
        raise ParameterError(f"bus_options: {sorted(reserved)} have their own parameters")
    return dict(value)


def open_bus(interface: str, channel: str, bitrate: int = 0, **options: Any) -> can.BusABC:
    """A python-can bus; ``bitrate`` 0 leaves it to the adapter. Raises :class:`BusUnavailable`."""
    kwargs = dict(options)
    if bitrate:
        kwargs["bitrate"] = int(bitrate)
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except Exception as exc:  # each backend raises its own types (OSError, CanError, ImportError...)
        at = f" at {bitrate} bit/s" if bitrate else ""
        raise BusUnavailable(f"cannot open {interface} bus on channel {channel!r}{at}: "
                             f"{type(exc).__name__}: {exc}") from exc


class Backoff:
    """Reconnect delays: ``initial``, then times ``factor`` each failure, at most ``maximum``."""

    def __init__(self, initial: float = 0.1, maximum: float = 5.0, factor: float = 2.0):
        if not (initial > 0 and maximum >= initial and factor >= 1):
            raise ValueError(f"Backoff needs 0 < initial <= maximum and factor >= 1, got "
                             f"initial={initial!r}, maximum={maximum!r}, factor={factor!r}")
        self.initial, self.maximum, self.factor = float(initial), float(maximum), float(factor)
        self.reset()

    def next_delay(self) -> float:
        delay = self._next
        self._next = min(self._next * self.factor, self.maximum)
        self.failures += 1
        return delay

    def reset(self) -> None:
        self._next = self.initial
        self.failures = 0


class BridgeListener(can.Listener):
    """Pushes every received frame into ``core.on_frame``; keeps the first receive error."""

    def __init__(self, core: BridgeCore, error_pause: float = 0.05):
        self.core = core
        self.error: Exception | None = None
        self._pause = error_pause

    def on_message_received(self, msg: can.Message) -> None:
        self.core.on_frame(msg)

    def on_error(self, exc: Exception) -> None:
        # Handled (the Notifier thread lives on) but recorded for the supervisor, which reopens
        # the bus; the pause keeps a recv that fails at once (adapter unplugged) from spinning.
        if self.error is None:
            self.error = exc
        time.sleep(self._pause)

    def stop(self) -> None:
        pass


class CanLog(can.Listener):
    """Every frame to ``path`` (.asc/.blf/.log), rotated at ``max_bytes`` (0: never)."""

    def __init__(self, path: str | Path, max_bytes: int = 0, flush_interval: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        path = Path(path).expanduser()
        if path.suffix.lower() not in LOG_SUFFIXES:
            raise ParameterError(f"can_log_file '{path}': the suffix must be one of {list(LOG_SUFFIXES)}")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._logger = can.SizedRotatingLogger(str(path), max_bytes=int(max_bytes))
        except OSError as exc:
            raise ParameterError(f"can_log_file '{path}': cannot write: {exc}") from exc
        self.path = path
        self._interval = flush_interval
        self._clock = clock
        self._last_flush = clock()
        self._lock = threading.Lock()
        self._stopped = False
        self.frames = 0

    @property
    def rollover_count(self) -> int:
        return self._logger.rollover_count

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            if self._stopped:
                return
            self._logger.on_message_received(msg)
            self.frames += 1
        self.flush_if_due()

    def flush_if_due(self, now: float | None = None) -> None:
        now = self._clock() if now is None else now
        if now - self._last_flush >= self._interval:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Push buffered frames to the OS, so a crash loses at most ``flush_interval`` of them."""
        with self._lock:
            if self._stopped:
                return
            writer = self._logger.writer
            if hasattr(writer, "_flush"):   # BLFWriter keeps a container buffer of its own
                writer._flush()
            writer.file.flush()
            self._last_flush = self._clock() if now is None else now

    def stop(self) -> None:
        with self._lock:
            if not self._stopped:
                self._stopped = True
                self._logger.stop()


def _notifier_alive(notifier: can.Notifier) -> bool:
    # python-can keeps its reader threads in a private list; a thread that ended while the
    # notifier was not stopped means the receive loop died.
    readers = getattr(notifier, "_readers", [])
    return all(r.is_alive() for r in readers if isinstance(r, threading.Thread))


class BusSupervisor:
    """Owns the bus of a :class:`BridgeCore`: opens it, watches it, reopens it with backoff.

    ``open_fn`` returns a new bus (or raises); call :meth:`poll` regularly (the TX loop does),
    :meth:`send` for each frame, :meth:`close` at the end (zero frames first).
    """

    def __init__(self, core: BridgeCore, open_fn: Callable[[], can.BusABC], *,
                 backoff: Backoff | None = None, log: CanLog | None = None,
                 clock: Callable[[], float] | None = None, notifier_timeout: float = 0.1,
                 send_timeout: float = 0.05):
        self.core = core
        self.open_fn = open_fn
        self.backoff = backoff or Backoff()
        self.log = log
        self.clock = clock or core.clock
        self.notifier_timeout = notifier_timeout
        self.send_timeout = send_timeout
        self.bus: can.BusABC | None = None
        self.notifier: can.Notifier | None = None
        self.listener: BridgeListener | None = None
        self.state = "closed"            # closed | connected | waiting (to reconnect)
        self.last_error = ""
        self.opens = 0
        self._retry_at = -float("inf")
        self._send_error: Exception | None = None
        self._lock = threading.RLock()

    @classmethod
    def from_params(cls, core: BridgeCore, params: BridgeParams | None = None, **kwargs) -> "BusSupervisor":
        """The supervisor the node uses: bus, backoff and capture from the bridge parameters."""
        p = params or core.params
        options = parse_bus_options(p.bus_options)
        log = CanLog(p.can_log_file, p.can_log_max_bytes, clock=kwargs.get("clock") or core.clock) \
            if p.can_log_file else None
        return cls(core, lambda: open_bus(p.interface, p.channel, p.bitrate, **options),
                   backoff=Backoff(p.reconnect_min, p.reconnect_max), log=log, **kwargs)

    # ------------------------------------------------------------------ supervision
    def poll(self, now: float | None = None) -> str:
        """Open when due, check health, reconnect on a fault; returns :attr:`state`."""
        now = self.clock() if now is None else now
        with self._lock:
            if self.bus is None:
                if now >= self._retry_at:
                    self._open(now)
            else:
                problem = self._health()
                if problem:
                    self._fail(problem, now)
        if self.log is not None:
            self.log.flush_if_due()
        return self.state

    def _health(self) -> str | None:
        if self._send_error is not None:
            return f"send failed: {type(self._send_error).__name__}: {self._send_error}"
        if self.listener.error is not None:
            return f"receive failed: {type(self.listener.error).__name__}: {self.listener.error}"
        if not _notifier_alive(self.notifier):
            exc = self.notifier.exception
            return "Notifier thread died" + (f": {type(exc).__name__}: {exc}" if exc else "")
        try:
            state = self.bus.state
        except Exception as exc:
            return f"cannot read bus state: {type(exc).__name__}: {exc}"
        if state is can.BusState.ERROR:
            return "bus-off (adapter reports BusState.ERROR)"
        return None

    def _open(self, now: float) -> None:
        try:
            bus = self.open_fn()
        except Exception as exc:
            self.last_error = str(exc)
            self.core.bus_down(self.last_error)
            self._retry_at = now + self.backoff.next_delay()
            self.state = "waiting"
            return
        self.bus, self._send_error = bus, None
        self.listener = BridgeListener(self.core)
        listeners: list = [self.listener] + ([self.log] if self.log is not None else [])
        try:
            self.notifier = can.Notifier(bus, listeners, timeout=self.notifier_timeout)
        except Exception as exc:
            self._fail(f"cannot start the Notifier: {exc}", now)
            return
        self.opens += 1
        self.backoff.reset()
        self.state = "connected"
        self.core.bus_up()

    def _fail(self, reason: str, now: float) -> None:
        LOG.warning("CAN bus fault: %s", reason)
        self.last_error = reason
        self.core.bus_down(reason)
        self._teardown()
        self._retry_at = now + self.backoff.next_delay()
        self.state = "waiting"

    def _teardown(self) -> None:
        notifier, bus = self.notifier, self.bus
        self.notifier = self.listener = self.bus = None
        if notifier is not None:
            try:
                notifier.stop(timeout=max(1.0, 3 * self.notifier_timeout))
            except Exception as exc:
                LOG.debug("notifier stop: %s", exc)
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:
                LOG.debug("bus shutdown: %s", exc)

    # ------------------------------------------------------------------ sending
    def send(self, msg: can.Message) -> bool:
        """Send one frame; False (and a fault for the next :meth:`poll`) if it failed."""
        bus = self.bus
        if bus is None or self._send_error is not None:
            return False
        try:
            bus.send(msg, timeout=self.send_timeout)
        except Exception as exc:
            self._send_error = exc
            self.core.count_tx(False)
            return False
        self.core.count_tx(True)
        if self.log is not None:
            msg.timestamp = time.time()
            msg.is_rx = False
            self.log.on_message_received(msg)
        return True

    def close(self, zero_frames: int = 0) -> int:
        """Send ``zero_frames`` zero commands (if the bus is up), then close; returns how many went."""
        sent = 0
        with self._lock:
            for _ in range(zero_frames):
                sent += self.send(self.core.zero_command())
            self._teardown()
            self.core.bus_down("closed", fault=False)
            self.state = "closed"
        if self.log is not None:
            self.log.stop()
        return sent


def run_tx_loop(core: BridgeCore, supervisor: BusSupervisor, stop: threading.Event) -> int:
    """Send command frames at ``tx_rate_hz`` until ``stop`` is set, then the zero frames.

    Runs in a thread of its own (wall-clock steady, unaffected by ROS sim time or a busy
    executor). Returns the number of zero frames sent at the end.
    """
    clock = core.clock
    while not stop.is_set():
        now = clock()
        supervisor.poll(now)
        # While the bus is down no frame is built: the alive counter counts frames put on the
        # bus, so the board sees it step by one across a reconnect.
        if core.tx_schedule.due(now) and supervisor.state == "connected":
            supervisor.send(core.next_command(now))
        stop.wait(core.tx_schedule.wait_time(clock()))
    return supervisor.close(core.params.shutdown_zero_frames)
