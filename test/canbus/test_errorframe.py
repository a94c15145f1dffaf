"""What a SocketCAN error frame says (canbus/errorframe.py): its class bits and controller state."""

import can
import pytest

from crawler_sm_adrc.canbus import errorframe as E


def frame(cls: int, state: int | None = None, length: int = 8) -> can.Message:
    data = bytearray(length)
    if state is not None:
        data[1] = state
    return can.Message(arbitration_id=cls, is_error_frame=True, data=bytes(data))


@pytest.mark.parametrize("state, kind", [
    (E.CAN_ERR_CRTL_TX_PASSIVE, E.PASSIVE), (E.CAN_ERR_CRTL_RX_PASSIVE, E.PASSIVE),
    (E.CAN_ERR_CRTL_TX_WARNING, E.WARNING), (E.CAN_ERR_CRTL_RX_WARNING, E.WARNING),
    (E.CAN_ERR_CRTL_RX_WARNING | E.CAN_ERR_CRTL_TX_PASSIVE, E.PASSIVE),   # the worse one counts
    (0x01, E.OTHER),                  # an overflow (CAN_ERR_CRTL_RX_OVERFLOW): no state change
    (0x00, E.OTHER)])
def test_a_controller_problem_is_classed_by_its_state_byte(state, kind):
    assert E.error_frame_kind(frame(E.CAN_ERR_CRTL, state)) == kind


def test_bus_off_and_restart_win_over_the_state_byte():
    passive = E.CAN_ERR_CRTL_TX_PASSIVE
    assert E.error_frame_kind(frame(E.CAN_ERR_BUSOFF | E.CAN_ERR_CRTL, passive)) == E.BUS_OFF
    assert E.error_frame_kind(frame(E.CAN_ERR_RESTARTED | E.CAN_ERR_CRTL, passive)) == E.RESTARTED
    assert E.error_frame_kind(frame(E.CAN_ERR_BUSOFF | E.CAN_ERR_RESTARTED)) == E.BUS_OFF


@pytest.mark.parametrize("length", [0, 1])
def test_a_controller_problem_without_its_state_byte_is_other(length):
    assert E.error_frame_kind(frame(E.CAN_ERR_CRTL, length=length)) == E.OTHER


def test_the_state_byte_of_another_class_is_not_read():
    # a protocol violation (CAN_ERR_PROT, 0x008) carries its own details in data[2..]
    assert E.error_frame_kind(frame(0x008, E.CAN_ERR_CRTL_TX_PASSIVE)) == E.OTHER

