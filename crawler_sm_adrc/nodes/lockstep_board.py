"""can_bridge_node's stand-in for the M8 board in the SIL (``sim_board``): CAN frames on the
bridge's virtual bus <-> sim_node, stepping with sim_node's lock-step."""

from __future__ import annotations

import math
import threading

import can
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.canbus.codec import CommandFrame, M8Codec, Rejection
from crawler_sm_adrc.interfaces import TRACK_LABELS
from crawler_sm_adrc.nodes.base import labelled_array
from crawler_sm_adrc.nodes.qos import COMMAND_QOS, STATE_PUB_QOS


class LockstepBoard:
    """SIL only: an M8 board on the bridge's virtual bus, stepping with sim_node.

    sim_node owns the plant and steps it once per control period after it has a new command on
    its (remapped) ``track_cmd``. This board closes the chain through CAN without a clock of its
    own: each command frame it accepts (the same codec and checks as m8_sim_board: DLC,
    checksum, alive counter, mode, enable) becomes one ``m8_board/motor_input`` message, which is
    sim_node's input; each encoder reading sim_node publishes (its ``joint_states`` remapped to
    ``m8_board/encoders``: track speeds with slip and noise, motor currents) becomes the two
    feedback frames, and every ``status_every``-th one a status frame. With the bridge sending
    one frame per track_cmd, sim time steps once per controller command, as without CAN.
    """

    def __init__(self, node, codec: M8Codec, channel: str, input_mode: str, *,
                 status_every: int = 10, battery: float = 48.0, battery_resistance: float = 0.02):
        self.codec, self.input_mode = codec, input_mode
        self.status_every, self.battery, self.battery_resistance = status_every, battery, battery_resistance
        bits = {name: bit for bit, name in codec.mapping.frames["status"].fault_bits.items()}
        self._mode_bit = 1 << bits["mode_rejected"] if "mode_rejected" in bits else 0
        self.flags = 0
        self.received = self.rejected = self.sent = self.readings = 0
        self.u = (0.0, 0.0)
        self._counters = {"left": 0, "right": 0, "status": 0}
        self._lock = threading.Lock()
        self.motor_pub = node.create_publisher(Float64MultiArray, I.BOARD_MOTOR_INPUT, COMMAND_QOS)
        node.create_subscription(JointState, I.BOARD_ENCODERS, self._on_encoders, STATE_PUB_QOS)
        # Frames keep the stamp set here (the reading's sim time): the bridge's dead reckoning
        # integrates over it, as over socketcan's kernel stamps on the robot.
        self.bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.notifier = can.Notifier(self.bus, [self._on_frame], timeout=0.05)

    def _on_frame(self, msg: can.Message) -> None:
        event = self.codec.decode(msg)
        if isinstance(event, Rejection):
            self.rejected += 1
            return
        if not isinstance(event, CommandFrame):
            return
        self.received += 1
        if event.mode != self.input_mode:
            self.u, self.flags = (0.0, 0.0), self._mode_bit
        else:
            self.u = (event.left, event.right) if event.enable else (0.0, 0.0)
            self.flags = 0
        self.motor_pub.publish(labelled_array(TRACK_LABELS, self.u))

    def _on_encoders(self, msg: JointState) -> None:
        try:
            speeds = dict(zip(msg.name, msg.velocity))
            currents = dict(zip(msg.name, msg.effort))
            values = [(side, float(speeds[f"{side}_track"]), float(currents.get(f"{side}_track", 0.0)))
                      for side in TRACK_LABELS]
        except (KeyError, TypeError, ValueError):
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        with self._lock:
            frames = [self.codec.encode_feedback(side, v, i if math.isfinite(i) else 0.0, 0, self._next(side))
                      for side, v, i in values]
            if self.readings % self.status_every == 0:
                load = sum(abs(i) for _, _, i in values if math.isfinite(i))
                frames.append(self.codec.encode_status(self.battery - self.battery_resistance * load,
                                                       self.flags, self._next("status")))
            self.readings += 1
            for frame in frames:
                frame.timestamp = stamp
                try:
                    self.bus.send(frame)
                    self.sent += 1
                except can.CanError:
                    pass

    def _next(self, key: str) -> int:
        c = self._counters[key]
        self._counters[key] = c + 1
        return c

    def summary(self) -> dict:
        return dict(received=self.received, rejected=self.rejected, sent=self.sent,
                    readings=self.readings)

    def close(self) -> None:
        try:
            self.notifier.stop(timeout=1.0)
        finally:
            self.bus.shutdown()
