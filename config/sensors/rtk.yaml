# Measured odometry on real localisation: RTK GNSS (or a LiDAR localiser) fixes at 10 Hz with
# 2 cm / 0.02 rad noise, 50 ms late, and wheel odometry at 50 Hz; odom's pose is the last fix,
# held between fixes (as many localisers publish it).
# Loaded by core.sensors.load_sensor_params('rtk'); every field must be present.

pose_noise: 0.02          # [m] std of x and y per fix
heading_noise: 0.02       # [rad] std of theta per fix
track_speed_noise: 0.01   # [m/s] std of each track's encoder speed per sample
pose_rate: 10.0           # [Hz] fixes
encoder_rate: 100.0       # [Hz] encoder samples
odom_rate: 50.0           # [Hz] odometry readings (odom messages)
pose_latency: 0.05        # [s] a fix taken at t arrives at t + pose_latency
pose_hold: true           # the pose is the last fix, held between fixes
seed: 0                   # noise seed (a run's sensor_seed overrides it)
