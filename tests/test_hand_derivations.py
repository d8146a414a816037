"""Evaluation quantities at states built by hand, against numbers derived here from the paper.

Each expected value is worked out in the comments from the paper's equations (Eqs. 1, 13-15,
Table 2, Table 3), the atmosphere fit and the lift/drag of a flat plate read from the shipped
table's rows at tabulated angles. None of them is computed by calling sim_core's own formulas: the
kernel resolves plate forces in each plate's axes, while these derivations use lift perpendicular
and drag parallel to the relative wind, so a sign or factor slip in either shows up as a mismatch.

Frames (layout.py): A's body axes X forward, Y right (towards wing B), Z down. A positive angle of
attack a means the air meets the aircraft from below: A's velocity relative to the air is
V (cos a, 0, sin a) in A's frame.
"""

import math

import numpy as np
import pytest

from sim_core import layout as L
from sim_core import load_config
from sim_core.dynamics import WORK_SIZE, rhs
from sim_core.evaluation import evaluate_series, margin
from sim_core.model import build_model
from sim_core.trim import trim

# --- numbers of the paper and the shipped data, written out once ------------------------------
H = 8000.0  # m, Table 4
V = 65.0  # m/s, Table 4
# NASA Glenn fit at 8 km (h >= 7000 m): T = -23.4 - 0.00222 h degC, p = 0.699 exp(-0.00009 h) kPa,
# rho = p / (0.1921 (T + 273.1)):  T = 231.94 K, p = 0.340240 kPa, rho = 0.0076363 kg/m^3.
RHO_8KM = 0.699 * math.exp(-0.00009 * H) / (0.1921 * (-23.4 - 0.00222 * H + 273.1))
# gravity by the law of gravity: 3.71 (3389.5 / 3397.5)^2 = 3.6925 m/s^2
G_8KM = 3.71 * (3389.5e3 / (3389.5e3 + H)) ** 2
M_TOTAL = 4.3 + 2 * 0.16  # kg, Table 3
S_PLATE = 0.51 * 0.80  # m^2, chord x span of the centre wing and of each outer wing (Table 3)
B_A = 0.80  # m, centre-wing span (Table 3)
S_HT, S_VT, CF_SPAN, CDA_FUS = 0.233, 0.131, 0.0175, 0.003  # shipped tail areas, friction, drag
# the shipped sharp-stall table's rows (data/flat_plate_360.csv): alpha_deg -> (CL, CD)
TABLE_ROWS = {
    10: (0.871259, 0.173626),
    5: (0.458674, 0.060129),
    0: (0.000000, 0.020000),
    -5: (-0.458674, 0.060129),
    -10: (-0.871259, 0.173626),
    -15: (-0.939711, 0.271795),
}
# Eq. (1) at the design condition: q = 0.5 rho V^2 = 16.132 Pa,
# T_aero = q S_out b_out C_L,W,max / 2 = 16.132 x 0.408 x 0.8 x 1 / 2 = 2.6327 N m
Q_DESIGN = 0.5 * RHO_8KM * V**2
T_AERO = Q_DESIGN * S_PLATE * 0.80 * 1.0 / 2.0
K_STOP = 22.0  # N m/rad, the shipped compliant stop


def test_written_out_numbers_are_the_papers():
    assert RHO_8KM == pytest.approx(0.00764, abs=1e-5)  # model-notes: 0.00764 at 8 km
    assert G_8KM == pytest.approx(3.69, abs=0.005)
    assert Q_DESIGN == pytest.approx(16.1, abs=0.05)  # model-notes: 16.1 Pa
    assert T_AERO == pytest.approx(2.633, abs=0.001)


def _eval_state(cfg, y, modes):
    """The kernel's loads (layout.A_*) and state derivative at a hand-built state."""
    m = build_model(cfg)
    f = np.empty(L.N_STATE)
    aux = np.empty(L.N_AUX)
    code = rhs(
        y, np.array(modes, dtype=np.int64), m.P, m.plates, m.table, f, aux, np.empty(WORK_SIZE)
    )
    assert code == 0
    return aux, f, m


