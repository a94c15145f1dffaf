"""What a CAN error frame says about the controller's state (SocketCAN's error classes).

These constants are Linux's ``include/uapi/linux/can/error.h``, not the M8 board's protocol:
python-can's socketcan interface delivers controller events as error frames whose
``arbitration_id`` carries the error class and whose ``data[1]`` the controller state. Other
interfaces report state through ``bus.state`` (see :mod:`crawler_sm_adrc.canbus.bus`); their
error frames, if any, classify as ``"other"``.
"""

from __future__ import annotations

import can

CAN_ERR_CRTL = 0x004       # controller problems, details in data[1]
CAN_ERR_BUSOFF = 0x040     # bus off
CAN_ERR_RESTARTED = 0x100  # controller restarted (after bus-off, by restart-ms or by hand)

CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20

BUS_OFF, RESTARTED, PASSIVE, WARNING, OTHER = "bus_off", "restarted", "passive", "warning", "other"


def error_frame_kind(msg: can.Message) -> str:
    """``bus_off``, ``restarted``, ``passive``, ``warning`` or ``other`` for an error frame."""
    cls = msg.arbitration_id
    if cls & CAN_ERR_BUSOFF:
        return BUS_OFF
    if cls & CAN_ERR_RESTARTED:
        return RESTARTED
    if cls & CAN_ERR_CRTL and msg.data is not None and len(msg.data) > 1:
        state = msg.data[1]
        if state & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
            return PASSIVE
        if state & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING):
            return WARNING
    return OTHER
