"""The immutable aircraft model, built once from a Config: geometry, masses, plates, hinge springs.

Geometry in the config is in the design frame D (origin on the centre wing's leading edge, upper
surface, mid-span; x aft, y right, z up). Body frames (X forward, Y right, Z down, origin at each
body's CG) follow from ``to_body(p_D, cg_D) = (-(x - x_cg), y - y_cg, -(z - z_cg))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import fpmath
from . import layout as L
from .aero import load_table
from .config import (
    GUST_AXES,
    GUST_MODELS,
    LOCK_MODELS,
    SIDESLIP_RULES,
    BodiesConfig,
    Config,
    GeometryConfig,
    HingesConfig,
    TailConfig,
)
from .environment import atmosphere, wind_vector
from .interface.names import WING_NAMES


def to_body(p_design: np.ndarray, cg_design: np.ndarray) -> np.ndarray:
    """Design-frame point -> body-frame coordinates relative to the CG (m)."""
    d = np.asarray(p_design, float) - np.asarray(cg_design, float)
    return np.array([-d[0], d[1], -d[2]])


@dataclass(frozen=True)
class Model:
    """Arrays for the compiled kernels plus the derived numbers a user may want to see."""

    config: Config
    P: np.ndarray  # scalar parameters, layout.P_*
    plates: np.ndarray  # (n_plates, layout.N_PL)
    plate_names: tuple[str, ...]
    table: np.ndarray  # (n, 4): alpha [rad], CL, CD, CM
    T_aero: float  # Eq. (1), N m
    T_deploy: float  # F * T_aero, N m
    I_hinge: tuple[float, float]  # each wing's inertia about its hinge axis, kg m^2

    @property
    def masses(self) -> np.ndarray:
        return np.array([self.P[L.P_BODY + L.BODY_STRIDE * i] for i in range(3)])

    def inertia(self, i: int) -> np.ndarray:
        """Inertia of body i about its CG in its body frame, kg m^2."""
        o = L.P_BODY + L.BODY_STRIDE * i
        return self.P[o + 1 : o + 10].reshape(3, 3).copy()

    def hinge(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Hinge j's axis as (point, unit direction) in A's frame, relative to A's CG."""
        o = L.P_HINGE + L.HINGE_STRIDE * j
        return self.P[o + L.H_POINT_A : o + L.H_POINT_A + 3].copy(), self.P[
            o + L.H_AXIS : o + L.H_AXIS + 3
        ].copy()


def T_aero(cfg: Config) -> float:
    """Eq. (1): T_aero = q S_out b_out C_L,W,max / 2 at the design condition, N m."""
    P = np.zeros(L.N_P)
    _pack_atmosphere(cfg, P)
    rho = atmosphere(cfg.deployment.design_height_m, P)[2]
    V = cfg.deployment.design_speed_mps
    q = 0.5 * rho * V * V  # not V**2: Python's power is the platform's pow, which rounds by CPU
    g = cfg.geometry
    S_out = g.chord_m * g.span_outer_m
    return q * S_out * g.span_outer_m * cfg.aero.C_L_W_max / 2.0


def _pack_atmosphere(cfg: Config, P: np.ndarray) -> None:
    a = cfg.atmosphere
    P[L.P_ATM : L.P_ATM + 8] = [
        a.T_low_c0, a.T_low_slope, a.T_high_c0, a.T_high_slope, a.h_break_m,
        a.p0_kPa, a.p_decay_per_m, a.gas_constant_kJ_per_kgK,
    ]  # fmt: skip


def _plate_row(body: int, ref: np.ndarray, xp, yp, zp, area: float, chord: float, centre=0.0):
    row = np.zeros(L.N_PL)
    row[L.PL_BODY] = body
    row[L.PL_REF : L.PL_REF + 3] = ref
    row[L.PL_X : L.PL_X + 3] = xp
    row[L.PL_Y : L.PL_Y + 3] = yp
    row[L.PL_Z : L.PL_Z + 3] = zp
    row[L.PL_AREA] = area
    row[L.PL_CHORD] = chord
    row[L.PL_IS_CENTRE_WING] = centre
    return row


def spring_fraction(cfg: Config, wing: str) -> float:
    """The fraction of T_deploy a wing's spring gives: ``faults.release_<wing>.spring_fraction``
    under a weak_spring fault, else 1."""
    f = getattr(cfg.faults, f"release_{wing}")
    return f.spring_fraction if f.kind == "weak_spring" else 1.0


