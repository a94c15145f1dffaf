# The plant family a robot may belong to on its first day, before any identification: the
# shipped *_sim gains are tuned over it and checked on it (docs/tuning.md, "The first-day family").
# Every member is the base preset with these fields changed; ranges are [low, high].
base: default             # plant preset under config/plant/ every member starts from
mass: [90.0, 150.0]       # [kg] m; the yaw inertia J scales with it (J = J_base * m / m_base)
delay_steps: [1, 5]       # [periods] command delay, an integer in the range
tau: [0.015, 0.100]       # [s] driver lag
mu_scale: [0.7, 1.3]      # [-] steering resistance mu relative to the base's
weaker_track: [0.8, 1.0]  # [-] drive of the weaker track (drive_left or drive_right, drawn)
terrain: [grass, rough]   # ground presets under config/terrain/, one per member
