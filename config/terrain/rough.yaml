# Rougher ground than the trial's grass, for robustness checks: taller and sharper bumps, a
# steeper global slope, more and more uneven skid and resistance.

half_extent: 25.0         # [m]
cell: 0.125               # [m]
bump_density: 0.2         # [1/m^2]
bump_height: 0.08         # [m]
bump_radius_min: 0.35     # [m]
bump_radius_max: 1.0      # [m]
pit_fraction: 0.5         # [-]
slope: 0.05               # [rad] about 2.9 deg
soft_scale: 0.8           # [m]
skid_mean: 0.08           # [-]
skid_var: 0.06            # [-]
resist_var: 0.5           # [-]
cross_slope_yaw: 0.2      # [-]
slip_angle_slope: 0.5     # [-]
slip_angle_lateral: 0.4   # [-]
