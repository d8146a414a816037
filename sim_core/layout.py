"""Index layout of the flat arrays shared by the compiled kernels (MuJoCo-style model / data split).

The model is built once from a :class:`~sim_core.config.Config` into a few flat float arrays
(``P`` scalars, ``plates`` rows, the aerodynamic ``table``); the state is one flat vector ``y``.
Numba treats these module-level integers as compile-time constants.

Frames: inertial N = (X0 down, Y0 east, Z0 south), the paper's Euler reference; body A's frame has
its origin at A's CG with X forward (to the nose), Y right (towards wing B), Z down; each wing's
frame has its origin at the wing's CG and coincides in orientation with A's when deployed.
"""

from .config import GUST_AXES, GUST_MODELS, LOCK_MODELS, SIDESLIP_RULES

# ---- state vector y (17) -------------------------------------------------------------------------
Y_POS = 0  # 0:3   A's CG in N, m (X0 down, so altitude h = -y[0])
Y_QUAT = 3  # 3:7   A's body-to-inertial quaternion (w, x, y, z)
Y_THETA_B = 7  # deployment angle of the right wing B, rad (0 folded, pi deployed)
Y_THETA_C = 8  # deployment angle of the left wing C, rad
Y_VEL = 9  # 9:12  A's CG velocity in A's frame (U, V, W), m/s
Y_OMEGA = 12  # 12:15 A's angular velocity in A's frame (P, Q, R), rad/s
Y_THETADOT_B = 15  # rad/s
Y_THETADOT_C = 16  # rad/s
N_STATE = 17
N_SPEEDS = 8  # generalized speeds: U V W P Q R thetadot_B thetadot_C

# ---- hinge modes --------------------------------------------------------------------------------
MODE_HELD = 0  # folded and held by the release mechanism (theta, thetadot fixed)
MODE_FREE = 1  # released: spring driving, the arrival absorber near the end of the stroke
MODE_LOCKED = 2  # reached 180 deg once: the latch (or the linear stop) holds it
MODE_RIGID = 3  # reached 180 deg under the kinematic lock: rigid with A (theta, thetadot fixed)

# ---- option codes: each option's index in its table in sim_core.config ---------------------------
# end-of-stroke models (hinges.lock.model):
# a two-sided linear spring-damper about 180 deg (absorber and lock in one)
LOCK_LINEAR_STOP = LOCK_MODELS.index("linear_stop")
# a latch engaging at 180 deg, holding with structural stiffness
LOCK_LATCH = LOCK_MODELS.index("latch")
# a rigid lock: a plastic impact at 180 deg, then MODE_RIGID
LOCK_KINEMATIC = LOCK_MODELS.index("kinematic")
# gust models (gust.model) and axes (gust.axis):
# uniform wind from t = 0 on an aircraft at rest sideways in the ground frame
GUST_STEADY = GUST_MODELS.index("steady")
# the aircraft drifts with the air; a discrete 1-cos gust over 2 H of fall
GUST_ONE_MINUS_COS = GUST_MODELS.index("one_minus_cos")
# the aircraft drifts with the air; a 1-cos rise over H of fall, then held
GUST_RAMP_HOLD = GUST_MODELS.index("ramp_hold")
# the gust blows along a fixed inertial direction (the initial -Y_A)
AXIS_INERTIAL = GUST_AXES.index("inertial")
# the gust blows along A's current -Y axis (always side-on)
AXIS_BODY = GUST_AXES.index("body")
# sideslip rules (aero.sideslip):
# forces from the chord-normal velocity; spanwise flow: friction only
SIDESLIP_CROSSFLOW = SIDESLIP_RULES.index("crossflow")
# forces from the whole velocity, as for a plate with no preferred chord
SIDESLIP_ISOTROPIC = SIDESLIP_RULES.index("isotropic")

