"""The aircraft's shape for display: each flat plate as a box in its own body's frame, and the hinge
lines in A's frame. The one definition of the drawn geometry (the Rerun viewer, the
``/aircraft/geometry`` markers and the figures use it).

Frames: body frames as in :mod:`sim_core.model` (origin at the body's CG, X forward, Y right,
Z down; metres). A plate's box axes are its own chordwise (towards the leading edge), spanwise
and normal axes (``layout.PL_X``, ``PL_Y``, ``PL_Z``); its orientation is the quaternion
(w, x, y, z) that turns the box axes into its body's axes.
"""

from __future__ import annotations

import math

import numpy as np

from . import layout as L
from .interface.messages import HingeLine, PlateBox, quat_to_matrix
from .interface.names import BODY_NAMES
from .model import Model


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a proper rotation matrix (Shepperd's method: the largest of the four
    candidates is taken, so the result is accurate for every rotation)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s)
    w, x, y, z = (float(c) for c in q)
    return (w, x, y, z)


def plate_boxes(model: Model) -> list[PlateBox]:
    """Every plate of the model as a box in its body's frame: centre = the plate's reference
    point (mid chord, mid span; m, relative to the body's CG), size = (chord, span, thickness) in
    m along the plate's own axes (span = area / chord; thickness = ``geometry.plate_thickness_m``,
    the same thickness the contact check uses), orientation = plate axes to body axes."""
    thickness = model.config.geometry.plate_thickness_m
    out = []
    for name, row in zip(model.plate_names, model.plates, strict=True):
        chord = float(row[L.PL_CHORD])
        R = np.column_stack(
            [row[L.PL_X : L.PL_X + 3], row[L.PL_Y : L.PL_Y + 3], row[L.PL_Z : L.PL_Z + 3]]
        )
        cx, cy, cz = (float(v) for v in row[L.PL_REF : L.PL_REF + 3])
        out.append(
            PlateBox(
                name=name,
                body=BODY_NAMES[int(row[L.PL_BODY])],
                center=(cx, cy, cz),
                size=(chord, float(row[L.PL_AREA]) / chord, thickness),
                orientation=quat_from_matrix(R),
            )
        )
    return out


def hinge_lines(model: Model) -> list[HingeLine]:
    """The two hinge axes (right, left) in A's frame: a point on the axis (m, relative to A's CG)
    and the unit direction."""
    lines = []
    for j in range(2):
        p, u = model.hinge(j)
        px, py, pz = (float(v) for v in p)
        ux, uy, uz = (float(v) for v in u)
        lines.append(HingeLine(point=(px, py, pz), axis=(ux, uy, uz)))
    return lines


def box_corners(box: PlateBox) -> np.ndarray:
    """The eight corners (8, 3) of a plate's box in its body's frame, m."""
    hx, hy, hz = (s / 2 for s in box.size)
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)
    R = quat_to_matrix(np.array([box.orientation]))[0]
    c = signs * [hx, hy, hz]
    # c @ R.T written out: elementwise products summed in a fixed order (BLAS rounds by CPU)
    rotated = np.column_stack(
        [c[:, 0] * R[k, 0] + c[:, 1] * R[k, 1] + c[:, 2] * R[k, 2] for k in range(3)]
    )
    return np.asarray(box.center) + rotated
