# Measured odometry on a precise localiser: fixes at 20 Hz with 1 cm / 0.01 rad noise, not late,
# held in odom between fixes; wheel odometry at 100 Hz.
# Loaded by core.sensors.load_sensor_params('fix20_1cm'); every field must be present.

pose_noise: 0.01          # [m] std of x and y per fix
heading_noise: 0.01       # [rad] std of theta per fix
track_speed_noise: 0.01   # [m/s] std of each track's encoder speed per sample
pose_rate: 20.0           # [Hz] fixes
encoder_rate: 100.0       # [Hz] encoder samples
odom_rate: 100.0          # [Hz] odometry readings (odom messages)
pose_latency: 0.0         # [s] a fix taken at t arrives at t + pose_latency
pose_hold: true           # the pose is the last fix, held between fixes
seed: 0                   # noise seed (a run's sensor_seed overrides it)