def _state(alpha_deg=0.0, theta_B=0.0, theta_C=0.0, omega=(0.0, 0.0, 0.0), speed=V):
    """A at 8 km, nose down (the paper's Euler reference), moving at ``speed`` relative to still
    air at angle of attack ``alpha_deg``; wing angles in rad (0 folded, pi deployed), at rest
    relative to A."""
    a = math.radians(alpha_deg)
    y = np.zeros(L.N_STATE)
    y[L.Y_POS] = -H
    y[L.Y_QUAT] = 1.0
    y[L.Y_THETA_B], y[L.Y_THETA_C] = theta_B, theta_C
    y[L.Y_VEL : L.Y_VEL + 3] = [speed * math.cos(a), 0.0, speed * math.sin(a)]
    y[L.Y_OMEGA : L.Y_OMEGA + 3] = omega
    return y


def _held(aux, n):
    """The evaluated series of a run that stays n samples at the state whose loads are aux."""
    names = {
        "load_factor_aero": L.A_LOAD_FACTOR_AERO,
        "M_hinge_B": L.A_M_HINGE_B,
        "M_hinge_C": L.A_M_HINGE_C,
        "M_bending": L.A_M_BENDING,
    }
    return {k: np.full(n, aux[i]) for k, i in names.items()}


def _normal_force_coefficient(alpha_deg):
    """Flat plate: the force normal to the chord from lift (perpendicular to the relative wind)
    and drag (along it), CN = CL cos a + CD sin a."""
    CL, CD = TABLE_ROWS[alpha_deg]
    a = math.radians(alpha_deg)
    return CL * math.cos(a) + CD * math.sin(a)


@pytest.fixture(scope="module")
def still_air():
    """No wind; the shipped sharp-stall table, whose rows TABLE_ROWS quotes (the gentle table is
    the same below the stall, 13 deg; the tail's -15 deg row differs)."""
    return load_config(overrides={"gust.speed_mps": 0.0, "aero.table_file": "flat_plate_360.csv"})


@pytest.mark.parametrize("alpha_deg", [10, -10])
def test_load_factor_of_the_rigid_folded_aircraft(still_air, alpha_deg):
    """Both wings held folded, no rotation: the aircraft is one rigid body.

    Hand derivation. Every plate sees the same relative wind (omega = 0); a flat plate's force is
    the same either side up, so the two folded wings carry what they would deployed. Body-Z force
    of a plate at incidence a_p (lift L = q S CL(a_p) perpendicular to the wind, drag D = q S CD(a_p)
    along it, the wind at angle a to body X): Z = -(L cos a + D sin a). The horizontal tail sits at
    5 deg leading edge down, so a_p = a - 5 deg. The fin (at zero incidence) adds only spanwise
    friction q S_vt cf sin a along -Z, the fuselage drag q CdA sin a. Hence the normal force

        N = q [3 S (CL(a) cos a + CD(a) sin a) + S_ht (CL(a-5) cos a + CD(a-5) sin a)
               + (S_vt cf + CdA) sin a]

    and the standard load factor n = N / (m_total g). The accelerometer on A reads the same here:
    A's specific force is the rigid body's a_cg - g plus alpha x (r_A - r_cg), and r_A - r_cg lies
    along Z (every CG at x = 0.2 m; the folded wings at y = 0 below A), so its Z component vanishes.
    a = +10 deg (pull-up): n = +1.1307; a = -10 deg (push-over): n = -1.2432.
    """
    aux, _, _ = _eval_state(still_air, _state(alpha_deg), [L.MODE_HELD, L.MODE_HELD])
    a = math.radians(alpha_deg)
    q = 0.5 * RHO_8KM * V**2
    CL_t, CD_t = TABLE_ROWS[alpha_deg - 5]
    N = q * (
        3 * S_PLATE * _normal_force_coefficient(alpha_deg)
        + S_HT * (CL_t * math.cos(a) + CD_t * math.sin(a))
        + (S_VT * CF_SPAN + CDA_FUS) * math.sin(a)
    )
    n_hand = N / (M_TOTAL * G_8KM)
    assert n_hand == pytest.approx({10: 1.1307, -10: -1.2432}[alpha_deg], abs=1e-4)
    assert aux[L.A_LOAD_FACTOR_ACCEL] == pytest.approx(n_hand, rel=1e-9)
    assert aux[L.A_LOAD_FACTOR_AERO] == pytest.approx(n_hand, rel=1e-9)
    assert math.copysign(1.0, aux[L.A_LOAD_FACTOR_AERO]) == math.copysign(1.0, alpha_deg)
    # lift, normal to the airflow: every plate's L; the fin's spanwise friction (along -Z) and its
    # chordwise drag q_x S_vt CD(0), q_x = q cos^2 a, tilt with the wind; the fuselage's drag does not
    lift = q * (
        3 * S_PLATE * TABLE_ROWS[alpha_deg][0]
        + S_HT * CL_t
        + S_VT * CF_SPAN * math.sin(a) * math.cos(a)
        - S_VT * TABLE_ROWS[0][1] * math.cos(a) ** 2 * math.sin(a)
    )
    assert aux[L.A_LOAD_FACTOR_LIFT] == pytest.approx(lift / (M_TOTAL * G_8KM), rel=1e-9)
    # F_ZAw of Eq. (15): the centre wing's upward normal force, q S CN(a) = +5.8457 N at +10 deg
    assert aux[L.A_F_ZAW] == pytest.approx(
        q * S_PLATE * _normal_force_coefficient(alpha_deg), rel=1e-9
    )
    assert aux[L.A_F_ZAW] == pytest.approx(5.8457 * alpha_deg / 10, abs=1e-4)
    assert aux[L.A_ALPHA] == pytest.approx(alpha_deg, abs=1e-9)
    assert aux[L.A_AIRSPEED] == pytest.approx(V)
    assert aux[L.A_QBAR] == pytest.approx(q, rel=1e-12)


