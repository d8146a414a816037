"""The walkthrough pictures (docs/commands.md, "Walkthrough"), made headlessly with matplotlib
from a simulation: snapshots of the plates in body A's frame at the key instants, and the
evaluated time series with the Table 2 limits.

    python tools/readme_figures.py [--out docs/figures]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from marsdeploy_tools.viewer import BODY, from_simulation, plates, poses
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from sim_core import load_config
    from sim_core.interface.messages import quat_to_matrix

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="docs/figures")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dep = from_simulation(load_config())
    shapes, _ = plates(dep.config)
    P = poses(dep, "body")
    t = dep.t
    colours = {"A": "0.6", "B": "tab:orange", "C": "tab:blue"}
    instants = [0.0, 0.15, 0.26, 1.2, 1.4, 3.0]
    fig = plt.figure(figsize=(15, 3.4), constrained_layout=True)
    for n, ti in enumerate(instants):
        k = int(np.argmin(np.abs(t - ti)))
        ax = fig.add_subplot(1, len(instants), n + 1, projection="3d")
        for b in BODY:
            trans, quat = P[b][0][k], P[b][1][k]
            R = quat_to_matrix(np.array([quat]))[0]
            for s in shapes[b]:
                qx, qy, qz, qw = s["quat"]
                Rp = quat_to_matrix(np.array([[qw, qx, qy, qz]]))[0]
                hx, hy, _ = s["half_size"]
                corners = np.array([[hx, hy, 0], [hx, -hy, 0], [-hx, -hy, 0], [-hx, hy, 0]])
                pts = (R @ (np.array(s["center"])[:, None] + Rp @ corners.T)).T + trans
                # show in a view with z up: plot (x fwd, y right, -z)
                ax.add_collection3d(
                    Poly3DCollection(
                        [pts * [1, 1, -1]],
                        facecolor=colours[b],
                        edgecolor="k",
                        alpha=0.8,
                        linewidth=0.4,
                    )
                )
        ax.set_xlim(-1.2, 0.6)
        ax.set_ylim(-1.3, 1.3)
        ax.set_zlim(-1.0, 0.4)
        ax.set_box_aspect((1.8, 2.6, 1.4))
        ax.view_init(elev=12, azim=-160)
        ax.set_title(f"t = {t[k]:.2f} s", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    fig.suptitle(
        "F = 0.7, T_SR = 1.0 s in body A's frame (orange: right wing B, blue: left wing C)"
    )
    fig.savefig(out / "walkthrough_3d.png", dpi=100)
    plt.close(fig)
    c, lim = dep.cols, dep.config.limits
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    rows = [
        ("load factor", [("n", c["load_factor"])], [lim.load_factor_min, lim.load_factor_max]),
        (
            "hinge moment [N m]",
            [("M_hinge_B", c["M_hinge_B"]), ("-M_hinge_C", -c["M_hinge_C"])],
            [lim.hinge_moment_max_Nm],
        ),
        ("bending [N m]", [("M_b/2", c["M_bending"])], [lim.bending_min_Nm, lim.bending_max_Nm]),
        ("deployment angle [deg]", [("theta_B", c["theta_B"]), ("theta_C", c["theta_C"])], [180]),
    ]
    for ax, (name, lines, limits) in zip(axes, rows, strict=True):
        for label, v in lines:
            ax.plot(t, v, label=label)
        for v in limits:
            ax.axhline(v, color="tab:red", lw=0.8, ls="--")
        for e in dep.events:
            ax.axvline(e["t"], color="0.7", lw=0.6)
        ax.set_ylabel(name)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("sim time [s] (grey: releases and locks; red dashed: Table 2 limits)")
    fig.savefig(out / "walkthrough_series.png", dpi=100)
    plt.close(fig)
    print(f"wrote {out / 'walkthrough_3d.png'} and {out / 'walkthrough_series.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
