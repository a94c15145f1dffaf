# Stand-in robot (crawler_sm_adrc/standin, docs/standin.md): a tracked robot of another
# structure than config/plant/*.yaml's, close to default.yaml in what the controller sees.
# Every field must be present. Units SI; S0-S9: the equations of docs/standin.md.
model: standin        # marks a stand-in preset (never a core plant preset)
# body
m: 140.0              # [kg] body mass, tracks included (S5)
Jz: 7.6               # [kg m^2] yaw moment of inertia (S7)
b: 0.5                # [m] track gauge, centre to centre; half gauge d = b/2
L: 0.7                # [m] track-ground contact length (S3, S8)
g: 9.81               # [m/s^2] gravity
# motors and drivers
u_bus: 48.0           # [V] bus voltage: bound on each driver's output (S0)
R_a: 0.2              # [ohm] armature resistance (S1)
L_a: 0.001            # [H] armature inductance (S1): L_a / R_a = 5 ms
k_t: 0.12             # [N m/A] motor torque constant (S2)
k_e: 0.0286           # [V s/rad] motor back-EMF constant (S1)
i_max: 39.0           # [A] driver current limit, |i| never above it (S1)
gear: 30.0            # [-] gear ratio motor : sprocket
eta: 0.89             # [-] gearbox efficiency (S2)
r: 0.09               # [m] sprocket pitch radius
J_rotor: 0.00005      # [kg m^2] rotor inertia at the motor shaft (S2)
m_track: 10.0         # [kg] moving mass of one track and its sprocket (S2)
c_track: 15.0         # [N s/m] viscous loss inside one track (S2)
torque_left: 0.85     # [-] left motor's torque per amp relative to k_t (S2)
torque_right: 1.0     # [-] right motor's (unequal tracks)
tau_driver: 0.06      # [s] driver lag, first order on the commanded voltage (S0)
delay_periods: 3      # [-] control periods a command waits at least (S0)
delay_jitter: 0.5     # [-] chance a command waits one period more (S0)
# traction: Janosi-Hanamoto shear law (S3)
mu_traction: 0.8      # [-] peak traction per unit normal load
shear_K: 0.025        # [m] shear deformation modulus of the ground
v_slip: 0.05          # [m/s] speed scale of the slip ratio near standstill
# resistance (S5-S8)
f_roll: 0.045         # [-] Coulomb rolling resistance per unit normal load, per track
c_roll: 20.0          # [N s/m] viscous rolling resistance of the body
track_drag_left: 1.0  # [-] left track's rolling resistance relative to f_roll
track_drag_right: 1.1 # [-] right track's (a tighter track)
mu_lateral: 0.7       # [-] Coulomb lateral friction per unit normal load (side slip, S8 moment)
c_turn: 5.0           # [N m s/rad] viscous steering resistance
c_lateral: 50.0       # [N s/m] viscous side-slip resistance
v_coulomb: 0.01       # [m/s] speed scale of the smooth Coulomb sign (tanh)
soft_resist: 0.3      # [-] relative rise of every resistance per unit ground softness (S9)
soft_traction: 0.2    # [-] relative loss of peak traction per unit ground softness (S9)
# numerics
substeps: 5           # [-] linearly implicit Euler steps per control period
seed: 0               # [-] seed of the delay jitter
