# Flat, uniform, rigid ground: no disturbance at all (tests, baselines). The plant skips the
# terrain entirely for this preset.

half_extent: 25.0         # [m]
cell: 0.125               # [m]
bump_density: 0.0         # [1/m^2] no bumps
bump_height: 0.0          # [m]
bump_radius_min: 0.4      # [m] (unused)
bump_radius_max: 1.2      # [m] (unused)
pit_fraction: 0.5         # [-] (unused)
slope: 0.0                # [rad] level
soft_scale: 1.0           # [m] (unused)
skid_mean: 0.0            # [-] no skid
skid_var: 0.0             # [-]
resist_var: 0.0           # [-] uniform resistance
cross_slope_yaw: 0.0      # [-]
slip_angle_slope: 0.0     # [-]
slip_angle_lateral: 0.0   # [-] no skidding out of turns