# ---- scalar parameters P ------------------------------------------------------------------------
P_AERO_ON = 0
P_GRAV_ON = 1
P_G0 = 2
P_R_MARS = 3
P_ATM = 4  # 4:12 atmosphere fit: T_low_c0, T_low_slope, T_high_c0, T_high_slope, h_break, p0_kPa,
#            p_decay, R_gas (kJ/kg/K)
P_WIND = 12  # 12:15 gust amplitude times its direction, inertial frame N (m/s)
P_FUS_CDA = 15  # fuselage drag area, m^2
P_CF_SPAN = 16  # spanwise friction coefficient
P_B_A = 17  # centre-wing span b_A, m (Eq. 15)
P_CLEARANCE = 18  # tip-to-plate contact distance, m
P_CONTACT_ON = 19
P_BODY = 20  # 3 bodies x 10: mass, inertia row-major (9) in own frame about own CG
BODY_STRIDE = 10
P_HINGE = 50  # 2 hinges (B, C) x HINGE_STRIDE
HINGE_STRIDE = 25
H_POINT_A = 0  # 0:3  hinge point in A's frame, relative to A's CG
H_AXIS = 3  # 3:6  unit axis in A's frame; positive rotation increases theta
H_POINT_W = 6  # 6:9  hinge point in the wing's frame, relative to the wing's CG
H_T_DEPLOY = 9  # spring torque T_deploy, N m
H_K_STOP = 10  # linear stop stiffness, N m / rad
H_C_STOP = 11  # linear stop damping, N m s / rad
H_TIP_W = 12  # 12:15 a point on the wing's tip chord line, wing frame
H_RAMP = 15  # linear stop and seat damping ramp-in penetration, rad
H_K_SEAT = 16  # folded-seat stiffness, N m / rad
H_C_SEAT = 17  # folded-seat damping, N m s / rad
H_LOCK_MODEL = 18  # LOCK_*
H_ABS_START = 19  # angle where the arrival absorber engages, rad (pi - its stroke)
H_ABS_C = 20  # absorber damping coefficient at full engagement, N m s / rad (0: no absorber)
H_ABS_EXP = 21  # absorber progression exponent p: c = c_max x^p over the engagement x in [0, 1]
H_K_LATCH = 22  # latch stiffness, N m / rad
H_C_LATCH = 23  # latch damping, N m s / rad
H_LATCH_RAMP = 24  # latch damping ramp-in penetration, rad
P_TABLE_A0 = 100  # first angle of the aero table, rad
P_TABLE_DA = 101  # uniform angle step of the aero table, rad
P_GUST_MODEL = 102  # GUST_*
P_GUST_H = 103  # gust gradient distance H, m of fall
P_H0 = 104  # initial height, m (the gust's profile is a function of the distance fallen)
P_GUST_AXIS = 105  # AXIS_*
P_SIDESLIP = 106  # SIDESLIP_*
N_P = 107

# ---- plate rows -----------------------------------------------------------------------------------
PL_BODY = 0  # 0 = A, 1 = B, 2 = C
PL_REF = 1  # 1:4  reference point (mid chord, mid span) in the body frame, rel. CG
PL_X = 4  # 4:7  chordwise unit axis (towards the leading edge)
PL_Y = 7  # 7:10 spanwise unit axis
PL_Z = 10  # 10:13 normal (suction side is -Z for positive alpha)
PL_AREA = 13
PL_CHORD = 14
PL_IS_CENTRE_WING = 15  # 1 for the plate whose normal force is F_ZAw of Eq. (15)
N_PL = 16

