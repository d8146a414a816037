"""Mars environment: atmosphere and gravity as functions of height, and the gust.

Gust (``gust`` of the config): a horizontal wind of amplitude U towards -Y0 (from the right-wing
side at t = 0), shaped by ``gust.model`` as a function of the distance fallen s = h0 - h: steady
(U from t = 0, the aircraft at rest sideways), a discrete 1-cos gust ``U/2 (1 - cos(pi s / H))``
for 0 <= s <= 2H met by an aircraft that drifted with the air (the certification gust shape of
CS-25.341, with the fall as the penetration), or a 1-cos ramp over H held at U after. Its axis is
inertial, or A's current -Y (always side-on).

Atmosphere: NASA Glenn "Mars Atmosphere Model - Metric Units" (Mars Global Surveyor fit), constants
in ``atmosphere`` of the config (packed at ``P[P_ATM:P_ATM+8]``). Gravity: inverse-square law
``g(h) = g0 (R / (R + h))^2``. Heights in metres, temperature in K, pressure in Pa, density kg/m^3.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import fpmath, vec
from .layout import (
    AXIS_BODY,
    GUST_ONE_MINUS_COS,
    GUST_STEADY,
    P_ATM,
    P_G0,
    P_GUST_AXIS,
    P_GUST_H,
    P_GUST_MODEL,
    P_H0,
    P_R_MARS,
    P_WIND,
)


@njit(cache=True)
def atmosphere(h, P):
    """(T [K], p [Pa], rho [kg/m^3]) at height h [m] from the parameter vector P."""
    a = P_ATM
    if h < P[a + 4]:
        T_c = P[a + 0] + P[a + 1] * h
    else:
        T_c = P[a + 2] + P[a + 3] * h
    p_kpa = P[a + 5] * fpmath.exp(-P[a + 6] * h)
    T_k = T_c + 273.1  # the fit's own Kelvin offset
    rho = p_kpa / (P[a + 7] * T_k)
    return T_k, p_kpa * 1000.0, rho


@njit(cache=True)
def gravity(h, P):
    """Gravitational acceleration [m/s^2] at height h [m] (law of gravity)."""
    r = P[P_R_MARS]
    s = r / (r + h)
    return P[P_G0] * s * s


def wind_vector(speed_mps: float) -> np.ndarray:
    """The gust in the inertial frame N (X0 down, Y0 east, Z0 south), m/s.

    Horizontal, from the right-wing side to the left-wing side of the aircraft at t = 0: the
    initial attitude has the right wing pointing east (+Y0), so the wind blows towards -Y0.
    """
    return np.array([0.0, -float(speed_mps), 0.0])


@njit(cache=True)
def gust_shape(fallen, P):
    """Fraction of the gust amplitude met after falling ``fallen`` m (gust.model)."""
    model = int(P[P_GUST_MODEL])
    if model == GUST_STEADY:
        return 1.0
    if fallen <= 0.0:
        return 0.0
    H = P[P_GUST_H]
    if model == GUST_ONE_MINUS_COS:
        if fallen >= 2.0 * H:
            return 0.0
    elif fallen >= H:
        return 1.0
    return 0.5 * (1.0 - fpmath.cos(math.pi * fallen / H))


@njit(cache=True)
def wind_at(h, Rna, P):
    """The wind at height h [m]: (in A's frame, in N), m/s; Rna is A's body-to-inertial matrix."""
    f = gust_shape(P[P_H0] - h, P)
    w = (f * P[P_WIND], f * P[P_WIND + 1], f * P[P_WIND + 2])
    if int(P[P_GUST_AXIS]) == AXIS_BODY:
        return w, vec.mv(Rna, w)  # the amplitude along A's own axes
    return vec.mtv(Rna, w), w
