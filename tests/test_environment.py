"""Atmosphere, gravity and Eq. (1) against hand-worked values."""

import math

import numpy as np
import pytest

from sim_core.environment import atmosphere, gravity, wind_vector
from sim_core.model import T_aero, build_model


def test_atmosphere_at_sea_level_and_8km(cfg):
    P = build_model(cfg).P
    T0, p0, rho0 = atmosphere(0.0, P)
    assert T0 == pytest.approx(-31.0 + 273.1)
    assert p0 == pytest.approx(699.0)
    assert rho0 == pytest.approx(0.699 / (0.1921 * 242.1), rel=1e-12)
    T8, p8, rho8 = atmosphere(8000.0, P)
    assert T8 == pytest.approx(-23.4 - 0.00222 * 8000 + 273.1)  # 231.94 K
    assert p8 == pytest.approx(699.0 * math.exp(-0.72))  # 340.3 Pa
    assert rho8 == pytest.approx(0.00764, abs=5e-6)  # model-notes: 0.00764; paper "about 0.008"


def test_temperature_branch_changes_at_7km(cfg):
    P = build_model(cfg).P
    assert atmosphere(6999.0, P)[0] == pytest.approx(-31 - 0.000998 * 6999 + 273.1)
    assert atmosphere(7000.0, P)[0] == pytest.approx(-23.4 - 0.00222 * 7000 + 273.1)


def test_gravity_inverse_square(cfg):
    P = build_model(cfg).P
    assert gravity(0.0, P) == pytest.approx(3.71)
    assert gravity(8000.0, P) == pytest.approx(3.71 * (3389.5 / 3397.5) ** 2)  # 3.69
    assert gravity(8000.0, P) == pytest.approx(3.7, abs=0.01)  # Table 4


def test_gust_blows_from_right_wing_side_to_left(cfg):
    w = wind_vector(30.0)
    # at t = 0 A's right wing (body +Y) points east (+Y0): wind towards -Y0
    assert np.allclose(w, [0.0, -30.0, 0.0])


def test_T_aero_eq1(cfg):
    # model-notes: q = 0.5 x 0.00764 x 65^2 = 16.1 Pa; T_aero = q S_out b_out C_L / 2 = 2.65 N m
    q = 0.5 * atmosphere(8000.0, build_model(cfg).P)[2] * 65.0**2
    assert q == pytest.approx(16.1, abs=0.05)
    assert T_aero(cfg) == pytest.approx(q * 0.51 * 0.8 * 0.8 * 1.0 / 2)
    assert T_aero(cfg) == pytest.approx(2.65, abs=0.02)
    assert build_model(cfg).T_deploy == pytest.approx(0.7 * T_aero(cfg))


@pytest.mark.parametrize(
    ("model", "fallen", "fraction"),
    [
        # 1-cos (CS-25.341 shape): U/2 (1 - cos(pi s / H)), H = 45 m; zero outside 0..2H
        ("one_minus_cos", 0.0, 0.0),
        ("one_minus_cos", 22.5, 0.5),  # s = H/2: (1 - cos(pi/2)) / 2
        ("one_minus_cos", 45.0, 1.0),  # s = H: the peak
        ("one_minus_cos", 67.5, 0.5),
        ("one_minus_cos", 90.0, 0.0),  # s = 2H: the gust has passed
        ("one_minus_cos", 150.0, 0.0),
        ("ramp_hold", 22.5, 0.5),
        ("ramp_hold", 90.0, 1.0),  # held at U after H
        ("steady", 0.0, 1.0),
        ("steady", 150.0, 1.0),
    ],
)
def test_gust_profiles(cfg, model, fallen, fraction):
    """The wind the kernel applies after falling s m (aux A_WIND, inertial frame): towards -Y0,
    U = 30 m/s times the profile's fraction."""
    import math as m

    from sim_core import layout as L
    from sim_core.dynamics import WORK_SIZE, rhs

    c = cfg.replace(**{"gust.model": model, "gust.gradient_m": 45.0})
    model_ = build_model(c)
    y = np.zeros(L.N_STATE)
    y[L.Y_POS] = -(8000.0 - fallen)
    y[L.Y_QUAT] = 1.0
    y[L.Y_VEL] = 65.0
    aux = np.empty(L.N_AUX)
    rhs(
        y,
        np.zeros(2, dtype=np.int64),
        model_.P,
        model_.plates,
        model_.table,
        np.empty(L.N_STATE),
        aux,
        np.empty(WORK_SIZE),
    )
    assert aux[L.A_WIND : L.A_WIND + 3] == pytest.approx([0.0, -30.0 * fraction, 0.0], abs=1e-12)
    assert aux[L.A_BETA] == pytest.approx(m.degrees(m.atan2(30.0 * fraction, 65.0)), abs=1e-9)


def test_gust_along_the_body_axis_turns_with_the_aircraft(cfg):
    """axis body: the gust stays along A's -Y. Rolled 90 deg about X, A's Y axis points along
    N's Z0 (south), so the side wind blows towards -Z0: (0, 0, -30) m/s in N, still 24.78 deg of
    sideslip from the right."""
    import math as m

    from sim_core import layout as L
    from sim_core.dynamics import WORK_SIZE, rhs

    model_ = build_model(cfg.replace(**{"gust.axis": "body", "gust.model": "steady"}))
    y = np.zeros(L.N_STATE)
    y[L.Y_POS] = -8000.0
    y[L.Y_QUAT : L.Y_QUAT + 4] = [m.cos(m.pi / 4), m.sin(m.pi / 4), 0.0, 0.0]  # roll 90 deg
    y[L.Y_VEL] = 65.0
    aux = np.empty(L.N_AUX)
    rhs(
        y,
        np.zeros(2, dtype=np.int64),
        model_.P,
        model_.plates,
        model_.table,
        np.empty(L.N_STATE),
        aux,
        np.empty(WORK_SIZE),
    )
    assert aux[L.A_WIND : L.A_WIND + 3] == pytest.approx([0.0, 0.0, -30.0], abs=1e-9)
    assert aux[L.A_BETA] == pytest.approx(m.degrees(m.asin(30 / m.hypot(65, 30))), abs=1e-9)
