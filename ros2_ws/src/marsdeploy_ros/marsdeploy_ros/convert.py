"""From sim_core's state and loads to the graph's message contents, as plain Python values.

Shared by the simulator node (which fills ROS messages) and the offline MCAP writer (which fills
dicts), so a recording made offline and one made through the graph carry the same numbers.
No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_core import layout as L
from sim_core.dynamics import body_states
from sim_core.evaluation import (
    AUX_SERIES,
    LOAD_FACTOR_SERIES,
    PEAK_HOLD,
    hinge_moment,
    interval_extremes,
)


def rotate_to_body(q, v) -> tuple[float, float, float]:
    """R(q)^T v for a body-to-inertial unit quaternion q = (w, x, y, z) (plain floats)."""
    w, x, y, z = q
    a, b, c = v
    return (
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c,
        2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c,
        2 * (x * z + w * y) * a + 2 * (y * z - w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    )


@dataclass
class Sample:
    """One published instant: per body (A, B, C) position (m, inertial), quaternion (w, x, y, z,
    body to inertial), linear and angular velocity in the body frame; hinge angles (rad), rates
    (rad/s) and moments (N m); the named loads of contract.LOAD_NAMES."""

    position: list[tuple[float, float, float]]
    orientation: list[tuple[float, float, float, float]]
    linear: list[tuple[float, float, float]]
    angular: list[tuple[float, float, float]]
    hinge_position: list[float]
    hinge_velocity: list[float]
    hinge_effort: list[float]
    loads: list[float]


def sample(P: np.ndarray, y: np.ndarray, aux: np.ndarray, bs: np.ndarray | None = None,
           load_factor: str = "aero_normal", between: np.ndarray | None = None) -> Sample:  # fmt: skip
    """The message contents of one state; ``load_factor`` is the evaluated definition;
    ``between``: the loads of the integrator's steps since the previous sample (peak hold)."""
    bs = np.empty((3, 13)) if bs is None else bs
    body_states(y, P, bs)
    pos, ori, lin, ang = [], [], [], []
    for i in range(3):
        s = bs[i].tolist()
        pos.append((s[0], s[1], s[2]))
        ori.append((s[6], s[7], s[8], s[9]))
        lin.append(rotate_to_body(s[6:10], s[3:6]))
        ang.append((s[10], s[11], s[12]))
    yl, a = y.tolist(), aux.tolist()
    loads = [
        a[AUX_SERIES[LOAD_FACTOR_SERIES[load_factor]]], a[L.A_M_HINGE_B], a[L.A_M_HINGE_C],
        float(hinge_moment(a[L.A_M_HINGE_B], a[L.A_M_HINGE_C])), a[L.A_M_BENDING], a[L.A_F_ZAW],
        a[L.A_LOAD_FACTOR_AERO], a[L.A_LOAD_FACTOR_LIFT], a[L.A_LOAD_FACTOR_ACCEL], a[L.A_HEIGHT],
        a[L.A_AIRSPEED], a[L.A_ALPHA], a[L.A_BETA],
    ]  # fmt: skip
    rows = aux[None, :] if between is None or len(between) == 0 else np.vstack([between, aux])
    ext = interval_extremes(rows, load_factor)
    loads += [ext[f"{k}_{m}"] for k in PEAK_HOLD for m in ("min", "max")]
    return Sample(pos, ori, lin, ang, [yl[L.Y_THETA_B], yl[L.Y_THETA_C]],
                  [yl[L.Y_THETADOT_B], yl[L.Y_THETADOT_C]], [a[L.A_M_HINGE_B], a[L.A_M_HINGE_C]],
                  loads)  # fmt: skip
