"""Flat-plate aerodynamics over 360 degrees, per plate, from the local air velocity.

Each plate (centre wing, two outer wings, horizontal and vertical tail) gets its force from the
velocity of its reference point relative to the air, so roll, pitch and yaw damping come out of the
multibody motion (paper Sec. 3). Sideslip follows the cross-flow (independence) principle: lift,
pressure drag and pitching moment come from the velocity component in the plate's chord-normal
plane; the spanwise component adds laminar friction only.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from numba import njit

from . import fpmath, vec
from .config import ConfigError, read_input_text
from .layout import SIDESLIP_ISOTROPIC

# Tables read so far, by the file read (its device and inode: the file itself, whatever link or
# relative path led there), its modification time (ns) and its size (bytes). A file is parsed
# again when it changes; a model's table is a copy (the kernels only read it).
_TABLES: dict[tuple[int, int, int, int], np.ndarray] = {}
MAX_CACHED_TABLES = 16  # a handful of tables per process; more (files rewritten) are dropped


def load_table(path: str | Path) -> np.ndarray:
    """Read a coefficient table ``alpha_deg, CL, CD, CM`` (CSV, ``#`` comments, one header row).

    Angles must be uniformly spaced and cover -180..180 deg. Returns shape (n, 4) with alpha in
    radians in column 0. A file is read once while it stays the same (the same file, modification
    time and size); each call returns its own copy.
    """
    try:
        st = os.stat(path)
        key = (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)
    except OSError:
        key = None  # _read_table names the error
    table = _TABLES.get(key) if key is not None else None
    if table is None:
        table = _read_table(path)
        if key is not None:
            if len(_TABLES) >= MAX_CACHED_TABLES:
                _TABLES.clear()
            _TABLES[key] = table
    return table.copy()


def _read_table(path: str | Path) -> np.ndarray:
    """Parse and check the coefficient table at ``path`` (:func:`load_table`, not cached)."""
    text = read_input_text(path, "config key 'aero.table_file'", "table")
    rows = [
        ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not rows:
        raise ConfigError(f"config key 'aero.table_file': '{path}' is empty")
    header = [h.strip() for h in rows[0].split(",")]
    if header != ["alpha_deg", "CL", "CD", "CM"]:
        raise ConfigError(
            f"config key 'aero.table_file': '{path}' header must be alpha_deg,CL,CD,CM, got {header}"
        )
    try:
        table = np.array([[float(x) for x in r.split(",")] for r in rows[1:]], dtype=float)
    except ValueError:
        raise ConfigError(f"config key 'aero.table_file': '{path}' has non-numeric rows") from None
    if table.ndim != 2 or table.shape[1] != 4:
        raise ConfigError(f"config key 'aero.table_file': '{path}' must have 4 columns per row")
    if not np.all(np.isfinite(table)):
        raise ConfigError(f"config key 'aero.table_file': '{path}' has non-finite values")
    a = table[:, 0]
    da = np.diff(a)
    if len(a) < 8 or np.any(da <= 0) or np.ptp(da) > 1e-6 * da.mean():
        raise ConfigError(f"config key 'aero.table_file': '{path}' angles must increase uniformly")
    if a[0] > -180.0 + 1e-9 or a[-1] < 180.0 - 1e-9:
        raise ConfigError(f"config key 'aero.table_file': '{path}' must span -180..180 deg")
    table[:, 0] = np.radians(a)
    return np.ascontiguousarray(table)


@njit(cache=True, inline="always")
def coefficients(alpha, table, a0, da):
    """(CL, CD, CM) at alpha [rad] by linear interpolation in the uniform table."""
    a = alpha
    if a > math.pi:
        a -= 2.0 * math.pi
    elif a < -math.pi:
        a += 2.0 * math.pi
    x = (a - a0) / da
    i = int(math.floor(x))
    n = table.shape[0]
    if i < 0:
        i = 0
    elif i > n - 2:
        i = n - 2
    f = x - i
    g = 1.0 - f
    return (
        g * table[i, 1] + f * table[i + 1, 1],
        g * table[i, 2] + f * table[i + 1, 2],
        g * table[i, 3] + f * table[i + 1, 3],
    )


@njit(cache=True, inline="always")
def plate_force(vrel, xp, yp, zp, area, chord, rho, cf_span, rule, table, a0, da):
    """Aerodynamic force and moment on one flat plate.

    vrel: velocity of the plate's reference point relative to the air (m/s); xp (chordwise, towards
    the leading edge), yp (spanwise), zp (normal) its unit axes, all in one frame; rule: the
    sideslip rule (layout.SIDESLIP_*). Returns (force [N], moment about the reference point [N m],
    alpha [rad]) in that frame.

    Cross-flow rule: the table is entered with the velocity in the chord-normal plane (u, w),
    alpha = atan2(w, u); the spanwise component v adds laminar friction only. Isotropic rule (a
    plate with no preferred in-plane direction, defensible at this aspect ratio): the whole
    velocity counts; the in-plane component (u, v) plays the chord's part, alpha = atan2(w,
    sign(u) |(u, v)|), the dynamic pressure is the full one and friction is in the table's CD.
    """
    u = vec.dot(vrel, xp)
    v = vec.dot(vrel, yp)
    w = vec.dot(vrel, zp)
    if rule == SIDESLIP_ISOTROPIC:
        ut = math.sqrt(u * u + v * v)
        if ut <= 1e-12 and abs(w) <= 1e-12:
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
        if u < 0.0:
            ut = -ut
        # in-plane unit flow direction, signed so that it is xp when v = 0
        tx = vec.add(vec.scale(xp, u / ut), vec.scale(yp, v / ut)) if ut != 0.0 else xp
        vcn2 = ut * ut + w * w
        fy = 0.0
    else:
        ut = u
        tx = xp
        vcn2 = u * u + w * w
        vmag = math.sqrt(vcn2 + v * v)
        fy = -0.5 * rho * vmag * v * area * cf_span
        if vcn2 <= 1e-24:
            return vec.scale(yp, fy), (0.0, 0.0, 0.0), 0.0
    vcn = math.sqrt(vcn2)
    alpha = fpmath.atan2(w, ut)
    cl, cd, cm = coefficients(alpha, table, a0, da)
    qs = 0.5 * rho * vcn2 * area
    sa = w / vcn
    ca = ut / vcn
    fx = qs * (cl * sa - cd * ca)
    fz = qs * (-cl * ca - cd * sa)
    force = vec.add(vec.add(vec.scale(tx, fx), vec.scale(yp, fy)), vec.scale(zp, fz))
    moment = vec.scale(vec.cross(zp, tx), qs * chord * cm)  # about yp when the flow is chordwise
    return force, moment, alpha
