"""The 360-degree flat-plate coefficient model behind the shipped table ``data/flat_plate_360.csv``.

The paper uses the flat-plate measurements of Okamoto et al. (1996), which are not published in a
usable form. This module builds a public substitute and writes it as a plain table
(``alpha_deg, CL, CD, CM``) that a user can replace with measured data; the simulator reads only
the table, never this module.

Model, for 0 <= alpha <= 90 deg (normal-force coefficient CN, positive towards the suction side):

* attached flow: ``CN_att = a0 sin(alpha)`` with the centre of pressure at the quarter chord;
* separated flow: Hoerner's flat-plate normal force (Fluid-Dynamic Lift, ch. XXI)
  ``cn = 1 / (0.222 + 0.283 / sin(alpha))``, rescaled so that ``CN(90 deg) = CD90`` (finite aspect
  ratio), with the Kirchhoff-Rayleigh centre of pressure
  ``x_cp / c = 1/2 - (3/4) cos(alpha) / (4 + pi sin(alpha))``;
* a logistic blend ``w = 1 / (1 + exp((alpha - alpha_stall) / width))`` between the two.

``CL = CN cos(alpha)``, ``CD = CD0 + CN sin(alpha)``; ``CM`` is the pitching moment about the
mid-chord point (nose-up positive), ``CM = CN (1/2 - x_cp / c)``. For 90..180 deg the flow comes from
the trailing edge: ``CN(alpha) = CN(180 - alpha)`` with the centre of pressure mirrored, and negative
angles follow from the plate's symmetry (CL, CM odd; CD even).

The two free numbers are fixed by the paper itself, not fitted to any result of this model:
``a0`` so that the deployed aircraft trims at 8.8 deg and 65 m/s at 8 km (Sec. 3; see
``sim_core.trim``), and ``alpha_stall`` so that the maximum lift coefficient is the paper's
``C_L,W,max = 1`` (Eq. 1).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FlatPlateParams:
    """Parameters of the substitute flat-plate model (angles in degrees)."""

    a0_per_rad: float = (
        5.3  # attached-flow normal-force slope; set by the paper's trim (8.8 deg, 65 m/s)
    )
    alpha_stall_deg: float = 15.5  # blend centre; puts CL_max at the paper's C_L,W,max = 1
    blend_width_deg: float = 2.0  # width of the attached/separated blend (gentle low-Re stall)
    CD90: float = 1.20  # Viterna-Corrigan 1.11 + 0.018 AR for the deployed wing (AR 4.7)
    CD0: float = (
        0.02  # skin friction, laminar both sides at Re ~ 2e4 (Pelletier & Mueller: 0.015-0.02)
    )
    post_stall: str = "blend"  # "blend": the normal force dips past stall into Hoerner's
    # separated-plate curve; "plateau": it holds its peak until the separated curve rises above it
    # (no post-stall loss, as low-aspect-ratio plates show: Pelletier & Mueller's AR 1 plate keeps
    # CN near 0.72-0.80 from 15 to 25 deg)


SHARP = FlatPlateParams()  # data/flat_plate_360.csv
GENTLE = FlatPlateParams(post_stall="plateau")  # data/flat_plate_360_gentle.csv
TABLES = {"flat_plate_360.csv": SHARP, "flat_plate_360_gentle.csv": GENTLE}


def _first_quadrant(alpha: np.ndarray, p: FlatPlateParams) -> tuple[np.ndarray, np.ndarray]:
    """CN and x_cp/c (from the leading edge) for 0 <= alpha <= pi/2 (radians)."""
    s = np.sin(alpha)
    cn_att = p.a0_per_rad * s
    with np.errstate(divide="ignore"):
        hoerner = np.where(s > 0, 1.0 / (0.222 + 0.283 / np.where(s > 0, s, 1.0)), 0.0)
    cn_sep = p.CD90 * (0.222 + 0.283) * hoerner
    xcp_att = 0.25
    xcp_sep = 0.5 - 0.75 * np.cos(alpha) / (4.0 + np.pi * s)
    w = 1.0 / (1.0 + np.exp((np.degrees(alpha) - p.alpha_stall_deg) / p.blend_width_deg))
    cn = w * cn_att + (1.0 - w) * cn_sep
    xcp = w * xcp_att + (1.0 - w) * xcp_sep
    if p.post_stall == "plateau":
        a_peak, cn_peak = _peak(p)
        cn = np.where(alpha >= a_peak, np.maximum(cn, cn_peak), cn)
    return cn, xcp


def _peak(p: FlatPlateParams) -> tuple[float, float]:
    """(alpha [rad], CN) of the blended normal force's first maximum (the stall)."""
    a = np.radians(np.arange(0.0, 45.0, 0.01))
    cn, _ = _first_quadrant(
        a, FlatPlateParams(p.a0_per_rad, p.alpha_stall_deg, p.blend_width_deg, p.CD90, p.CD0)
    )
    i = int(np.argmax(cn))
    return float(a[i]), float(cn[i])


def coefficients(alpha_deg: np.ndarray, p: FlatPlateParams = FlatPlateParams()) -> np.ndarray:
    """(CL, CD, CM) at angles of attack in degrees, any range; returns shape (n, 3)."""
    a = np.radians(np.asarray(alpha_deg, dtype=float))
    a = np.arctan2(np.sin(a), np.cos(a))  # wrap to (-pi, pi]
    sign = np.where(a < 0, -1.0, 1.0)
    aa = np.abs(a)
    rear = aa > np.pi / 2  # flow from the trailing edge
    a1 = np.where(rear, np.pi - aa, aa)
    cn, xcp = _first_quadrant(a1, p)
    xcp = np.where(rear, 1.0 - xcp, xcp)
    cn = sign * cn
    CL = cn * np.cos(a)
    CD = p.CD0 + np.abs(cn * np.sin(a))
    CM = cn * (0.5 - xcp)
    return np.column_stack([CL, CD, CM])


def table_text(p: FlatPlateParams = FlatPlateParams(), step_deg: float = 1.0) -> str:
    """The CSV text of the shipped table, -180..180 deg at ``step_deg``."""
    alpha = np.arange(-180.0, 180.0 + step_deg / 2, step_deg)
    c = coefficients(alpha, p)
    lines = [
        "# 360-deg flat-plate coefficients; a public substitute for Okamoto et al. (1996).",
        "# Generated by `python -m sim_core.flat_plate` with " + repr(p) + ".",
        "# CM is about the plate's mid-chord reference point, nose-up positive.",
        "# Replace with measured data: same columns, alpha strictly increasing, -180..180 deg,",
        "# uniformly spaced.",
        "alpha_deg,CL,CD,CM",
    ]
    lines += [
        f"{a:.1f},{cl:.6f},{cd:.6f},{cm:.6f}" for a, (cl, cd, cm) in zip(alpha, c, strict=True)
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write a substitute flat-plate table as CSV.")
    parser.add_argument("--out", help="file to write (default: stdout)")
    parser.add_argument(
        "--table", choices=sorted(TABLES), default="flat_plate_360.csv", help="which shipped table"
    )
    args = parser.parse_args(argv)
    text = table_text(TABLES[args.table])
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