LINEAR_STOP = {"hinges.lock.model": "linear_stop"}


def test_hinge_moments_of_wings_held_on_the_stop(cfg):
    """Both wings deployed past aligned on the linear stop, at rest, no air, no gravity.

    Hand derivation. The hinge passes, about its axis, only the spring and stop torques (a
    revolute joint's constraint moment is perpendicular to its axis). Spring: T_deploy = F T_aero
    = 0.7 x 2.6327 = 1.8429 N m, deploying. Stop at penetration d past 180 deg: -k d. The torque on
    the wing about its own deploying axis is T_deploy - k d; the right wing deploys about -X_A and
    the left about +X_A, so the X_A components (the sign convention of Sec. 5.2) are
        M_hinge_B = -(T_deploy - k d_B) = 22 x 0.3 - 1.8429 = +4.7571 N m (into the stop: positive)
        M_hinge_C = +(T_deploy - k d_C) = 1.8429 - 22 x 0.2 = -2.5571 N m (into the stop: negative)
    Evaluated hinge moment max(M_B, -M_C) = 4.7571 N m, margin 18 - 4.7571 = 13.2429 N m.
    Eq. (15): no air, F_ZAw = 0; opposite signs, so M_b/2 = sgn(M_B) min(|M_B|, |M_C|) = +2.5571.
    """
    c = cfg.replace(**{"aero.enabled": False, "gravity.enabled": False, **LINEAR_STOP})
    y = _state(0.0, math.pi + 0.3, math.pi + 0.2)
    aux, _, model = _eval_state(c, y, [L.MODE_LOCKED, L.MODE_LOCKED])
    T_deploy = 0.7 * T_AERO
    assert model.T_deploy == pytest.approx(T_deploy, rel=1e-12)
    assert aux[L.A_M_HINGE_B] == pytest.approx(K_STOP * 0.3 - T_deploy, rel=1e-9)
    assert aux[L.A_M_HINGE_C] == pytest.approx(T_deploy - K_STOP * 0.2, rel=1e-9)
    assert aux[L.A_M_HINGE_B] == pytest.approx(4.7571, abs=1e-4)
    assert aux[L.A_M_HINGE_C] == pytest.approx(-2.5571, abs=1e-4)
    assert aux[L.A_M_BENDING] == pytest.approx(2.5571, abs=1e-4)
    assert aux[L.A_F_ZAW] == 0.0
    # the margins of a run that held this state throughout (Eq. 13)
    ev = evaluate_series(
        np.array([0.0, 1.0, 2.0]), _held(aux, 3), c.limits, {"right": 0.5, "left": 0.2}, 2.0
    )
    assert ev.margins["hinge_moment"] == pytest.approx(18.0 - 4.7571, abs=1e-4)
    assert ev.margins["wing_bending"] == pytest.approx(min(2.5571 + 16.0, 26.0 - 2.5571), abs=1e-4)
    assert ev.status == "success"


