# The paper's model exactly as printed (eq. 11 with a1 = -0.01, a2 = -0.23, b1 = 0.04, b2 = 0.03;
# §5.1), for comparison only: it is NOT consistent with Tables 1-2 (48 V would hold ~190 m/s).
# Its printed resistance terms (2 mu g = 13 m/s^2, mu m g L / 2J = 47 rad/s^2) exceed anything
# b1, b2 can drive at 48 V, so the robot would never move: they are dropped (f = mu = 0), and
# so are the driver lag and the delay the paper does not model. See docs/plant.md.

model: first_order    # eq. 11
m: 105.0              # [kg] mass (Table 1); divides F_c here
J: 5.13               # [kg m^2] yaw inertia (paper §5.1); divides M_c here
Je: 1.05              # [kg m^2] wheel-side inertia as printed (unused by first_order)
b: 0.5                # [m] track gauge (Table 1)
r: 0.09               # [m] drive wheel radius (Table 1)
L: 0.7                # [m] track-ground contact length (Table 1)
n: 30.0               # [-] gear ratio (unused by first_order)
eta: 0.89             # [-] drive efficiency (unused by first_order)
ka: 0.12              # [N m/A] (unused by first_order)
kb: 0.0286479         # [V s/rad] (unused by first_order)
Ra: 0.2               # [ohm] (unused by first_order)
Be: 0.0               # [N m s/rad] (unused by first_order)
i_max: 39.0           # [A] (unused by first_order)
u_max: 48.0           # [V] command bound
drive_left: 1.0       # [-] left track's drive relative to nominal: scales its force per amp (eq. 7)
drive_right: 1.0      # [-] right track's drive relative to nominal
skid: 0.0             # [-] the robot's own track skid, added to the terrain's
tau: 0.0              # [s] no driver lag in the paper's model
delay_steps: 0        # [-] no delay in the paper's model
f: 0.0                # [-] printed resistance dropped (see above)
mu: 0.0               # [-] printed resistance dropped (see above)
g: 9.81               # [m/s^2]
v_eps: 0.01           # [m/s] smooth sign in the terrain's torques
speed_tau: 0.05       # [s] (speed mode needs model 'motor')
speed_ti: 0.5         # [s] (speed mode needs model 'motor')
substeps: 1           # [-]
a1: -0.01             # [1/s] as printed
a2: -0.23             # [1/s] as printed
b1: 0.04              # [m/s^2 per V] as printed
b2: 0.03              # [rad/s^2 per V] as printed
