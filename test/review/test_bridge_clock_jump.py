"""Review: the bridge's command watchdog when its clock jumps back (sim time, a bag or a
simulation restarted). A track_cmd stamped before the jump must not count as fresh afterwards."""

from can_support import DBC, MAPPING, FakeClock
from crawler_sm_adrc.canbus.bridge import BridgeCore, BridgeParams
from crawler_sm_adrc.canbus.codec import M8Codec
from crawler_sm_adrc.core.params import validate


def _core(start: float):
    clock = FakeClock(start)
    core = BridgeCore(M8Codec(DBC, MAPPING), validate(BridgeParams, {"cmd_timeout": 0.2}), clock)
    core.bus_up()
    return core, clock


def test_a_command_from_before_a_backward_clock_jump_is_stale():
    core, clock = _core(100.0)
    assert core.on_track_cmd([5.0, 5.0])
    assert core.command_setpoints()[2]                  # fresh: forwarded
    clock.t = 40.0                                      # /clock restarted 60 s earlier
    left, right, enable = core.command_setpoints()
    assert (left, right, enable) == (0.0, 0.0, False)   # the old command must not be held
    assert core.on_track_cmd([3.0, 3.0])                # a command after the jump is used
    assert core.command_setpoints() == (3.0, 3.0, True)


def test_a_command_stamped_a_moment_after_the_tx_clock_read_is_still_fresh():
    # The TX thread reads the clock before it takes the core's lock; a track_cmd arriving in
    # between is stamped a little later than that 'now'.
    core, clock = _core(10.0)
    assert core.on_track_cmd([2.0, 2.0], now=10.001)
    assert core.command_setpoints(now=10.0) == (2.0, 2.0, True)
