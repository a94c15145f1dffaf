# Bridge quantities -> DBC message and signal names, for config/m8.dbc.
#
# DEFAULT, NOT THE REAL M8 LAYOUT: the TrongLong M8 board's CAN protocol is unpublished. With the
# board's real spec, edit config/m8.dbc (where the bits are) and this file (what they mean); no
# code changes. Loading refuses any message or signal named here that the DBC lacks.
#
# Optional quantities (mode, enable, counter, checksum, current, faults, battery, heartbeat) may be
# left out or set to null when the board's frame has no such field.

track:                  # motor shaft -> track surface (docs/errata.md: the plant, Tables 1-2)
  gear_ratio: 30.0      # motor revolutions per drive-sprocket revolution
  wheel_radius: 0.09    # m, 0.18 m drive wheel
  left_sign: 1          # -1 if that motor is mounted mirrored: applied to setpoints and speeds
  right_sign: 1

integrity:
  checksum: xor8        # xor8 | sum8 | sum8_neg | crc8_j1850, over the frame's other bytes
  counter_width: 4      # alive counter bits, wraps at 2**width (a section may override)

command:                # bridge -> board, sent at tx_rate_hz
  message: M8_Command
  left: CMD_Left        # volts in voltage mode, speed_unit in speed mode
  right: CMD_Right
  speed_unit: m/s       # m/s (track surface) | rpm (motor shaft), the speed-mode setpoint unit
  mode: CMD_Mode
  mode_values: {voltage: 0, speed: 1}
  enable: CMD_Enable
  counter: CMD_AliveCounter
  checksum: CMD_Checksum

feedback_left:          # board -> bridge
  message: M8_FeedbackLeft
  speed: FBL_MotorSpeed
  speed_unit: rpm       # rpm (motor shaft, converted through track:) | m/s (track surface)
  current: FBL_Current  # A
  faults: FBL_Faults
  counter: FBL_AliveCounter
  checksum: FBL_Checksum
  fault_bits: &driver_faults
    0: overcurrent
    1: overtemperature
    2: hall_sensor
    3: undervoltage
    4: overvoltage
    5: stall
    6: driver_comm

feedback_right:
  message: M8_FeedbackRight
  speed: FBR_MotorSpeed
  speed_unit: rpm
  current: FBR_Current
  faults: FBR_Faults
  counter: FBR_AliveCounter
  checksum: FBR_Checksum
  fault_bits: *driver_faults

status:
  message: M8_Status
  battery: ST_BatteryVoltage   # V
  faults: ST_FaultFlags
  heartbeat: ST_Heartbeat      # the status frame's alive counter
  counter_width: 8
  fault_bits:
    0: estop_input
    1: command_timeout
    2: low_battery
    3: driver_left_lost
    4: driver_right_lost
    5: mode_rejected