def test_mirror_case_swaps_the_signs(cfg):
    """The same state mirrored (d_B = 0.2, d_C = 0.3): M_B = 22 x 0.2 - 1.8429 = +2.5571,
    M_C = 1.8429 - 22 x 0.3 = -4.7571; Eq. (15) gives sgn(M_B) min = +2.5571 again. Now the left
    hinge carries the evaluated moment, max(M_B, -M_C) = 4.7571 N m: margin 13.2429 N m."""
    c = cfg.replace(**{"aero.enabled": False, "gravity.enabled": False, **LINEAR_STOP})
    aux, _, _ = _eval_state(
        c, _state(0.0, math.pi + 0.2, math.pi + 0.3), [L.MODE_LOCKED, L.MODE_LOCKED]
    )
    assert aux[L.A_M_HINGE_B] == pytest.approx(2.5571, abs=1e-4)
    assert aux[L.A_M_HINGE_C] == pytest.approx(-4.7571, abs=1e-4)
    assert aux[L.A_M_BENDING] == pytest.approx(2.5571, abs=1e-4)
    ev = evaluate_series(
        np.array([0.0, 1.0]), _held(aux, 2), c.limits, {"right": 0.5, "left": 0.2}, 1.0
    )
    assert ev.margins["hinge_moment"] == pytest.approx(18.0 - 4.7571, abs=1e-4)
    assert ev.extrema["hinge_moment"]["max"] == pytest.approx(4.7571, abs=1e-4)


def test_latch_and_absorber_torques(cfg):
    """The end of the stroke in two parts (hinges.latch, hinges.absorber), no air, no gravity.

    Hand derivation. Latched right wing 0.1 deg past aligned, at rest: the latch pushes back with
    k_L d = 2000 x 0.0017453 = 3.4907 N m against the spring's 1.8429 N m, so the hinge carries
    M_B = k_L d - T_deploy = +1.6478 N m (into the latch: positive). Left wing still in its stroke,
    40 deg short of aligned, deploying at 10 rad/s: the absorber (engaged over the last 80 deg) is
    half engaged, x = 0.5, c = c_max x^p = 1.0 x 0.5^2 = 0.25 N m s/rad, so it brakes with
    0.25 x 10 = 2.5 N m; the wing feels T_deploy - 2.5 = -0.6571 N m about its deploying axis
    (+X_A for the left wing): the hinge pushes it back towards folding, the sense Sec. 5.2 makes
    negative on the left (as when it resists lift into the latch), so M_C = -0.6571 N m.
    """
    c = cfg.replace(
        **{
            "aero.enabled": False,
            "gravity.enabled": False,
            "hinges.lock.model": "latch",
            "hinges.latch.stiffness_Nm_per_rad": 2000.0,
            "hinges.absorber.stroke_deg": 80.0,
            "hinges.absorber.c_max_Nms_per_rad": 1.0,
            "hinges.absorber.exponent": 2.0,
        }
    )
    y = _state(0.0, math.pi + math.radians(0.1), math.pi - math.radians(40.0))
    y[L.Y_THETADOT_C] = 10.0
    aux, _, model = _eval_state(c, y, [L.MODE_LOCKED, L.MODE_FREE])
    T_deploy = 0.7 * T_AERO
    assert aux[L.A_M_HINGE_B] == pytest.approx(2000.0 * math.radians(0.1) - T_deploy, rel=1e-9)
    assert aux[L.A_M_HINGE_B] == pytest.approx(1.6478, abs=1e-4)
    assert aux[L.A_M_HINGE_C] == pytest.approx(T_deploy - 2.5, rel=1e-9)
    assert aux[L.A_M_HINGE_C] == pytest.approx(-0.6571, abs=1e-4)
    # the latch holds: 18 N m (the limit) deflects it 18 / 2000 rad = 0.52 deg
    assert math.degrees(18.0 / model.P[L.P_HINGE + L.H_K_LATCH]) < 1.0


