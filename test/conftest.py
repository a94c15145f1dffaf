"""Session-wide set-up: DDS on loopback in a domain of its own, markers, an rclpy context fixture.

The environment is set at import time, before any test module (or plugin) can import rclpy, and
is inherited by every node a test starts in a subprocess.
"""

import fcntl
import os
import tempfile

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# Domain ids 1..101 are valid on Linux with the default port mapping (0 is everyone's default).
_DOMAINS = range(1, 102)
_domain_lock = None  # held open for the whole session


def _claim_domain_id() -> int:
    """A domain id no other test session on this machine holds, claimed with an flock.

    Several sessions (people, CI) run on one machine; two of them in one domain would see each
    other's topics. Start from the pid so sessions rarely even probe the same lock.
    """
    global _domain_lock
    start = os.getpid() % len(_DOMAINS)
    for k in range(len(_DOMAINS)):
        domain = _DOMAINS[(start + k) % len(_DOMAINS)]
        path = os.path.join(tempfile.gettempdir(), f"crawler_sm_adrc-ros-domain-{domain}.lock")
        f = open(path, "a")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _domain_lock = f
        return domain
    raise RuntimeError(f"every ROS domain id in {_DOMAINS} is held by another test session")


os.environ["ROS_DOMAIN_ID"] = str(_claim_domain_id())


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than about 30 s (still runs in CI)")
    config.addinivalue_line("markers", "ros: needs rclpy (real nodes over DDS on loopback)")


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


@pytest.fixture
def ros_context():
    """A fresh, initialised rclpy Context, shut down after the test."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
