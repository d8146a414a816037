"""From the simulation's state and loads to one published instant (:class:`interface.messages.Sample`).

Shared by the simulator node (which fills ROS messages from it) and the offline MCAP writer
(:mod:`sim_core.recording`), so a recording made offline and one made through the graph carry the
same numbers.
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from .dynamics import body_states
from .evaluation import (
    AUX_SERIES,
    LOAD_FACTOR_SERIES,
    PEAK_HOLD,
    LoadsBlock,
    hinge_moment,
    interval_extremes,
)
from .interface.messages import Sample, rotate_to_body


def sample(
    P: np.ndarray,
    y: np.ndarray,
    aux: np.ndarray,
    bs: np.ndarray | None = None,
    load_factor: str = "aero_normal",
    between: LoadsBlock | None = None,
) -> Sample:
    """The message contents of one state; ``load_factor`` is the evaluated definition;
    ``between``: the integrator's steps the peak hold covers (``DeploymentRun.loads_between``,
    :func:`sim_core.evaluation.hold_rows`), whose refined extremes the ``<name>_min/_max``
    channels carry; without it they are this state's own values."""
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
        a[AUX_SERIES[LOAD_FACTOR_SERIES[load_factor]]],
        a[L.A_M_HINGE_B],
        a[L.A_M_HINGE_C],
        float(hinge_moment(a[L.A_M_HINGE_B], a[L.A_M_HINGE_C])),
        a[L.A_M_BENDING],
        a[L.A_F_ZAW],
        a[L.A_LOAD_FACTOR_AERO],
        a[L.A_LOAD_FACTOR_LIFT],
        a[L.A_LOAD_FACTOR_ACCEL],
        a[L.A_HEIGHT],
        a[L.A_AIRSPEED],
        a[L.A_ALPHA],
        a[L.A_BETA],
    ]
    if between is None:
        between = LoadsBlock(np.zeros(1), aux[None, :])
    ext = interval_extremes(between.t, between.aux, load_factor)
    loads += [ext[f"{k}_{m}"] for k in PEAK_HOLD for m in ("min", "max")]
    return Sample(
        pos,
        ori,
        lin,
        ang,
        [yl[L.Y_THETA_B], yl[L.Y_THETA_C]],
        [yl[L.Y_THETADOT_B], yl[L.Y_THETADOT_C]],
        [a[L.A_M_HINGE_B], a[L.A_M_HINGE_C]],
        loads,
    )