def test_bending_of_the_deployed_wing_in_a_pull_up(still_air):
    """Deployed wings exactly aligned (no stop penetration), at 10 deg angle of attack.

    Hand derivation. Hinge moments: only the spring torque, M_B = -1.8429, M_C = +1.8429 N m (the
    spring pulls each wing towards the stop). F_ZAw = q S CN(10 deg) = 16.132 x 0.408 x
    (0.871259 cos 10 + 0.173626 sin 10) = +5.8457 N (upward in a pull-up). Eq. (15), opposite
    signs: M_b/2 = F_ZAw b_A / 8 + sgn(M_B) min(|M_B|, |M_C|) = 0.58457 - 1.8429 = -1.2583 N m.
    The standard load factor is the folded aircraft's (all three wing plates at 10 deg): 1.1307.
    """
    aux, _, _ = _eval_state(
        still_air, _state(10.0, math.pi, math.pi), [L.MODE_LOCKED, L.MODE_LOCKED]
    )
    T_deploy = 0.7 * T_AERO
    F_ZAw = Q_DESIGN * S_PLATE * _normal_force_coefficient(10)
    assert aux[L.A_M_HINGE_B] == pytest.approx(-T_deploy, rel=1e-9)
    assert aux[L.A_M_HINGE_C] == pytest.approx(T_deploy, rel=1e-9)
    assert aux[L.A_F_ZAW] == pytest.approx(F_ZAw, rel=1e-9)
    assert aux[L.A_M_BENDING] == pytest.approx(F_ZAw * B_A / 8 - T_deploy, rel=1e-9)
    assert aux[L.A_M_BENDING] == pytest.approx(-1.2583, abs=1e-4)
    assert aux[L.A_LOAD_FACTOR_AERO] == pytest.approx(1.1307, abs=1e-4)


def test_pure_roll_rate_is_damped_and_lifts_the_downgoing_wing(still_air):
    """Deployed, aligned, pure roll rate p about X_A (right wing moving down), tails removed.

    Hand derivation. The outer-wing plates' reference points sit at y = +-0.8 m; omega x r adds a
    body-Z velocity p y there: the right plate meets the air at atan(0.8 p / V) from below, the left
    at minus that. Choose p = V tan 5 deg / 0.8 = 7.1088 rad/s, so the plates are at +-5 deg (table
    rows). Local q' = q / cos^2(5 deg) = 16.256 Pa; normal force on each N = q' S CN(5 deg), CN = 0.458674
    cos 5 + 0.060129 sin 5 = 0.462169: 3.0651 N, upward on the right, downward on the left.
    Roll moment about A's CG: sum y F_z = 0.8 (-N) + (-0.8)(+N) = -1.6 N = -4.9042 N m, opposing p.
    The centre plate (y = 0) sees no change: F_ZAw = 0 at zero angle of attack. The normal forces
    cancel: the standard load factor is zero. A roll rate raises no load factor of its own.
    """
    c = still_air.replace(
        **{
            "tail.horizontal.area_m2": 0.0,
            "tail.vertical.area_m2": 0.0,
            "aero.fuselage_drag_area_m2": 0.0,
        }
    )
    p = V * math.tan(math.radians(5.0)) / 0.8
    y = _state(0.0, math.pi, math.pi, omega=(p, 0.0, 0.0))
    aux, _, _ = _eval_state(c, y, [L.MODE_LOCKED, L.MODE_LOCKED])
    q_local = Q_DESIGN / math.cos(math.radians(5.0)) ** 2
    N = q_local * S_PLATE * _normal_force_coefficient(5)
    assert N == pytest.approx(3.0651, abs=1e-4)
    assert aux[L.A_F_ZAW] == pytest.approx(0.0, abs=1e-9)
    assert aux[L.A_LOAD_FACTOR_AERO] == pytest.approx(0.0, abs=1e-9)
    # the roll moment, through the rigid-body response of the aircraft with the wings held
    # aligned (HELD): I_xx,total p' = L_roll, with I_xx,total = I_A + 2 (I_w + m_w 0.8^2) about
    # A's CG (Table 3), and the product I_xz coupling the yaw row. Solve the 2x2 X-Z block:
    _, f, _ = _eval_state(c, y, [L.MODE_HELD, L.MODE_HELD])
    Ixx = 0.20 + 2 * (0.0087 + 0.16 * 0.8**2)
    Izz = 1.2 + 2 * (0.012 + 0.16 * 0.8**2)
    Ixz = -0.088
    L_roll = -1.6 * N
    # drag of the two outer plates (D = q' S CD(5 deg)) acts along -x at y = +-0.8: equal, no yaw
    pdot, rdot = np.linalg.solve([[Ixx, Ixz], [Ixz, Izz]], [L_roll, 0.0])
    assert L_roll == pytest.approx(-4.9042, abs=1e-4)
    assert f[L.Y_OMEGA] == pytest.approx(pdot, rel=1e-6)
    assert f[L.Y_OMEGA] < 0 < p  # roll damping
    assert f[L.Y_OMEGA + 2] == pytest.approx(rdot, rel=1e-6)


