# excite_node (crawler_excite): the identification sequence and its limits (docs/identify.md).
#
#   crawler_excite --ros-args --params-file config/excite.yaml
#
# Run it with the bridge as usual. mode 'reference' (closed loop): with controller_node and
# WITHOUT guidance_node (both would publish cmd_vel). mode 'voltage' (open loop, -p mode:=voltage):
# WITHOUT controller_node (both would publish track_cmd). rate_hz is the control rate (100).
# crawler_demo --field-loop runs this file as it is (its --excite-mode sets mode only).
# Record with crawler_record (its default preset records all identification reads).
# The sequence: v steps (+, 0, -, 0), omega steps, a v chirp, an omega chirp, a PRBS in both;
# every phase has zero mean, so the robot moves back and forth near its start (about 2 m).
# Reference mode: each channel's first step is a probe at probe_scale of its amplitude; a clean
# one and the channel goes on at full amplitude; an overshoot beyond overshoot_limit, or ringing,
# scales it by ring_scale (to min_scale at least) and the run goes on (docs/identify.md).
# All values are read-only while running; the first limit reached stops the run at zero.
# When the run ends the node sends zero and exits (0: sequence complete, 3: stopped at a limit).

/**/excite_node:
  ros__parameters:
    unknown_parameters: error  # 'error': a name this node does not have stops it; 'warn': start anyway
    rate_hz: 100.0             # [Hz] command rate: the control rate
    odom_timeout: 0.2          # [s] stale odom ends the run at zero
    exit_when_done: true       # exit once the run has ended at zero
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
    probe_scale: 0.5           # reference mode: each channel's first step, of the amplitude
    overshoot_limit: 0.5       # reference mode: beyond (1 + this) x asked, or falling back by as
                               #   much in a held step: the channel's amplitude x ring_scale
    ring_scale: 0.5            # reference mode: amplitude factor per overshoot or ringing
    min_scale: 0.25            # reference mode: the smallest amplitude (then the limits alone)
    # Limits: stop at zero when one is reached.
    max_speed: 0.8             # [m/s] |v| measured
    max_turn_rate: 1.5         # [rad/s] |omega| measured
    max_voltage: 24.0          # [V] track volts are clipped to it (voltage mode)
    max_duration: 180.0        # [s]
    max_radius: 4.0            # [m] from the start pose
