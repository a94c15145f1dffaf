"""Test doubles for the CAN tests (test/canbus and the node tests): a clock, a bus that fails on
demand, a tiny track model, mapping/DBC variants written to a temporary directory, and a
python-can-remote server on 127.0.0.1 (the cross-process stand-in for vcan)."""

from __future__ import annotations

import contextlib
import math
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Callable

import can
import yaml
from machine_speed import guard

CONFIG = Path(__file__).resolve().parents[1] / "config"
DBC = CONFIG / "m8.dbc"
MAPPING = CONFIG / "m8_mapping.yaml"


class FakeClock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        self.t += dt
        return self.t


class FaultyBus(can.BusABC):
    """A virtual bus that raises on send or recv and reports bus-off when told to.

    ``die_in_recv`` raises SystemExit in recv: it passes python-can's ``except Exception`` and
    ends the Notifier's reader thread quietly, the way a bug in a backend would.
    """

    def __init__(self, channel: str):
        self.inner = can.Bus(interface="virtual", channel=channel)
        self.fail_send = False
        self.fail_recv = False
        self.bus_off = False
        self.die_in_recv = False
        self.sent = 0
        super().__init__(channel=channel)

    def send(self, msg, timeout=None):
        if self.fail_send:
            raise can.CanOperationError("injected send failure (ENOBUFS)")
        self.inner.send(msg, timeout)
        self.sent += 1

    def _recv_internal(self, timeout):
        if self.die_in_recv:
            raise SystemExit("injected reader death")
        if self.fail_recv:
            raise can.CanOperationError("injected receive failure (adapter unplugged)")
        return self.inner.recv(timeout), False

    @property
    def state(self):
        return can.BusState.ERROR if self.bus_off else can.BusState.ACTIVE

    @state.setter
    def state(self, value):
        pass

    def shutdown(self):
        self.inner.shutdown()
        super().shutdown()


class FaultyAdapter:
    """``open_fn`` for a BusSupervisor: a new FaultyBus per open, or OSError while unplugged."""

    def __init__(self, channel: str):
        self.channel = channel
        self.unplugged = False
        self.attempts = 0
        self.buses: list[FaultyBus] = []
        self.lock = threading.Lock()

    def __call__(self) -> FaultyBus:
        with self.lock:
            self.attempts += 1
            if self.unplugged:
                raise OSError(19, "No such device")
            bus = FaultyBus(self.channel)
            self.buses.append(bus)
            return bus

    @property
    def current(self) -> FaultyBus:
        return self.buses[-1]


class FirstOrderTracks:
    """Each track speed follows ``k u`` with time constant ``tau``; kinematics of eq. 1."""

    def __init__(self, dt: float = 0.01, k: float = 0.1, tau: float = 0.05, b: float = 0.5,
                 input_mode: str = "voltage"):
        self.dt, self.k, self.tau, self.b, self.input_mode = dt, k, tau, b, input_mode
        self.x = self.y = self.theta = self.v = self.omega = 0.0
        self.v_left = self.v_right = 0.0
        self.i_left = self.i_right = 0.0

    def step(self, u_left: float, u_right: float) -> None:
        a = 1.0 - math.exp(-self.dt / self.tau)
        self.v_left += a * (self.k * u_left - self.v_left)
        self.v_right += a * (self.k * u_right - self.v_right)
        self.i_left, self.i_right = 2.0 * u_left, 2.0 * u_right
        self.v = 0.5 * (self.v_left + self.v_right)
        self.omega = (self.v_right - self.v_left) / self.b
        self.x += self.v * math.cos(self.theta + 0.5 * self.omega * self.dt) * self.dt
        self.y += self.v * math.sin(self.theta + 0.5 * self.omega * self.dt) * self.dt
        self.theta += self.omega * self.dt


def mapping_variant(tmp_path: Path, edit: Callable[[dict], None], name: str = "mapping.yaml") -> Path:
    """The default mapping with ``edit`` applied to its parsed YAML, written under ``tmp_path``."""
    doc = yaml.safe_load(MAPPING.read_text())
    edit(doc)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def dbc_variant(tmp_path: Path, old: str, new: str, name: str = "m8.dbc") -> Path:
    """The default DBC with one line fragment replaced, written under ``tmp_path``."""
    text = DBC.read_text()
    assert old in text, old
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def can_remote_server():
    """``ws://127.0.0.1:<port>/``: a python-can-remote server on a private virtual channel.

    Every client connecting to it gets a virtual bus on the same channel inside the server
    process, so clients in different processes see each other's frames as on a real bus (the
    stand-in for vcan, which this machine lacks). Bound to loopback only.
    """
    port = _free_port()
    cmd = [sys.executable, "-m", "can_remote", "--interface", "virtual",
           "--channel", f"remote-{uuid.uuid4().hex}", "--host", "127.0.0.1", "--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + guard(20.0)
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"can_remote server exited with {proc.returncode}: {' '.join(cmd)}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError("can_remote server did not start listening within 20 s")
            time.sleep(0.05)
    try:
        yield f"ws://127.0.0.1:{port}/"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