def test_gust_meets_the_aircraft_from_the_right(cfg):
    """Nose down, right wing east; a 30 m/s gust towards -Y0 (west), Sec. 5.4 (the steady model:
    the full gust at t = 0; the 1-cos model meets the same wind after falling H).

    Hand derivation. Velocity relative to the air in A's frame: (65, 0, 0) - (0, -30, 0) =
    (65, 30, 0): 71.589 m/s, sideslip asin(30 / 71.589) = +24.78 deg (air from the right).
    """
    y = _state(0.0)
    aux, _, _ = _eval_state(cfg.replace(**{"gust.model": "steady"}), y, [L.MODE_HELD, L.MODE_HELD])
    assert aux[L.A_AIRSPEED] == pytest.approx(math.hypot(65.0, 30.0))
    assert aux[L.A_BETA] == pytest.approx(math.degrees(math.asin(30.0 / math.hypot(65.0, 30.0))))
    assert aux[L.A_BETA] == pytest.approx(24.78, abs=0.01)


def test_limits_follow_their_formulas(cfg):
    """Table 2 against the formulas it was built from (m_total = 4.62 kg, g = 3.7, b = 2.4 m).

    Hinge reaction moment, Eq. (14) with n_limit = 8: 8 x 4.62 x 3.7 x 0.8^2 / (2 x 2.4) = 18.23 N m
    (Table 2: 18). Main-wing bending at the limit load factors, n m_total g b / 8 (uniform lift on
    the half span): n = 5 gives 25.64 N m (Table 2: 26), n = -3 gives -15.38 N m (Table 2: -16).
    Load factor: the limit load factors themselves, 5 and -3 (Sec. 5.2).
    """
    lim = cfg.limits
    m_total = sum(getattr(cfg.bodies, b).mass_kg for b in "ABC")
    b = cfg.geometry.span_centre_m + 2 * cfg.geometry.span_outer_m
    assert m_total == pytest.approx(4.62) and b == pytest.approx(2.4)
    g = 3.7  # Table 4
    assert lim.load_factor_max == 5.0 and lim.load_factor_min == -3.0
    assert lim.hinge_moment_max_Nm == round(8 * m_total * g * (b / 3) ** 2 / (2 * b))
    assert lim.bending_max_Nm == pytest.approx(5 * m_total * g * b / 8, abs=0.5)
    assert lim.bending_min_Nm == pytest.approx(-3 * m_total * g * b / 8, abs=0.7)
    assert lim.bending_min_Nm < -3 * m_total * g * b / 8  # Table 2 rounds outward


def test_margin_of_a_pull_up_and_a_push_over():
    """Eq. (13) on a load-factor history that pulls up to 4.2 and pushes over to -1.5:
    min(min - (-3), 5 - max) = min(1.5, 0.8) = 0.8; a history reaching 5.5 has margin -0.5."""
    t = np.linspace(0.0, 2.0, 201)
    n = 1.35 + 2.85 * np.sin(2 * np.pi * t)  # extremes 4.2 and -1.5 (samples hit them exactly)
    assert margin(t, n, -3.0, 5.0) == pytest.approx(0.8, abs=1e-9)
    assert margin(t, n + 1.3, -3.0, 5.0) == pytest.approx(-0.5, abs=1e-9)