def build_model(cfg: Config) -> Model:
    """Pack a validated Config into the arrays the kernels use.

    The part that the bodies, the geometry, the hinges and the tail alone determine (the mass
    properties, the hinge axes and laws, the plates) is built once for those sections
    (:func:`_frame`) and copied: a config that ``Config.replace`` derived in other keys shares
    them, so the runs of a grid pack only what they change."""
    frame = _frame(cfg.bodies, cfg.geometry, cfg.hinges, cfg.tail)
    P = frame.P.copy()
    P[L.P_AERO_ON] = 1.0 if cfg.aero.enabled else 0.0
    P[L.P_GRAV_ON] = 1.0 if cfg.gravity.enabled else 0.0
    P[L.P_G0] = cfg.gravity.g0_mps2
    P[L.P_R_MARS] = cfg.gravity.radius_m
    _pack_atmosphere(cfg, P)
    P[L.P_WIND : L.P_WIND + 3] = wind_vector(cfg.gust.speed_mps)
    gu = cfg.gust
    P[L.P_GUST_MODEL] = GUST_MODELS.index(gu.model)
    P[L.P_GUST_H] = gu.gradient_m
    P[L.P_GUST_AXIS] = GUST_AXES.index(gu.axis)
    P[L.P_H0] = cfg.initial.height_m
    P[L.P_SIDESLIP] = SIDESLIP_RULES.index(cfg.aero.sideslip)
    P[L.P_FUS_CDA] = cfg.aero.fuselage_drag_area_m2
    P[L.P_CF_SPAN] = cfg.aero.spanwise_friction_cd
    g = cfg.geometry
    P[L.P_B_A] = g.span_centre_m
    P[L.P_CLEARANCE] = g.plate_thickness_m
    P[L.P_CONTACT_ON] = 1.0 if cfg.simulation.contact_enabled else 0.0

    # Each hinge's deployment torque (Eq. 1), its spring's share under a weak_spring fault.
    Ta = T_aero(cfg)
    Td = cfg.deployment.F * Ta
    for j in range(2):
        o = L.P_HINGE + L.HINGE_STRIDE * j
        P[o + L.H_T_DEPLOY] = Td * spring_fraction(cfg, WING_NAMES[j])

    table = load_table(cfg.table_path())
    P[L.P_TABLE_A0] = table[0, 0]
    P[L.P_TABLE_DA] = table[1, 0] - table[0, 0]
    return Model(
        config=cfg,
        P=P,
        plates=frame.plates.copy(),
        plate_names=frame.plate_names,
        table=table,
        T_aero=Ta,
        T_deploy=Td,
        I_hinge=frame.I_hinge,
    )


@dataclass(frozen=True)
class _Frame:
    """What the bodies, the geometry, the hinges and the tail give a model: P with the bodies'
    mass properties and the hinges' axes, stops, seats, absorbers and latches set (every other
    entry 0), the plates and each wing's inertia about its hinge axis (kg m^2)."""

    P: np.ndarray
    plates: np.ndarray
    plate_names: tuple[str, ...]
    I_hinge: tuple[float, float]


# The frames built last, with the very section objects they were built from (kept alive, so an
# object's identity names its values: config sections are frozen).
_FRAMES: list[tuple[tuple, _Frame]] = []
MAX_FRAMES = 8  # a few base configurations per process (a grid has one)


def _frame(bodies: BodiesConfig, geometry: GeometryConfig, hinges: HingesConfig, tail: TailConfig):
    """The frame of these sections: built once, then shared (:func:`build_model` copies it)."""
    key = (bodies, geometry, hinges, tail)
    for sections, frame in _FRAMES:
        if all(a is b for a, b in zip(sections, key, strict=True)):
            return frame
    frame = _build_frame(*key)
    _FRAMES.append((key, frame))
    del _FRAMES[:-MAX_FRAMES]
    return frame


