# crawler_sm_adrc: the default parameters of every node (ROS 2 parameter file).
#
#   ros2 run crawler_sm_adrc controller_node --ros-args --params-file config/params.yaml
#   ros2 launch crawler_sm_adrc sil.launch.py          (passes this file to every node)
#
# '/**' applies to every node; a node's own section ('/**/controller_node': that node in any
# namespace, so -r __ns:=/robot1 keeps this file) overrides it. On the command line, a plain
# `-p name:=value` after the `--params-file` wins over this file (the later argument wins).
# `-p controller_node:name:=value` is for a controller_node in '/' only: rcl matches it with
# the full name, so under -r __ns:=/robot1 (in a namespace) it applies to nothing and the node
# warns at start; there give the plain `-p name:=value`.
# This file is for start-up: `ros2 param load` sends every section of a file to the one node
# (Jazzy merges them), so load live changes from a one-node file (config/gains/*.yaml).
# Active lines are the choices this file makes. Lines commented out ('# name: value') show
# the default the package uses (its one home is the core's parameter dataclass) with its unit
# and range: uncomment to change.
# Units are SI (m, s, rad, V). Relative file paths resolve against the package's share
# directory (colcon) or its config (pip), never against the current directory.
# Live changes: `ros2 param set` / `ros2 param load` go through the same validation as start-up;
# a set with one invalid value is refused whole, with the reason.