def test_trim_is_an_equilibrium_glide(cfg):
    """What the trim is for: at the trimmed state the deployed aircraft neither pitches nor
    accelerates. Checked from the plate forces by hand, not from the trim solver's residual.

    Hand derivation at the trim (alpha a, airspeed V, flight-path angle gamma), no wind, wings
    aligned and rigid. Per plate, lift L = q S CL(a_p) perpendicular to the wind and drag
    D = q S CD(a_p) along it (a_p = a for the wing plates, a - 5 deg for the horizontal tail, 0 for
    the fin, whose only other force is spanwise friction q S_vt cf sin a). Lift equals the weight
    component normal to the path, sum L = m g cos(gamma); drag the component along it,
    sum D = -m g sin(gamma). Pitching moment about the CG (y-components of r x F, plus the plates'
    moments q S c CM(a_p) about their mid-chords): every plate's reference point at body
    (x_r, 0, z_r) gives z_r F_x - x_r F_z; the sum vanishes.
    """
    tr = trim(cfg)
    a = math.radians(tr.alpha_deg)
    gam = math.radians(tr.gamma_deg)
    rho = RHO_8KM
    q = 0.5 * rho * tr.airspeed**2
    table = np.loadtxt(cfg.table_path(), delimiter=",", comments="#", skiprows=6)

    def coeffs(deg):  # linear interpolation of the table's rows (alpha_deg, CL, CD, CM)
        return [float(np.interp(deg, table[:, 0], table[:, k])) for k in (1, 2, 3)]

    # wind direction (velocity relative to air) in body axes and the lift direction (up = -Z side)
    vhat = np.array([math.cos(a), 0.0, math.sin(a)])
    lhat = np.array([math.sin(a), 0.0, -math.cos(a)])
    plates = [  # (area, chord, incidence deg, ref point x, z in A's body frame rel. CG)
        (S_PLATE, 0.51, 0.0, -(0.255 - 0.2), 0.0),  # centre wing, mid chord 0.255 m aft of the LE
        (S_PLATE, 0.51, 0.0, -(0.255 - 0.2), 0.0),  # right wing
        (S_PLATE, 0.51, 0.0, -(0.255 - 0.2), 0.0),  # left wing
        (S_HT, 0.25, 5.0, -(1.10 - 0.2), 0.0),  # horizontal tail, incidence 5 deg LE down
    ]
    lift = drag = moment = 0.0
    for S, c, inc, xr, zr in plates:
        CL, CD, CM = coeffs(tr.alpha_deg - inc)
        F = q * S * (CL * lhat - CD * vhat)
        lift += q * S * CL
        drag += q * S * CD
        moment += zr * F[0] - xr * F[2] + q * S * c * CM
    # fin: zero incidence, drag q S CD(0) along -x at its local wind component V cos a, and
    # spanwise friction q S_vt cf sin a along -Z (the fin's span axis is -Z); centre at 0.15 m up
    CD0 = coeffs(0.0)[1]
    F_fin = np.array(
        [
            -0.5 * rho * (tr.airspeed * math.cos(a)) ** 2 * S_VT * CD0,
            0.0,
            -q * S_VT * CF_SPAN * math.sin(a),
        ]
    )
    F_fus = -q * CDA_FUS * vhat
    moment += (-0.15) * F_fin[0] - (-(1.10 - 0.2)) * F_fin[2]
    for F in (F_fin, F_fus):
        lift += float(F @ lhat)
        drag += -float(F @ vhat)
    W = M_TOTAL * G_8KM
    assert lift == pytest.approx(W * math.cos(gam), rel=1e-6)
    assert drag == pytest.approx(-W * math.sin(gam), rel=1e-6)
    wing_moment = 3 * q * S_PLATE * 0.055 * 1.0  # scale: the wing lift's arm about the CG
    assert abs(moment) < 1e-6 * wing_moment
    # and the paper's trim (Sec. 3): 8.8 deg at 65 m/s
    assert tr.alpha_deg == pytest.approx(8.8, abs=0.05)
    assert tr.airspeed == pytest.approx(65.0, abs=0.5)