# ---- auxiliary outputs (loads), computed with every derivative ----------------------------------
A_LOAD_FACTOR_ACCEL = 0  # accelerometer on A: -(aero + hinge forces on A)_Z / (m_A g)
A_M_HINGE_B = 1  # X_A-component of the hinge moment on B (positive into the stop), N m
A_M_HINGE_C = 2  # X_A-component of the hinge moment on C (negative into the stop), N m
A_M_BENDING = 3  # Eq. (15), N m
A_F_ZAW = 4  # upward normal aerodynamic force on the centre wing, N
A_LOAD_FACTOR_AERO = 5  # total aerodynamic force along -Z_A / (m_total g): the body normal
A_HEIGHT = 6  # m
A_ALPHA = 7  # A's angle of attack, deg
A_BETA = 8  # A's sideslip, deg
A_AIRSPEED = 9  # m/s
A_QBAR = 10  # dynamic pressure at A, Pa
A_TAU_B = 11  # total hinge torque on B about its axis (spring + stop, or holding), N m
A_TAU_C = 12
A_FH_B = 13  # 13:16 hinge reaction force on B, A's frame, N
A_TH_B = 16  # 16:19 hinge reaction moment on B about the hinge point, A's frame, N m
A_FH_C = 19
A_TH_C = 22
A_RHO = 25  # kg/m^3
A_G = 26  # m/s^2
A_LOAD_FACTOR_LIFT = 27  # total aerodynamic force normal to A's airflow (lift) / (m_total g)
A_WIND = 28  # 28:31 the wind at A, inertial frame N, m/s
N_AUX = 31

# ---- work array of dynamics.rhs (float scratch, reused between calls) -------------------------
# Blocks one after another: each offset is the one before plus that block's size; the comment gives
# the block's shape, stored row-major. Bodies are indexed 0 = A, 1 = B, 2 = C; hinges 0 = B, 1 = C.
W_VP = 0  # (3, 3, N_SPEEDS) partial velocities V_i of the bodies' CGs, A's frame
W_WP = W_VP + 3 * 3 * N_SPEEDS  # (3, 3, N_SPEEDS) partial angular velocities W_i
W_A0 = W_WP + 3 * 3 * N_SPEEDS  # (3, 3) velocity-dependent CG accelerations a0_i
W_ALPHA0 = W_A0 + 3 * 3  # (3, 3) velocity-dependent angular accelerations alpha0_i
W_VEL = W_ALPHA0 + 3 * 3  # (3, 3) CG velocities v_i
W_OMEGA = W_VEL + 3 * 3  # (3, 3) angular velocities w_i
W_INERTIA = W_OMEGA + 3 * 3  # (3, 9) inertia about the own CG in A's frame, row-major
W_ROT = W_INERTIA + 3 * 9  # (3, 9) rotation of each body's frame to A's, row-major
W_RHO_H = W_ROT + 3 * 9  # (2, 3) hinge point -> wing CG, A's frame
W_BODY_MASS = W_RHO_H + 2 * 3  # (3,) body masses
W_FORCE = W_BODY_MASS + 3  # (3, 3) external force on each body (weight, aerodynamics)
W_TORQUE = W_FORCE + 3 * 3  # (3, 3) external moment on each body about its CG
W_TAU = W_TORQUE + 3 * 3  # (2,) hinge torques: spring and stop, or the holding torque
W_MASS = W_TAU + 2  # (N_SPEEDS, N_SPEEDS) generalized mass matrix (the kinematic lock reads it)
W_BIAS = W_MASS + N_SPEEDS * N_SPEEDS  # (N_SPEEDS,) generalized forces less the bias terms, Q
W_FACTOR = W_BIAS + N_SPEEDS  # (N_SPEEDS, N_SPEEDS) Cholesky factor of the constrained M (lower)
W_UDOT = W_FACTOR + N_SPEEDS * N_SPEEDS  # (N_SPEEDS,) right-hand side, solved in place to udot
W_M_HINGE = W_UDOT + N_SPEEDS  # (2,) X_A-components of the hinge moments on B and C
W_ACC_WING = W_M_HINGE + 2  # (3,) a wing's CG acceleration, A's frame
W_ALPHA_WING = W_ACC_WING + 3  # (3,) a wing's angular acceleration, A's frame
N_WORK = W_ALPHA_WING + 3
