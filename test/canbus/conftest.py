"""Fixtures for the CAN tests: the default DBC/mapping, private virtual channels, and a
python-can-remote server (the stand-in for vcan across processes), bound to 127.0.0.1 only."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import uuid

import can
import pytest

from canbus_helpers import DBC, MAPPING


@pytest.fixture
def codec():
    """A fresh codec on the default DBC and mapping."""
    from crawler_sm_adrc.canbus.codec import M8Codec
    return M8Codec(DBC, MAPPING)


@pytest.fixture
def channel():
    """A virtual-bus channel no other test shares."""
    return f"test-{uuid.uuid4().hex}"


@pytest.fixture
def bus_pair(channel):
    """Two participants on one virtual bus: (bridge side, observer/board side)."""
    a = can.Bus(interface="virtual", channel=channel)
    b = can.Bus(interface="virtual", channel=channel)
    yield a, b
    a.shutdown()
    b.shutdown()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def can_remote_server():
    """``ws://127.0.0.1:<port>/``: a python-can-remote server on a private virtual channel.

    Every client connecting to it gets a virtual bus on the same channel inside the server
    process, so clients in different processes see each other's frames as on a real bus.
    """
    port = _free_port()
    cmd = [sys.executable, "-m", "can_remote", "--interface", "virtual",
           "--channel", f"remote-{uuid.uuid4().hex}", "--host", "127.0.0.1", "--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 20.0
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


@pytest.fixture(autouse=True)
def _ament_prefix(monkeypatch):
    """resources.share_dir asks ament_index first, which raises without AMENT_PREFIX_PATH."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
