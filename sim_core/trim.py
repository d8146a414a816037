"""Deployed-glide trim and the horizontal-tail sizing that reproduces the paper's trim.

The deployed aircraft is the three-body model with both wings held at 180 deg (a rigid body), in
still air at the config's initial height. A steady wings-level glide has zero body-axis
accelerations U', W', Q' with zero angular rate; the unknowns are airspeed, angle of attack and
flight-path angle. The paper (Sec. 3): trim angle of attack 8.8 deg at 65 m/s true airspeed, with
the horizontal tail at 5 deg incidence (leading edge down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import fpmath
from . import layout as L
from .brent import brentq
from .config import Config
from .dynamics import WORK_SIZE, rhs
from .model import Model, build_model

PAPER_TRIM_ALPHA_DEG = 8.8
PAPER_TRIM_AIRSPEED = 65.0


class TrimError(RuntimeError):
    """The configuration has no steady deployed glide the solver can find (the command exits 1
    with this message: the input is valid, the result does not exist)."""


@dataclass(frozen=True)
class Trim:
    alpha_deg: float  # angle of attack, deg
    airspeed: float  # true airspeed, m/s
    gamma_deg: float  # flight-path angle, deg (negative descending)
    height_m: float

    def to_dict(self) -> dict:
        return {
            "alpha_deg": self.alpha_deg,
            "airspeed": self.airspeed,
            "gamma_deg": self.gamma_deg,
            "height_m": self.height_m,
        }


def glide_state(model: Model, airspeed: float, alpha: float, gamma: float) -> np.ndarray:
    """State of the deployed aircraft in a wings-level glide heading north (angles in rad)."""
    y = np.zeros(L.N_STATE)
    y[L.Y_POS] = -model.config.initial.height_m
    pitch = math.pi / 2 + gamma + alpha  # the paper's Euler reference: 0 = nose down
    y[L.Y_QUAT : L.Y_QUAT + 4] = [fpmath.cos(pitch / 2), 0.0, fpmath.sin(pitch / 2), 0.0]
    y[L.Y_THETA_B] = y[L.Y_THETA_C] = math.pi
    y[L.Y_VEL : L.Y_VEL + 3] = [airspeed * fpmath.cos(alpha), 0.0, airspeed * fpmath.sin(alpha)]
    return y


def _residual(model: Model, x: np.ndarray) -> np.ndarray:
    V, alpha, gamma = x
    y = glide_state(model, V, alpha, gamma)
    f = np.empty(L.N_STATE)
    aux = np.empty(L.N_AUX)
    mode = np.array([L.MODE_HELD, L.MODE_HELD], dtype=np.int64)
    rhs(y, mode, model.P, model.plates, model.table, f, aux, np.empty(WORK_SIZE))
    return np.array([f[L.Y_VEL], f[L.Y_VEL + 2], f[L.Y_OMEGA + 1]])


def trim(config: Config) -> Trim:
    """Solve the deployed glide at the config's initial height with no wind; TrimError when the
    solver finds none (e.g. with ``aero.enabled`` false nothing holds the aircraft up)."""
    model = build_model(config.replace(**{"gust.speed_mps": 0.0}))
    guess = np.array([PAPER_TRIM_AIRSPEED, math.radians(PAPER_TRIM_ALPHA_DEG), math.radians(-8)])
    from scipy.optimize import root  # here: an import of 0.3 s that only the trim needs

    sol = root(lambda x: _residual(model, x), guess, method="hybr", options={"xtol": 1e-12})
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise TrimError(
            f"trim: no steady deployed glide found at {config.initial.height_m:g} m (solved from "
            f"alpha {PAPER_TRIM_ALPHA_DEG:g} deg, {PAPER_TRIM_AIRSPEED:g} m/s; the solver: "
            f"{' '.join(str(sol.message).split())}); the configuration may have none (aero.enabled "
            f"{str(config.aero.enabled).lower()}, tail.horizontal.area_m2 "
            f"{config.tail.horizontal.area_m2:g})"
        )
    V, a, g = sol.x
    return Trim(math.degrees(a), float(V), math.degrees(g), config.initial.height_m)


def size_horizontal_tail(
    config: Config, alpha_deg: float = PAPER_TRIM_ALPHA_DEG, bracket=(0.02, 0.6)
) -> float:
    """Horizontal-tail area (m^2) that trims the deployed glide at ``alpha_deg``."""

    def miss(area: float) -> float:
        return trim(config.replace(**{"tail.horizontal.area_m2": area})).alpha_deg - alpha_deg

    return brentq(miss, *bracket, xtol=1e-6)
