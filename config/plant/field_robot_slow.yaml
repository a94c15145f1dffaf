# A second "field robot" for the identification loop (docs/identify.md): one whose motor board
# answers slowly. Against default.yaml: heavier (140 kg, J scaled), a slow driver (lag 100 ms)
# behind 5 control periods of command delay (CAN, the board's own loop and its PWM update), more
# slip (its own skid 0.08 on top of the terrain's), a weaker left track (80 % of the right's
# drive). field_robot.yaml's default gains hold within 14 % of their own plant; on this one they
# lose most of their margin (docs/identify.md), which is what a retune on the identified preset
# must win back. Used as the truth crawler_identify must recover; never as a tuning target.

model: motor          # 'motor': DC motors + tracks (eq. 5-10); 'first_order': eq. 11 with a1..b2
m: 140.0              # [kg] mass (Table 1)
J: 6.84               # [kg m^2] yaw moment of inertia (paper §5.1)
Je: 0.0               # [kg m^2] rotating inertia per track at the drive wheel (eq. 7-8); the paper
                      #   prints 1.05, which would be 259 kg of extra mass per track: neglected
b: 0.5                # [m] track gauge (Table 1); half gauge d = b/2
r: 0.09               # [m] drive wheel radius (Table 1: diameter 0.18 m)
L: 0.7                # [m] track-ground contact length (Table 1)
n: 30.0               # [-] gear ratio (Table 1)
eta: 0.89             # [-] drive efficiency (Table 1)
ka: 0.12              # [N m/A] motor torque constant (Table 2)
kb: 0.0286479         # [V s/rad] motor voltage constant at the shaft (Table 2: 0.003 V/rpm)
Ra: 0.2               # [ohm] motor coil resistance (Table 2)
Be: 0.0               # [N m s/rad] viscous damping at the drive wheel (eq. 7; not given)
i_max: 39.0           # [A] driver current limit (Table 2 rated current)
u_max: 48.0           # [V] bus voltage (Table 2): bound on the driver's output
drive_left: 0.80      # [-] left track's drive relative to nominal: scales its force per amp (eq. 7)
drive_right: 1.0      # [-] right track's drive relative to nominal
skid: 0.08            # [-] the robot's own track skid, added to the terrain's
tau: 0.10             # [s] driver lag, first order on the command (0: none); not given
delay_steps: 5        # [-] control periods from a command to its effect (one: CAN + driver)
f: 0.05               # [-] rolling resistance coefficient, F_f = f m g (eq. 6; not given: grass)
mu: 0.67              # [-] steering resistance coefficient, M_mu = mu m g L / 4 (paper: 0.67)
g: 9.81               # [m/s^2] gravity
v_eps: 0.01           # [m/s] speed scale of the smooth sign of v in the terrain's torques
speed_tau: 0.05       # [s] speed mode only: time constant of the driver's speed loop
speed_ti: 0.5         # [s] speed mode only: integral time of the driver's speed loop
substeps: 1           # [-] integration sub-steps per control period (1 is exact to 0.5 %)
a1: -32.4             # [1/s] first_order only: v damping; here the motor model's equivalent
a2: -41.4             # [1/s] first_order only: omega damping
b1: 3.39              # [m/s^2 per V of u_v] first_order only
b2: 17.3              # [rad/s^2 per V of u_w] first_order only
