"""Design-point margins over a range of stop stiffness and damping (the model's largest unknown).

    python tools/stop_sensitivity.py [--F 0.7] [--t-sr 1.0]

Prints a Markdown table: status, the three margins and the peak hinge moment for each
(stiffness, damping ratio) pair, everything else at the shipped defaults.
"""

from __future__ import annotations

import argparse

from sim_core import load_config, simulate

STIFFNESS = (10.0, 22.0, 50.0, 100.0, 200.0, 500.0, 1000.0)  # N m / rad
DAMPING = (0.05, 0.2, 0.5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--F", type=float, default=0.7)
    ap.add_argument("--t-sr", dest="T_SR", type=float, default=1.0)
    args = ap.parse_args()
    cfg = load_config()
    print("| k (N m/rad) | zeta | status | load factor | hinge moment (N m) | bending (N m) "
          "| peak hinge moment (N m) | peak n |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for k in STIFFNESS:
        for z in DAMPING:
            c = cfg.replace(**{"hinges.stop.stiffness_Nm_per_rad": k,
                               "hinges.stop.damping_ratio": z})  # fmt: skip
            ev = simulate(c, args.F, args.T_SR).evaluation
            m = ev.margins
            print(f"| {k:g} | {z:g} | {ev.status} | {m['load_factor']:+.2f} | "
                  f"{m['hinge_moment']:+.2f} | {m['wing_bending']:+.2f} | "
                  f"{ev.extrema['hinge_moment']['max']:.1f} | {ev.extrema['load_factor']['max']:.2f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
