# excite_node (crawler_excite): the identification sequence and its limits (docs/identify.md).
#
#   crawler_excite --ros-args --params-file config/excite.yaml
#
# Run it with the bridge as usual. mode 'reference' (closed loop): with controller_node and
# WITHOUT guidance_node (both would publish cmd_vel). mode 'voltage' (open loop): WITHOUT
# controller_node (both would publish track_cmd); set rate_hz to the control rate (100).
# Record with crawler_record (its default preset records all identification reads).
# The sequence: v steps (+, 0, -, 0), omega steps, a v chirp, an omega chirp, a PRBS in both;
# every phase has zero mean, so the robot moves back and forth near its start (about 2 m).
# All values are read-only while running; the first limit reached stops the run at zero.

/**/excite_node:
  ros__parameters:
    unknown_parameters: error  # 'error': a name this node does not have stops it; 'warn': start anyway
    rate_hz: 50.0              # [Hz] command rate (voltage mode: the control rate, 100)
    odom_timeout: 0.2          # [s] stale odom ends the run at zero
    mode: reference            # 'reference': cmd_vel (m/s, rad/s); 'voltage': track_cmd volts
    v_amp: 0.4                 # [m/s] reference mode: v amplitude
    w_amp: 0.6                 # [rad/s] reference mode: omega amplitude
    uv_amp: 4.0                # [V] voltage mode: u_v amplitude (eq. 10; ~0.4 m/s on default.yaml)
    uw_amp: 4.0                # [V] voltage mode: u_omega amplitude (~1 rad/s on default.yaml)
    step_time: 2.5             # [s] each step level
    chirp_time: 12.0           # [s] each chirp
    chirp_f0: 0.1              # [Hz]
    chirp_f1: 2.0              # [Hz]
    prbs_time: 30.0            # [s]
    prbs_hold: 0.3             # [s] shortest PRBS level
    seed: 1                    # PRBS seed: the same seed, the same sequence
    repeats: 1                 # times the sequence is driven (74 s each)
    # Limits: stop at zero when one is reached.
    max_speed: 0.6             # [m/s] |v| measured
    max_turn_rate: 0.9         # [rad/s] |omega| measured
    max_voltage: 24.0          # [V] track volts are clipped to it (voltage mode)
    max_duration: 180.0        # [s]
    max_radius: 4.0            # [m] from the start pose