def _build_frame(
    bodies_cfg: BodiesConfig, g: GeometryConfig, hz: HingesConfig, tail: TailConfig
) -> _Frame:
    P = np.zeros(L.N_P)
    bodies = [bodies_cfg.A, bodies_cfg.B, bodies_cfg.C]
    cgs = [np.array(b.cg_m, float) for b in bodies]
    for i, b in enumerate(bodies):
        o = L.P_BODY + L.BODY_STRIDE * i
        P[o] = b.mass_kg
        P[o + 1 : o + 10] = b.inertia_kgm2.matrix().ravel()

    # Hinges: axis along body X through (y, z); B deploys by rotating about -X_A, C about +X_A.
    hinge_yz = [(hz.right_y_m, hz.right_z_m), (hz.left_y_m, hz.left_z_m)]
    axes = [np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])]
    tip_y = [g.span_outer_m, -g.span_outer_m]  # design-frame y of each wing tip, from its hinge
    I_hinge = []
    for j, ((hy, hzj), u) in enumerate(zip(hinge_yz, axes, strict=True)):
        wing = 1 + j
        H_D = np.array([cgs[0][0], hy, hzj])
        point_A = to_body(H_D, cgs[0])
        point_W = to_body(H_D, cgs[wing])
        tip_W = to_body(np.array([cgs[wing][0], hy + tip_y[j], 0.0]), cgs[wing])
        m = bodies[wing].mass_kg
        Iw = bodies[wing].inertia_kgm2.matrix()
        r_perp2 = point_W[1] * point_W[1] + point_W[2] * point_W[2]
        # u^T Iw u summed in a fixed order (no BLAS: its kernels round by CPU)
        Ih = sum(float(u[a] * Iw[a, b] * u[b]) for a in range(3) for b in range(3))
        Ih += m * r_perp2
        I_hinge.append(Ih)
        k = hz.stop.stiffness_Nm_per_rad
        c = 2.0 * hz.stop.damping_ratio * math.sqrt(k * Ih)
        o = L.P_HINGE + L.HINGE_STRIDE * j
        P[o + L.H_POINT_A : o + L.H_POINT_A + 3] = point_A
        P[o + L.H_AXIS : o + L.H_AXIS + 3] = u
        P[o + L.H_POINT_W : o + L.H_POINT_W + 3] = point_W
        P[o + L.H_K_STOP] = k
        P[o + L.H_C_STOP] = c
        P[o + L.H_TIP_W : o + L.H_TIP_W + 3] = tip_W
        P[o + L.H_RAMP] = math.radians(hz.stop.damping_ramp_deg)
        ks = hz.seat.stiffness_Nm_per_rad
        P[o + L.H_K_SEAT] = ks
        P[o + L.H_C_SEAT] = 2.0 * hz.seat.damping_ratio * math.sqrt(ks * Ih)
        P[o + L.H_LOCK_MODEL] = LOCK_MODELS.index(hz.lock.model)
        ab = hz.absorber
        on = ab.law == "progressive_damper" and hz.lock.model != "linear_stop"
        P[o + L.H_ABS_START] = math.pi - math.radians(ab.stroke_deg)
        P[o + L.H_ABS_C] = ab.c_max_Nms_per_rad if on else 0.0
        P[o + L.H_ABS_EXP] = ab.exponent
        kl = hz.latch.stiffness_Nm_per_rad
        P[o + L.H_K_LATCH] = kl
        P[o + L.H_C_LATCH] = 2.0 * hz.latch.damping_ratio * math.sqrt(kl * Ih)
        P[o + L.H_LATCH_RAMP] = math.radians(hz.latch.damping_ramp_deg)

    # Plates. Reference points at mid chord, mid span, in the plane of the design frame's z.
    X = np.array([1.0, 0.0, 0.0])
    Y = np.array([0.0, 1.0, 0.0])
    Z = np.array([0.0, 0.0, 1.0])
    c = g.chord_m
    rows, names = [], []
    rows.append(
        _plate_row(0, to_body([c / 2, 0.0, 0.0], cgs[0]), X, Y, Z, c * g.span_centre_m, c, 1.0)
    )
    names.append("centre_wing")
    for j, wing in enumerate((1, 2)):
        y_mid = hinge_yz[j][0] + tip_y[j] / 2
        ref = to_body([c / 2, y_mid, 0.0], cgs[wing])
        rows.append(_plate_row(wing, ref, X, Y, Z, c * g.span_outer_m, c))
        names.append(("right_wing", "left_wing")[j])
    ht = tail.horizontal
    if ht.area_m2 > 0:
        i_t = math.radians(ht.incidence_deg)  # leading edge down positive (Sec. 3)
        xp = np.array([fpmath.cos(i_t), 0.0, fpmath.sin(i_t)])
        zp = np.array([-fpmath.sin(i_t), 0.0, fpmath.cos(i_t)])
        rows.append(
            _plate_row(0, to_body([ht.x_m, 0.0, ht.z_m], cgs[0]), xp, Y, zp, ht.area_m2, ht.chord_m)
        )
        names.append("horizontal_tail")
    vt = tail.vertical
    if vt.area_m2 > 0:
        rows.append(
            _plate_row(0, to_body([vt.x_m, 0.0, vt.z_m], cgs[0]), X, -Z, Y, vt.area_m2, vt.chord_m)
        )
        names.append("vertical_tail")
    return _Frame(P, np.ascontiguousarray(np.array(rows)), tuple(names), (I_hinge[0], I_hinge[1]))


def initial_state(model: Model) -> np.ndarray:
    """Table 4 initial state: nose down at the initial speed, pitch per config, wings folded.

    The pitch dispersion rotates the attitude about body Y while the velocity stays vertical
    (flight-path angle -90 deg), so A's initial angle of attack equals the initial pitch.
    """
    cfg = model.config
    y = np.zeros(L.N_STATE)
    y[L.Y_POS] = -cfg.initial.height_m  # X0 points down; origin on the ground
    th = math.radians(cfg.initial.pitch_deg)
    y[L.Y_QUAT : L.Y_QUAT + 4] = [fpmath.cos(th / 2), 0.0, fpmath.sin(th / 2), 0.0]
    V = cfg.initial.speed_mps
    # velocity (V, 0, 0) in N expressed in A's frame: R^T (V,0,0) with R = rot_y(th)
    y[L.Y_VEL : L.Y_VEL + 3] = [V * fpmath.cos(th), 0.0, V * fpmath.sin(th)]
    return y
