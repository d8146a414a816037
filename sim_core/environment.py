"""Mars environment: atmosphere and gravity as functions of height, and the uniform gust.

Atmosphere: NASA Glenn "Mars Atmosphere Model - Metric Units" (Mars Global Surveyor fit), constants
in ``atmosphere`` of the config (packed at ``P[P_ATM:P_ATM+8]``). Gravity: inverse-square law
``g(h) = g0 (R / (R + h))^2``. Heights in metres, temperature in K, pressure in Pa, density kg/m^3.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .layout import P_ATM, P_G0, P_R_MARS


@njit(cache=True)
def atmosphere(h, P):
    """(T [K], p [Pa], rho [kg/m^3]) at height h [m] from the parameter vector P."""
    a = P_ATM
    if h < P[a + 4]:
        T_c = P[a + 0] + P[a + 1] * h
    else:
        T_c = P[a + 2] + P[a + 3] * h
    p_kpa = P[a + 5] * math.exp(-P[a + 6] * h)
    T_k = T_c + 273.1  # the fit's own Kelvin offset
    rho = p_kpa / (P[a + 7] * T_k)
    return T_k, p_kpa * 1000.0, rho


@njit(cache=True)
def gravity(h, P):
    """Gravitational acceleration [m/s^2] at height h [m] (law of gravity)."""
    r = P[P_R_MARS]
    return P[P_G0] * (r / (r + h)) ** 2


def wind_vector(speed_mps: float) -> np.ndarray:
    """The gust in the inertial frame N (X0 down, Y0 east, Z0 south), m/s.

    Horizontal, from the right-wing side to the left-wing side of the aircraft at t = 0: the
    initial attitude has the right wing pointing east (+Y0), so the wind blows towards -Y0.
    """
    return np.array([0.0, -float(speed_mps), 0.0])
