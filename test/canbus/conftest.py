"""Fixtures for the CAN tests: the default DBC/mapping, private virtual channels, and a
python-can-remote server (the stand-in for vcan across processes), bound to 127.0.0.1 only."""

from __future__ import annotations

import os
import sys
import uuid

import can
import pytest

import can_support
from can_support import DBC, MAPPING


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


@pytest.fixture
def can_remote_server():
    """``ws://127.0.0.1:<port>/``: a python-can-remote server on a private virtual channel."""
    with can_support.can_remote_server() as url:
        yield url


@pytest.fixture(autouse=True)
def _ament_prefix(monkeypatch):
    """resources.share_dir asks ament_index first, which raises without AMENT_PREFIX_PATH."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