/**:
  ros__parameters:
    use_sim_time: false        # true: follow /clock (sim_node with publish_clock, or a bag)
    odom_frame: odom           # the fixed frame of odometry poses and of paths (no tf2 here)
    base_frame: base_link      # the robot's body frame (odometry child_frame_id)
    output_mode: voltage       # read-only: what track_cmd carries, 'voltage' (V) or 'speed' (m/s);
                               # one value for controller_node, sim_node and can_bridge_node
    # unknown_parameters: error  # read-only, every node: a name in a node's own section that the
                               # node does not have (a typo: cmd_timout) refuses to start; 'warn'
                               # starts on the default and logs it

/**/guidance_node:
  ros__parameters:
    rate_hz: 50.0              # [Hz] > 0, <= 1000, read-only: rate of cmd_vel and tracking_error
    odom_timeout: 0.2          # [s] >= 1/rate_hz: odom older than this -> zero cmd_vel, WARN
    path_file: ""              # CSV (x,y) or YAML waypoints loaded at start, in path_frame
                               # ('' = wait for a path on 'path'); e.g. config/paths/u_path.csv
    path_frame: odom           # read-only: paths and odometry must be in this frame, else refused
    # Vector-field guidance (core/guidance.py GuidanceParams; eq. 18, 19, 23):
    # lambda1: 20.0            # [-] > 0: approach-angle gain (far from the path: atan(lambda1))
    # lambda2: 0.3             # [1/m] > 0: lateral-error scale
    # v0: 0.5                  # [m/s] > 0: cruise speed; the reference point moves at v0
    # k_theta: 6.0             # [1/s] > 0: heading gain of omega_d (not in the paper)
    # k_s: 1.2                 # [1/s] >= 0: along-track gain, v_d += k_s e_lon (0 = the paper)
    # goal_tolerance: 0.03     # [m] > 0: done this close to the path's end -> zero cmd_vel
    # goal_gain: 1.5           # [1/s] > 0: the stop: v_d <= goal_gain * distance left to the end
    # goal_speed: 0.08         # [m/s] > 0: ... never below this creep speed before the goal
    # search_back: 0.5         # [m] >= 0: nearest-point search window behind the progress
    # search_ahead: 1.0        # [m] > 0: ... and ahead of it (> distance of one step)
    # v_max: 1.2               # [m/s] > 0: saturation of v_d
    # omega_max: 2.0           # [rad/s] > 0: saturation of |omega_d|
    # approach_noise: 0.05     # [rad] >= 0: noise-aware lambda1: lowered so that the position
                               # noise (localisation's std) moves the approach angle by at most
                               # this std near the path (0 = lambda1 as set)
    # Localisation between fixes (core/localisation.py LocalisationParams; docs/localisation.md):
    # localisation.mode: filter         # 'filter': predict from the odom twist between fixes,
                               # weight each new fix (Kalman); 'direct': odom's pose as it comes
                               # (set 'direct' when odom's pose already fuses odometry)
    # localisation.fix_noise: 0.02      # [m] > 0: R, expected std of x and y of a fix, until
                               # the fixes have shown theirs (noise_window)
    # localisation.fix_heading_noise: 0.02  # [rad] > 0: R, expected std of theta of a fix (likewise)
    # localisation.noise_window: 20.0   # [s] 0..600: R estimated from the fixes of the last this
                               # many seconds (diagnostics: fix_noise_in_use); 0 = R as set above
    # localisation.drift_along: 0.01    # [m/sqrt(s)] > 0: Q, std the prediction gains in 1 s along
                               # the heading (track skid; raise it on a robot that skids more)
    # localisation.drift_cross: 0.01    # [m/sqrt(s)] > 0: ... across the heading (slip angle)
    # localisation.heading_drift: 0.03  # [rad/sqrt(s)] > 0: Q, heading std it gains in 1 s
    # localisation.fix_latency: 0.0     # [s] 0..1: a new fix was taken this long before the stamp
                               # of the odom that first carries it (0: stamped when taken)
    # localisation.history: 0.5         # [s] > 0, <= 10: predictions kept; older fixes refused
    # localisation.max_prediction: 1.0  # [s] > 0: predict at most this long past the last odom
    # localisation.fix_timeout: 2.0     # [s] > 0: no new fix this long -> zero cmd_vel, WARN
    # Path resampling (core/paths.py PathParams), used for the next path received or loaded:
    # path.spacing: 0.01       # [m] > 0: arc-length spacing of the resampled path
    # path.smooth: 0.1         # [m] > 0: curvature smoothing width
    # A controller missing its periods (controller/timing; core/degradation.py, docs/realtime.md):
    # degradation.slow_share: 0.1      # [-] (0, 1]: missed share above which v0 is scaled by the
                               # controller's achieved share of periods (1 = never)
    # degradation.stop_share: 0.4      # [-] (0, 1], >= slow_share: above it zero cmd_vel (1 = never)
    # degradation.recover_margin: 0.05 # [-] 0..0.5, < slow_share: hysteresis, a level is left
                               # this far below its threshold
    # degradation.timing_timeout: 1.0  # [s] > 0: older timing counts as none: full speed (Nav2 or
                               # another velocity controller publishes none)

