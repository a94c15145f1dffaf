# Measured odometry: LiDAR localisation fixes and track encoders (paper §5.1).
# Loaded by core.sensors.load_sensor_params('default'); every field must be present.

pose_noise: 0.02          # [m] std of x and y per localisation fix
heading_noise: 0.01       # [rad] std of theta per fix
track_speed_noise: 0.01   # [m/s] std of each track's encoder speed per sample
pose_rate: 20.0           # [Hz] localisation fixes (LiDAR: 10-20 Hz), held in between
encoder_rate: 100.0       # [Hz] encoder samples
odom_rate: 100.0          # [Hz] odometry readings (odom messages): newest fix + encoder speeds
pose_latency: 0.0         # [s] a fix taken at t arrives at t + pose_latency
pose_hold: true           # true: the pose is the last fix, held; false: carried forward by the twist
seed: 0                   # noise seed (a run's sensor_seed overrides it)
