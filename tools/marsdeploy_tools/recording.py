"""A deployment recording for the tools: the reader (:mod:`sim_core.interface.mcap_reader`, which
salvages a damaged file and says what was lost, re-exported here), the exit code of a command
that ran on a damaged or unfinished recording (:data:`EXIT_DAMAGED`, never 0), and the
recording's time series as columns."""

from __future__ import annotations

import math

import numpy as np

from sim_core.interface import contract as C
from sim_core.interface.mcap_reader import (  # noqa: F401  (the reader's API, re-exported)
    MAGIC,
    Message,
    Recording,
    TopicInfo,
    read_recording,
    stamp_seconds,
    summary_counts,
)
from sim_core.interface.mcap_writer import RecordingError  # noqa: F401
from sim_core.interface.messages import quat_to_matrix

EXIT_DAMAGED = 4  # a damaged or unfinished recording: the command ran on what it holds


def timeseries_columns(rec: Recording) -> dict[str, list]:
    """The recording as the columns of ``simulate --out``'s timeseries.csv (joined on stamps)."""
    from sim_core.simulation import euler_angles

    by_t: dict[float, dict] = {}
    for b, topic in C.ODOM.items():
        for m in rec.of(topic):
            row = by_t.setdefault(round(stamp_seconds(m.msg.header), 9), {})
            p, o = m.msg.pose.pose.position, m.msg.pose.pose.orientation
            lin, ang = m.msg.twist.twist.linear, m.msg.twist.twist.angular
            R = quat_to_matrix(np.array([[o.w, o.x, o.y, o.z]]))[0]
            v = R @ np.array([lin.x, lin.y, lin.z])  # body frame -> inertial, as simulate
            row.update(
                {
                    f"{b}_px": p.x,
                    f"{b}_py": p.y,
                    f"{b}_pz": p.z,
                    f"{b}_vx": v[0],
                    f"{b}_vy": v[1],
                    f"{b}_vz": v[2],
                    f"{b}_qw": o.w,
                    f"{b}_qx": o.x,
                    f"{b}_qy": o.y,
                    f"{b}_qz": o.z,
                    f"{b}_wx": ang.x,
                    f"{b}_wy": ang.y,
                    f"{b}_wz": ang.z,
                }
            )
    for m in rec.of(C.HINGES):
        row = by_t.setdefault(round(stamp_seconds(m.msg.header), 9), {})
        pos, vel, eff = list(m.msg.position), list(m.msg.velocity), list(m.msg.effort)
        row.update(
            {
                "theta_B": math.degrees(pos[0]),
                "theta_C": math.degrees(pos[1]),
                "thetadot_B": math.degrees(vel[0]),
                "thetadot_C": math.degrees(vel[1]),
            }
        )
        row.setdefault("M_hinge_B", eff[0])
        row.setdefault("M_hinge_C", eff[1])
    for m in rec.of(C.LOADS):
        row = by_t.setdefault(round(stamp_seconds(m.msg.header), 9), {})
        row.update(dict(zip(m.msg.name, m.msg.position, strict=False)))
    times = sorted(t for t, r in by_t.items() if "A_qw" in r and "load_factor" in r)
    cols: dict[str, list] = {"t": times}
    keys = [k for k in by_t[times[0]] if k not in ("t",)] if times else []
    for k in keys:
        cols[k] = [by_t[t].get(k, math.nan) for t in times]
    if times:
        q = np.array([[by_t[t][f"A_q{c}"] for c in "wxyz"] for t in times])
        eul = euler_angles(q)
        cols["phi"], cols["theta"], cols["psi"] = (
            eul[:, 0].tolist(),
            eul[:, 1].tolist(),
            eul[:, 2].tolist(),
        )
    return cols