/**/controller_node:
  ros__parameters:
    rate_hz: 100.0             # [Hz] > 0, <= 1000, read-only: control rate; observer step 1/rate_hz
    odom_timeout: 0.2          # [s] >= 1/rate_hz: odom older than this -> zero track_cmd, reset, WARN
    cmd_timeout: 0.5           # [s] >= 1/rate_hz: cmd_vel older than this -> the same (as twist_mux)
    sync_to_odom: true         # step when an odom stamped in the 2nd half of a period arrives, not
                               # at the tick: odom->track_cmd latency = compute time; false: timer only
    # One step per period of the timer's grid; a step after missed periods integrates the time
    # that passed (docs/realtime.md):
    # max_step_periods: 5      # [periods] 1..20, read-only: at most this long a step
    # timing_window: 1.0       # [s] 0.05..60, read-only: window of controller/timing's missed share
    # At a zero cmd_vel (the goal) once at rest: zero = zero track_cmd, observers and integrals
    # reset until a non-zero cmd_vel; hold = keep controlling to zero speed (a slope). docs/nodes.md
    # standstill: zero         # zero | hold
    # standstill_speed: 0.02   # [m/s] > 0: |v| below this counts as at rest
    # standstill_yaw_rate: 0.05  # [rad/s] > 0: |omega| below this counts as at rest
    # The default gains are the best the package has: SPSO-tuned in simulation on the V path
    # (crawler_compare, docs/tuning.md), the best all-rounder on held-out ground (mean position
    # error 3.8 cm on U, 4.6 cm on V). The paper's own tuned sets (u_spsma.yaml ...) were tuned
    # for the authors' robot; on this plant v_spsma.yaml chatters and stalls. Retune on your
    # robot's plant preset. The file wins over linear.* / angular.* given at start (a warning
    # names each it replaces); `ros2 param set /controller_node gains_file my.yaml` loads
    # another (refused if it cannot be read), and `ros2 service call
    # /controller_node/reload_gains std_srvs/srv/Trigger` re-reads it. A gain set to another
    # value than the file's (`ros2 param set`, `ros2 param load` of a gains file) sets gains_file
    # to '', so the parameters and a `ros2 param dump` say which gains run (docs/nodes.md).
    # gains_file: config/gains/v_spsma_sim.yaml   # '' = the linear.* / angular.* parameters
    # output_mode: voltage     # read-only, set once for all nodes in '/**' above
    # Controller configuration (core/smadrc.py ControllerConfig), all read-only:
    # observer_substeps: 4     # [-] 1..1000: minimum NLESO Euler sub-steps per period
    # eso_order: 2             # 2 (second-order ESO) or 3 (Han's third-order NLESO)
    # u_max: 24.0              # [V] (0, 48]: per-track limit in voltage mode (11 V = 1.2 m/s)
    # speed_max: 1.2           # [m/s] > 0: per-track limit in speed mode
    # ref_tau: 0.03            # [s] [0, 1]: reference prefilter (tracking differentiator); 0 = off
    # Gains (core/smadrc.py ChannelGains), changeable live, as linear.<field> (the v channel)
    # and angular.<field> (the omega channel); their values come from gains_file:
    #   k1, k2, k3            > 0: NLSEF gains on S, y_d - z1, dy_d/dt - z2 (eq. 34)
    #   b0                    > 0: control gain estimate, u = (u0 - z3) / b0 (eq. 35)
    #   beta1, beta2, beta3   [1/s, 1/s^2, 1/s^3] > 0: NLESO gains (eq. 30)
    #   c_s                   > 0: sliding-surface integral gain (the paper's b1, eq. 25)
    #   gamma                 (0, 1): sliding-surface exponent (the paper's b2, eq. 25)
    #   alpha1, alpha2        (0, 1], alpha2 <= alpha1: fal exponents of the NLESO (eq. 30)
    #   delta                 > 0: linear-region half width of fal/sfal (eq. 31-33)
    #   a3, a4, a5            > 0: sfal exponents in the NLSEF (eq. 34)
    #   eps0                  > 0: smooth-sign width (eq. 32)

# The simulated crawler for software in the loop (docs/sil.md): the core's plant, seeded
# terrain and sensor model. With publish_clock it is the /clock source: run every other node
# with use_sim_time true (sil.launch.py and crawler_bringup --nodes sim,... do).
/**/sim_node:
  ros__parameters:
    plant: default             # read-only: preset under config/plant/ (or a YAML file)
    terrain: grass             # read-only: preset under config/terrain/ (flat, grass, rough)
    terrain_seed: 0            # read-only: >= 0; same seed, same bumps for every controller
    sensors: default           # read-only: preset under config/sensors/ (noise, pose/encoder rates)
    sensor_seed: 0             # read-only: >= 0: seed of the sensor noise
    # initial_x: 0.0           # [m] read-only: start pose; the paper starts 20 cm left of the
    # initial_y: 0.2           # [m]   path (the U and V paths begin at the origin heading +x)
    # initial_theta: 0.0       # [rad]
    # initial_speed: 0.0       # [m/s] >= 0: the paper starts at rest
    # dt: 0.01                 # [s] > 0, <= 1, read-only: plant step = controller period (1/rate_hz)
    # output_mode: voltage     # read-only, set once for all nodes in '/**' above
    # publish_clock: true      # read-only: publish /clock; false: real time on the node clock
    # real_time_factor: 0.0    # [-] >= 0: sim s per wall s; 0 = as fast as the lock-step allows
    # lockstep: true           # wait for the controller's track_cmd after each /clock tick
    # lockstep_timeout: 0.5    # [s] > 0, wall clock: then step on without it (counted, WARN)
    # cmd_timeout: 0.1         # [s] > 0, sim time: no track_cmd this long -> zero input
    # start_time: 0.1          # [s] >= 0, read-only: sim time of the first step (docs/sil.md)
    # odom_frame: odom         # read-only, set in /** above: frame of odom, wheel_odom, ground_truth
    # base_frame: base_link    # read-only, set in /** above: their child frame
    # wait_for_recorder: false # read-only: hold sim time until crawler_record subscribes (the bag
                               # then starts at rest; sil.launch.py record:= sets it)
    # end_at_goal: true        # read-only: stop the sim (and exit) once guidance reports the goal
                               # and the robot is at rest

