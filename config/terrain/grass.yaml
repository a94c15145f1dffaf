# Uneven dry grass with bumps and pits (paper §5): the default trial ground.
# Loaded by core.terrain.load_terrain_params('grass'); every field must be present.
# The ground is drawn from (these values, seed): same seed, same bumps for every controller.

half_extent: 25.0         # [m] field covers [-25, 25]^2 m; beyond it only the global slope
cell: 0.125               # [m] grid spacing of the precomputed fields
bump_density: 0.12        # [1/m^2] bumps and pits per square metre
bump_height: 0.05         # [m] largest |height| of a bump or pit (each 30-100 % of it)
bump_radius_min: 0.4      # [m] smallest Gaussian radius (a 0.7 m track bridges shorter ones)
bump_radius_max: 1.2      # [m] largest Gaussian radius
pit_fraction: 0.5         # [-] share of pits
slope: 0.02               # [rad] global slope (about 1.1 deg), direction from the seed
soft_scale: 1.0           # [m] correlation length of the softness field
skid_mean: 0.04           # [-] mean track skid: track surface speed = 1.04 x ground speed
skid_var: 0.03            # [-] skid change per unit softness (<= skid_mean)
resist_var: 0.3           # [-] relative change of rolling and steering resistance per unit softness
cross_slope_yaw: 0.1      # [-] yaw torque per m g d sin(roll): the downhill track lags
slip_angle_slope: 0.3     # [-] slip angle per sin(roll): creeping downhill
slip_angle_lateral: 0.2   # [-] slip angle per unit v*omega/g: skidding out of a turn