# track_cmd -> CAN command frames to the TrongLong M8 board; its feedback -> joint_states,
# wheel_odom, /diagnostics (docs/can_bridge_node.md). The frame layout is config/m8.dbc +
# config/m8_mapping.yaml: a DEFAULT, to be replaced by the board's real layout (no code change).
/**/can_bridge_node:
  ros__parameters:
    interface: socketcan       # read-only: python-can interface (socketcan, virtual, pcan, slcan, remote, ...)
    channel: can0              # read-only: can0, vcan0, PCAN_USBBUS1, ws://127.0.0.1:54701/ (remote)
    bitrate: 500000            # [bit/s] >= 0, read-only; 0: leave it to the adapter (socketcan: ip link)
    output_mode: voltage       # read-only: what track_cmd carries; must match controller_node's
    tx_rate_hz: 50.0           # [Hz] (0, 1000]: steady command frames; plus one per track_cmd (below)
    cmd_timeout: 0.2           # [s] >= 1/tx_rate_hz: no track_cmd this long -> zero command frames
    max_voltage: 24.0          # [V] > 0: setpoint clamp in voltage mode (controller_node u_max)
    # max_speed: 1.2           # [m/s] > 0: setpoint clamp in speed mode
    # slew_rate: 0.0           # [V/s or m/s^2] >= 0: largest setpoint change per second; 0 = none
    # send_on_track_cmd: true  # also send a frame at once on each track_cmd (latency < 1 ms)
    # feedback_timeout: 0.1    # [s] > 0: feedback older than this -> ERROR, odometry paused
    # status_timeout: 0.5      # [s] > 0: board status older than this -> WARN
    # shutdown_zero_frames: 3  # 1..100: zero command frames sent last, on SIGINT/SIGTERM
    # dbc_file: config/m8.dbc  # read-only: the board's frames (relative: package share)
    # mapping_file: config/m8_mapping.yaml   # read-only: quantities -> DBC names, rpm -> m/s
    # bus_options: ""          # read-only: extra python-can Bus kwargs as YAML, '{fd: false}'
    # track_gauge: 0.5         # [m] > 0, read-only: track centre distance b for wheel_odom
    # can_log_file: ""         # read-only: raw capture .asc/.blf/.log (relative: working dir)
    # can_log_max_bytes: 50000000   # [B] >= 0, read-only: rotate the capture; 0 = never
    # reconnect_min: 0.1       # [s] > 0, read-only: first reconnect delay after a bus fault
    # reconnect_max: 5.0       # [s] >= reconnect_min, read-only: cap of the doubling backoff
    # odom_frame: odom         # read-only, set in /** above: frame of wheel_odom
    # base_frame: base_link    # read-only, set in /** above: its child frame
    # sim_board: false         # read-only, SIL only: lock-step simulated board on a virtual bus
    # switch_interval: 0.001   # [s] 0..0.1, read-only: Python's GIL switch interval for the process (0: 5 ms)
