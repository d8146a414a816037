"""Configuration: typed, validated objects loaded from YAML (defaults shipped in ``data/``).

Every number of the model lives here; ``data/defaults.yaml`` holds the default values. Each key is
declared once, on its dataclass field, with its unit, its bounds or options and its reason
(:func:`spec`); one generic validator reads those declarations, and a few named cross-field rules
(:data:`RULES`) check what no single key can. Loading rejects an unknown key, a wrong type, a
non-finite number or a physically impossible value with a :class:`ConfigError` naming the dotted
key and the bound, before anything runs. ``docs/configuration.md`` is generated from the
declarations (:func:`reference_markdown`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import hashlib
import inspect
import json
import math
import operator
import re
import stat
import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class ConfigError(ValueError):
    """Bad configuration or input; the message names the offending key and value."""


# The named options of the model (each value's physics: docs/model.md). A tuple's order is each
# option's integer code in the compiled kernels (layout.LOCK_*, GUST_*, AXIS_*, SIDESLIP_* are
# derived from these tables).
LOCK_MODELS = ("linear_stop", "latch", "kinematic")
ABSORBER_LAWS = ("progressive_damper", "none")
GUST_MODELS = ("steady", "one_minus_cos", "ramp_hold")
GUST_AXES = ("inertial", "body")
SIDESLIP_RULES = ("crossflow", "isotropic")
LOAD_FACTORS = ("aero_normal", "aero_lift", "accelerometer")
LATCHED_WING = ("resolved", "rigid")
INTEGRATOR_METHODS = ("abm", "dop853")
DIFFERENCES = ("forward", "central")
RELEASE_FAULTS = ("none", "late", "stuck", "weak_spring")
SENSOR_FAULTS = ("none", "dropout", "stuck", "bias_step", "intermittent", "saturate")
# what starts a sensor fault: the time window, an event of the run (the flight software's release
# command, the hinge's release, the wing's lock: the names of sim_core.trace), or a condition on
# the truth (an angular rate of A above a threshold)
FAULT_TRIGGERS = (
    "time",
    *(f"{kind}.{w}" for kind in ("release_command", "release", "lock") for w in ("right", "left")),
    "condition",
)
FAULT_CONDITION_SIGNALS = ("p", "q", "r")  # A's body rates (FRD): roll, pitch, yaw
SENSOR_CHANNELS = ("imu", "encoder_right", "encoder_left", "latch_right", "latch_left", "pressure")
SEQUENCER_NAMES = ("fixed", "closed_loop")
CLOSED_LOOP_FALLBACKS = ("sensed", "timeout")
SEQUENCER_PATTERN = r"^[\w.]+:\w+$"  # module:Class of a user's own sequencer


# A run lasts seconds: the aircraft is dropped at 8 km and falls at about 65 m/s, and both wings are
# out within seconds of their releases, so tens of seconds of flight is the most that means anything.
# The times below are bounded so that no single run lasts absurdly long (a larger value is a slip,
# milliseconds given as seconds or a missing decimal point, and is refused before anything runs).
MAX_DELAY_S = 30.0  # a release delay, an actuator delay, a sequencer's wait, the time after release
MAX_RUN_S = 60.0  # the longest a run goes on for a command it has not had
RUN_SECONDS = (
    "a run lasts seconds (dropped at 8 km, the aircraft falls at about 65 m/s and deploys within "
    "seconds): tens of seconds of flight is the most that means anything"
)
# A sensor loop faster than the IMU's own output data rate samples nothing new (BMI088: gyroscope
# 2 kHz, accelerometer 1.6 kHz), and each sample costs a step of the flight loop.
MAX_SENSOR_RATE_HZ = 2000.0
# A written time series finer than this samples nothing the integrator resolves (its steps are at
# most integrator.h_max_s, 4 ms by default) and makes a file of millions of rows per second.
MIN_OUTPUT_DT_S = 1.0e-4


def _num(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Spec:
    """The declaration of one config key: unit ("-" for none), reason, bounds or options.

    Bounds are inclusive (``ge``, ``le``) or exclusive (``gt``, ``lt``); ``options`` lists the
    allowed strings; ``length`` the number of components of a list.
    """

    unit: str
    doc: str
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    options: tuple[str, ...] = ()
    length: int | None = None

    def violation(self, value: Any) -> str | None:
        """What ``value`` breaks ("must be positive", "must lie in (0, 180]"), or None."""
        if self.options:
            return None if value in self.options else f"must be one of {', '.join(self.options)}"
        if self.length is not None:
            return None if len(value) == self.length else f"must have {self.length} components"
        if all(_COMPARE[op](value, bound) for op, bound in self._given()):
            return None
        if self.bounds() == "> 0":
            return "must be positive"
        return (
            f"must lie in {self.bounds()}" if "," in self.bounds() else f"must be {self.bounds()}"
        )

    def _given(self) -> list[tuple[str, float]]:
        ops = ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
        return [(op, bound) for op, bound in ops if bound is not None]

    def bounds(self) -> str:
        """The bounds as text ("> 0", ">= 0", "(0, 180]"), the options, or "" for none."""
        if self.options:
            return ", ".join(f"`{o}`" for o in self.options)
        if self.length is not None:
            return f"{self.length} components"
        given = self._given()
        if [op[0] for op, _ in given] == [">", "<"]:  # an interval
            (low_op, low), (high_op, high) = given
            opening, closing = "[" if low_op == ">=" else "(", "]" if high_op == "<=" else ")"
            return f"{opening}{_num(low)}, {_num(high)}{closing}"
        return ", ".join(f"{op} {_num(bound)}" for op, bound in given)


_COMPARE = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


def spec(
    unit: str,
    doc: str,
    *,
    default: Any = dataclasses.MISSING,
    default_factory: Any = dataclasses.MISSING,
    **bounds: Any,
) -> Any:
    """A declared config field: ``mass_kg: float = spec("kg", "Table 3", gt=0)``. A key added
    after stores were made carries its default here too (the value of data/defaults.yaml), so a
    stored configuration without it still reads."""
    return field(
        default=default,
        default_factory=default_factory,
        metadata={"spec": Spec(unit, doc, **bounds)},
    )


# ---- the sections ---------------------------------------------------------------------------------
# Design frame of the geometry (the paper's Table 3 footnote): origin on the leading edge, upper
# surface, spanwise centre of the centre wing; x aft, y towards the right wing (B), z up.
# "Table N" / "Eq. N" / "Sec. N" refer to Fujita & Nagai (2017); "assumption" marks a choice the
# paper does not make, with its reason.


@dataclass(frozen=True)
class InertiaConfig:
    """Inertia tensor about the body's CG in its body axes (X fwd, Y right, Z down), kg m^2."""

    xx: float = spec("kg m^2", "Table 3, about the CG, body axes (X fwd, Y right, Z down)")
    yy: float = spec("kg m^2", "Table 3")
    zz: float = spec("kg m^2", "Table 3")
    xy: float = spec("kg m^2", "Table 3; the tensor element", default=0.0)
    xz: float = spec("kg m^2", "Table 3's I_XZ, taken as the tensor element J_xz", default=0.0)
    yz: float = spec("kg m^2", "Table 3; the tensor element", default=0.0)

    def matrix(self) -> np.ndarray:
        """The 3x3 tensor; off-diagonal entries are the tensor elements as given."""
        return np.array(
            [[self.xx, self.xy, self.xz], [self.xy, self.yy, self.yz], [self.xz, self.yz, self.zz]]
        )


@dataclass(frozen=True)
class BodyConfig:
    """One rigid body: mass, CG (design frame) and inertia (Table 3)."""

    mass_kg: float = spec("kg", "Table 3", gt=0)
    cg_m: list[float] = spec("m", "Table 3 (X_CG, Y_CG, Z_CG), design frame", length=3)
    inertia_kgm2: InertiaConfig


@dataclass(frozen=True)
class BodiesConfig:
    """The three bodies: A the centre body (centre wing, fuselage, tail), B right, C left wing."""

    A: BodyConfig
    B: BodyConfig
    C: BodyConfig


@dataclass(frozen=True)
class GeometryConfig:
    """Plate geometry of the wings (Table 3)."""

    chord_m: float = spec("m", "Table 3", gt=0)
    span_centre_m: float = spec("m", "Table 3, b_A", gt=0)
    span_outer_m: float = spec("m", "Table 3, b_out = b/3 (Sec. 5.2)", gt=0)
    plate_thickness_m: float = spec(
        "m",
        "Sec. 5.3, the paper's inertia assumption; also the tip-to-plate contact distance",
        gt=0,
    )


@dataclass(frozen=True)
class LockConfig:
    """The end-of-stroke model (docs/model.md, "End of stroke")."""

    model: str = spec(
        "-",
        "assumption: latch (the absorber, then a latch holding with structural stiffness), "
        "kinematic (a rigid lock after a plastic impact) or linear_stop (the two-sided stop alone, "
        "the model of earlier versions)",
        options=LOCK_MODELS,
    )


@dataclass(frozen=True)
class AbsorberConfig:
    """The hinge's rate damper: a progressive rotary damper over the end of the stroke (the
    whole stroke at stroke_deg 180)."""

    law: str = spec("-", "assumption: a progressive rotary damper, or none", options=ABSORBER_LAWS)
    stroke_deg: float = spec(
        "deg",
        "calibrated (study 3, range 30-180): engaged over the last stroke_deg before aligned; 180 "
        "is a damper acting over the whole stroke",
        gt=0,
        le=180,
    )
    c_max_Nms_per_rad: float = spec(
        "N m s/rad", "calibrated (study 3, range 0.1-5): coefficient at full engagement", ge=0
    )
    exponent: float = spec(
        "-", "calibrated (study 3, range 0-3): c = c_max x^p over the engagement x in [0, 1]", ge=0
    )


@dataclass(frozen=True)
class LatchConfig:
    """The latch that engages at aligned and holds the wing with structural stiffness."""

    stiffness_Nm_per_rad: float = spec(
        "N m/rad",
        "calibrated (study 3, range 1031-5000): at most 1 deg under 18 N m (0.55 deg by default)",
        gt=0,
    )
    damping_ratio: float = spec(
        "-",
        "assumption (range 0.02-0.3): structural damping of the latched wing, of the critical "
        "2 sqrt(k I_hinge)",
        ge=0,
    )
    damping_ramp_deg: float = spec(
        "deg",
        "assumption: damping grows over the first degrees of latch deflection (no torque jump)",
        ge=0,
    )


@dataclass(frozen=True)
class StopConfig:
    """The two-sided linear stop about 180 deg (lock.model linear_stop only)."""

    stiffness_Nm_per_rad: float = spec(
        "N m/rad",
        "assumption: the wing's first flapwise mode, k = I_hinge (2 pi f1)^2, f1 = 4 Hz (22); the "
        "paper preset's 8.256 is study 3's calibration (range 5-60)",
        gt=0,
    )
    damping_ratio: float = spec(
        "-",
        "an elastomer stop pad plus structural damping (0.2); the paper preset's 0.0367 is study "
        "3's calibration (range 0.02-0.5)",
        ge=0,
    )
    damping_ramp_deg: float = spec(
        "deg", "damping grows over the first degrees of compression (the seat's too)", ge=0
    )


@dataclass(frozen=True)
class SeatConfig:
    """assumption: a released wing pushed beyond folded (theta < 0) by the air rests on the
    fuselage (B) or on the folded wing B (C) along its span; it can only push."""

    stiffness_Nm_per_rad: float = spec(
        "N m/rad", "assumption: a stiff support, 0.1 deg under 2 N m", gt=0
    )
    damping_ratio: float = spec(
        "-", "assumption: of the critical 2 sqrt(k I_hinge), ramped in as the stop's", ge=0
    )


@dataclass(frozen=True)
class HingesConfig:
    """Hinge axes parallel to body X (chordwise, Sec. 3) through (y, z) in the design frame, and
    the end of the stroke. The folded wings lie stacked under the fuselage (assumption): a hinge
    at depth z folds its wing to depth 2 z."""

    right_y_m: float = spec("m", "b_A / 2 (Table 3 spans)", gt=0)
    right_z_m: float = spec("m", "assumption: B folds to z = -0.10 m, under the fuselage")
    left_y_m: float = spec("m", "-b_A / 2 (Table 3 spans)", lt=0)
    left_z_m: float = spec(
        "m", "assumption: C (released first) folds outermost, to z = -0.16 m: 1 cm between plates"
    )
    lock: LockConfig
    absorber: AbsorberConfig
    latch: LatchConfig
    stop: StopConfig
    seat: SeatConfig


@dataclass(frozen=True)
class HorizontalTailConfig:
    """assumption (the paper gives only the incidence): arm and chord typical of the fuselage."""

    area_m2: float = spec(
        "m^2",
        "sized: the deployed glide trims at the paper's 8.8 deg (sim_core.trim); 0: none",
        ge=0,
    )
    chord_m: float = spec("m", "assumption: typical", gt=0)
    x_m: float = spec("m", "design-frame x of the mid-chord (0.9 m behind the CG)")
    z_m: float = spec("m", "design-frame z of the mid-chord")
    incidence_deg: float = spec("deg", "Sec. 3: 5 deg, leading edge down positive")


@dataclass(frozen=True)
class VerticalTailConfig:
    """assumption: sized to a vertical-tail volume coefficient of 0.04."""

    area_m2: float = spec("m^2", "assumption: volume coefficient 0.04; 0: none", ge=0)
    chord_m: float = spec("m", "assumption: typical", gt=0)
    x_m: float = spec("m", "design-frame x of the mid-chord (0.9 m arm)")
    z_m: float = spec("m", "centre of the fin above the wing plane")


@dataclass(frozen=True)
class TailConfig:
    """The tail surfaces, plates of body A."""

    horizontal: HorizontalTailConfig
    vertical: VerticalTailConfig


@dataclass(frozen=True)
class AeroConfig:
    """Aerodynamics: the 360-degree plate table, the sideslip rule, small drag terms."""

    enabled: bool = spec("-", "false turns every aerodynamic force and moment off")
    table_file: str = spec(
        "-",
        "assumption: the shipped substitute for Okamoto et al. with no post-stall loss of normal "
        "force (flat_plate_360.csv: with the dip); a path replaces it",
    )
    sideslip: str = spec(
        "-",
        "assumption: crossflow (the independence principle) or isotropic (the whole velocity)",
        options=SIDESLIP_RULES,
    )
    spanwise_friction_cd: float = spec(
        "-",
        "assumption: the spanwise velocity adds laminar friction only (2 x 1.328/sqrt(Re), Re ~ 2.3e4)",
        ge=0,
    )
    fuselage_drag_area_m2: float = spec(
        "m^2", "assumption: 0.1 m x 0.1 m fuselage, CD 0.3, at A's CG; small", ge=0
    )
    C_L_W_max: float = spec("-", "Eq. (1), the paper's maximum lift coefficient", gt=0)


@dataclass(frozen=True)
class AtmosphereConfig:
    """NASA Glenn "Mars Atmosphere Model - Metric Units" (Mars Global Surveyor fit); h in metres.
    It gives 0.00764 kg/m^3 at 8 km, the paper's "about 0.008"."""

    T_low_c0: float = spec("degC", "temperature at h = 0 of the law below h_break")
    T_low_slope: float = spec("degC/m", "temperature lapse below h_break")
    T_high_c0: float = spec("degC", "temperature at h = 0 of the law from h_break up")
    T_high_slope: float = spec("degC/m", "temperature lapse from h_break up")
    h_break_m: float = spec("m", "height where the two temperature laws meet")
    p0_kPa: float = spec("kPa", "pressure p0 of p = p0 exp(-p_decay h)")
    p_decay_per_m: float = spec("1/m", "pressure decay rate")
    gas_constant_kJ_per_kgK: float = spec("kJ/(kg K)", "gas constant of the Mars air", gt=0)


@dataclass(frozen=True)
class GravityConfig:
    """The law of gravity (Sec. 3): g = g0 (r / (r + h))^2."""

    enabled: bool = spec("-", "false turns gravity off")
    g0_mps2: float = spec("m/s^2", "Mars surface gravity (3.69 at 8 km; Table 4 lists 3.7)", ge=0)
    radius_m: float = spec("m", "Mars mean radius", gt=0)


@dataclass(frozen=True)
class InitialConfig:
    """The drop (Table 4): nose down, velocity vertical (flight-path angle -90 deg)."""

    height_m: float = spec("m", "Table 4 h0", gt=0)
    speed_mps: float = spec("m/s", "Table 4 U_A0", ge=0)
    pitch_deg: float = spec(
        "deg", "Table 4 theta_A0; the attitude turns, the velocity stays vertical", gt=-90, lt=90
    )


@dataclass(frozen=True)
class GustConfig:
    """Sec. 5.4: horizontal, from the right-wing side to the left-wing side of the aircraft at
    t = 0 (the paper's worst case); how it meets the aircraft is not in the paper."""

    speed_mps: float = spec("m/s", "Sec. 5.4 mean; the amplitude U, towards -Y0")
    model: str = spec(
        "-",
        "assumption: steady (U from t = 0, the aircraft at rest sideways), one_minus_cos (the "
        "aircraft drifts with the air and meets U/2 (1 - cos(pi s / H)) over 2 H of fall, "
        "CS-25.341's shape) or ramp_hold (the same rise over H, then U held); steady a priori "
        "(docs/calibration_plan_2.md: Table 4's V_A0 = W_A0 = 0, the gust in the initial condition)",
        options=GUST_MODELS,
    )
    gradient_m: float = spec(
        "m", "one_minus_cos and ramp_hold only: H, m of fall (first study, range 15-90)", gt=0
    )
    axis: str = spec(
        "-", "assumption: inertial (the initial -Y_A) or body (A's current -Y)", options=GUST_AXES
    )


@dataclass(frozen=True)
class DeploymentConfig:
    """The deployment spring (Eq. 1) and the release schedule."""

    F: float = spec(
        "-", "Eq. (1) deployment torque scale, T_deploy = F T_aero; the paper's design point", ge=0
    )
    T_SR: float = spec(
        "s",
        f"right-wing deployment delay; the paper's design point; at most 30 s: {RUN_SECONDS}",
        ge=0,
        le=MAX_DELAY_S,
    )
    T_SL: float = spec(
        "s", f"left-wing delay (Table 4); at most 30 s: {RUN_SECONDS}", ge=0, le=MAX_DELAY_S
    )
    design_height_m: float = spec(
        "m", "assumption: T_aero of Eq. (1) at the nominal condition, held fixed (hardware)", gt=0
    )
    design_speed_mps: float = spec(
        "m/s", "assumption: T_aero of Eq. (1) at the nominal condition, held fixed (hardware)", gt=0
    )


@dataclass(frozen=True)
class LimitsConfig:
    """The structural limits (Table 2)."""

    load_factor_min: float = spec("-", "Table 2")
    load_factor_max: float = spec("-", "Table 2")
    hinge_moment_max_Nm: float = spec("N m", "Table 2", gt=0)
    bending_min_Nm: float = spec("N m", "Table 2")
    bending_max_Nm: float = spec("N m", "Table 2")


@dataclass(frozen=True)
class FailureCauseConfig:
    """Why a run failed (``sim_core.evaluation.failure_cause``): each wing not locked at the end
    is still moving when its end rate is at least ``min_rate_deg_s`` and its remaining angle at
    that rate, (180 deg - theta) / rate, takes at most ``lock_horizon_s``; else held by the air."""

    lock_horizon_s: float = spec(
        "s",
        "assumption: 'would lock soon' is within one more of the paper's 2 s windows (Sec. 5.3) at "
        "the wing's end rate: a run twice the paper's would have seen it lock, so the end decided; "
        "slower, the air holding it decides",
        gt=0,
        le=MAX_DELAY_S,
    )
    min_rate_deg_s: float = spec(
        "deg/s",
        "assumption: a slower wing counts as stopped, not deploying: above the swing of a wing "
        "pinned by the air as the body moves (up to 4.8 deg/s, folded wings at F = 0.15), below "
        "the absorber's creep T_deploy / c_max at the lowest F that deploys (7.7 deg/s, F = 0.225)",
        gt=0,
    )


@dataclass(frozen=True)
class EvaluationConfig:
    """Evaluation-only choices: a store is re-scored with other values without re-running."""

    load_factor: str = spec(
        "-",
        "assumption (the paper does not define it): aero_normal (aerodynamic force along -Z_A over "
        "the total weight, the structural load factor Table 2's limits are built on), aero_lift "
        "(normal to A's airflow) or accelerometer (specific force at A's CG along -Z_A over g)",
        options=LOAD_FACTORS,
    )
    failure_cause: FailureCauseConfig


@dataclass(frozen=True)
class SimulationConfig:
    """When a run ends and what ends it early."""

    duration_after_last_release_s: float = spec(
        "s",
        f"Sec. 5.3: the run ends at T_SR + 2 s; at most 30 s: {RUN_SECONDS}",
        gt=0,
        le=MAX_DELAY_S,
    )
    contact_enabled: bool = spec("-", "right-wing-tip / left-wing contact ends the run (failure)")


@dataclass(frozen=True)
class IntegratorConfig:
    """The integrator and its step control."""

    method: str = spec(
        "-",
        "abm (Adams-Bashforth-Moulton PECE, the paper's) or dop853",
        options=INTEGRATOR_METHODS,
    )
    rtol: float = spec(
        "-",
        'assumption: the step study\'s pick (docs/model.md, "The step study"): rtol 1e-5 '
        "moves 2 % of the grid's runs beyond its bounds",
        gt=0,
    )
    atol: float = spec("-", "absolute tolerance, as rtol", gt=0)
    h_init_s: float = spec("s", "first step of the RK4 starting procedure")
    h_min_s: float = spec("s", "a smaller step is reported as numerical divergence", gt=0)
    h_max_s: float = spec("s", "keeps events and load peaks sampled at >= 250 Hz")
    latched_wing: str = spec(
        "-",
        "assumption: resolved (the latch's stiff ringing integrated to the end) or rigid (a "
        "latched wing held rigid with A once latch_settle_s has passed, the latch's moment "
        'recovered as the constraint\'s reaction; docs/model.md, "Integrator")',
        default="resolved",
        options=LATCHED_WING,
    )
    latch_settle_s: float = spec(
        "s",
        "assumption: latched_wing rigid only: the time after engagement when the latch's ringing "
        'has died down (docs/model.md, "Integrator")',
        default=0.2,
        ge=0,
    )


@dataclass(frozen=True)
class OutputConfig:
    """What a run writes."""

    dt_s: float = spec("s", "timeseries.csv sample interval (200 Hz); 0: every step", ge=0)


@dataclass(frozen=True)
class DispersionConfig:
    """One dispersive input: the config key it sets, its mean and standard deviation (in the
    key's unit). The finite-difference step is ``robustness.step_sigma`` times sigma."""

    key: str = spec("-", "the numeric config key it sets (Sec. 5.4)")
    mean: float = spec(
        "key's unit", "the nominal run's value; overrides the key's own in robustness"
    )
    sigma: float = spec("key's unit", "standard deviation (Sec. 5.4)", gt=0)


@dataclass(frozen=True)
class DispersionsConfig:
    """Sec. 5.4: drop velocity (sigma 10 %), gust (20 %), pitch (10 deg), height (20 %). Each is
    set to its mean (nominal run) and to mean + step (Eq. 6; also mean - step with central
    differences)."""

    drop_speed: DispersionConfig
    gust: DispersionConfig
    pitch: DispersionConfig
    height: DispersionConfig

    def items(self) -> list[tuple[str, DispersionConfig]]:
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]


@dataclass(frozen=True)
class RobustnessConfig:
    """The sensitivity method (Eqs. 2-12)."""

    difference: str = spec(
        "-", "Eq. (6) forward differences, as the paper; or central", options=DIFFERENCES
    )
    step_sigma: float = spec(
        "sigma",
        "a priori (the paper gives no step): the finite-difference step of Eq. (6), the forward "
        "secant to the median deviation of a normal input on its side (0.674 sigma)",
        gt=0,
    )
    sigma_target: float = spec("sigma", "sigma level the recommended design point must hold", gt=0)


@dataclass(frozen=True)
class ImuConfig:
    """A small MEMS IMU on body A at its CG, axes of A (X forward, Y right, Z down): specific force
    and angular rate. Discrete noise per sample: sigma = density x sqrt(sensors.rate_hz); bias
    random walk per sample: walk x sqrt(1 / rate_hz) (the IMU noise model of Kalibr)."""

    accel_noise_density_ug_per_rtHz: float = spec(
        "ug/sqrt(Hz)", "Bosch BMI088 datasheet (BST-BMI088-DS001), accelerometer typical", ge=0
    )
    accel_bias_mg: float = spec(
        "mg", "BMI088 datasheet zero-g offset (typical); 1-sigma of the initial bias", ge=0
    )
    accel_bias_walk_ug_per_s_rtHz: float = spec(
        "ug/(s sqrt(Hz))",
        "assumption (not in the datasheet): a small MEMS unit's bias random walk (Kalibr's "
        "example IMU is of this order); drift grows like sqrt(t)",
        ge=0,
    )
    gyro_noise_density_dps_per_rtHz: float = spec(
        "deg/s/sqrt(Hz)", "BMI088 datasheet, gyroscope rate noise density (typical)", ge=0
    )
    gyro_bias_dps: float = spec(
        "deg/s", "BMI088 datasheet zero-rate offset (typical); 1-sigma of the initial bias", ge=0
    )
    gyro_bias_walk_dps_per_s_rtHz: float = spec(
        "deg/s/(s sqrt(Hz))", "assumption (not in the datasheet), as the accelerometer's", ge=0
    )
    accel_range_g: float = spec(
        "g (9.80665 m/s^2)", "BMI088 accelerometer's largest range, +-24 g; readings clip", gt=0
    )
    gyro_range_dps: float = spec(
        "deg/s", "BMI088 gyroscope's largest range, +-2000 deg/s; readings clip", gt=0
    )


@dataclass(frozen=True)
class EncoderConfig:
    """An absolute encoder on each hinge: the deployment angle theta, quantized."""

    resolution_deg: float = spec(
        "deg", "a 14-bit magnetic absolute encoder (e.g. AS5047P): 360 / 16384", gt=0
    )
    noise_deg: float = spec(
        "deg", "assumption: 1-sigma noise before quantization, about one count", ge=0
    )


@dataclass(frozen=True)
class LatchSwitchConfig:
    """A switch on each latch: closed while the wing is within travel_deg of aligned (180 deg)."""

    travel_deg: float = spec(
        "deg", "assumption: a microswitch actuated over the last degrees before aligned", gt=0
    )


@dataclass(frozen=True)
class PressureConfig:
    """Static and dynamic (pitot) pressure at A from the atmosphere model and the airspeed."""

    static_noise_Pa: float = spec(
        "Pa", "assumption: a Mars-range barometer (0-1200 Pa) of 0.05 % full-scale noise", ge=0
    )
    dynamic_noise_Pa: float = spec(
        "Pa", "assumption: a low-range differential sensor, about 1 % of q at 65 m/s", ge=0
    )


@dataclass(frozen=True)
class SensorsConfig:
    """The flight software's sensors (docs/fsil.md, "Sensors"), sampled at rate_hz from t = 0."""

    rate_hz: float = spec(
        "Hz",
        "sample rate of every sensor (and the graph's sensor topics); issue #11: >= 200 Hz; at "
        "most 2000 Hz, the BMI088's highest output data rate (a faster loop samples nothing new "
        "and costs a flight-loop step per sample)",
        gt=0,
        le=MAX_SENSOR_RATE_HZ,
    )
    seed: int = spec(
        "-", "seeds the sensor noise and the actuator jitter (independent streams)", ge=0
    )
    imu: ImuConfig
    encoder: EncoderConfig
    latch_switch: LatchSwitchConfig
    pressure: PressureConfig


@dataclass(frozen=True)
class ActuatorsConfig:
    """The release actuators (pin pullers): the delay from a command to the hinge's release."""

    latency_s: float = spec(
        "s",
        f"assumption: 0, the paper's instantaneous release at T_SL / T_SR; at most 30 s: "
        f"{RUN_SECONDS}",
        ge=0,
        le=MAX_DELAY_S,
    )
    jitter_s: float = spec(
        "s",
        f"assumption: 0; each release is late by a further uniform draw in [0, jitter_s]; at "
        f"most 30 s: {RUN_SECONDS}",
        ge=0,
        le=MAX_DELAY_S,
    )


@dataclass(frozen=True)
class ReleaseFaultConfig:
    """A fault of one wing's release: late (by late_s), stuck (never releases) or weak_spring (its
    deployment torque is spring_fraction of T_deploy)."""

    kind: str = spec("-", "none, late, stuck or weak_spring", options=RELEASE_FAULTS)
    late_s: float = spec(
        "s",
        f"kind late: the extra delay of the release; at most 30 s: {RUN_SECONDS}",
        ge=0,
        le=MAX_DELAY_S,
    )
    spring_fraction: float = spec(
        "-", "kind weak_spring: the fraction of T_deploy the spring gives", gt=0, le=1
    )


@dataclass(frozen=True)
class SensorFaultConfig:
    """A fault of one sensor channel while it is active: dropout (invalid, NaN), stuck (the last
    value before it began held, reported valid), bias_step (bias added), intermittent (each
    sample dropped with a probability, from its own seeded stream) or saturate (the gyro clipped
    at a limit). Active over [t_start_s, t_end_s) (trigger time), from delay_s after an event of
    the run for duration_s (an event trigger), or while an angular rate of A exceeds a threshold
    (trigger condition)."""

    kind: str = spec(
        "-", "none, dropout, stuck, bias_step, intermittent or saturate", options=SENSOR_FAULTS
    )
    channel: str = spec("-", "the faulty channel", options=SENSOR_CHANNELS)
    t_start_s: float = spec("s", "trigger time: the fault begins", ge=0)
    t_end_s: float = spec("s", "trigger time: the fault ends (exclusive)", ge=0)
    bias: float = spec(
        "channel's unit",
        "kind bias_step: added; imu: rad/s on each gyro axis and m/s^2 on each accelerometer "
        "axis, encoder: rad, pressure: Pa on both; not for a latch switch",
    )
    # added after stores were made: each with its default (spec)
    trigger: str = spec(
        "-",
        "what makes it active: time (the window below), an event of the run (the wing's release "
        "command, release or lock) or condition (an angular rate above a threshold)",
        default="time",
        options=FAULT_TRIGGERS,
    )
    delay_s: float = spec(
        "s", f"an event trigger: from the event to the fault's start; at most 30 s: {RUN_SECONDS}",
        default=0.0, ge=0, le=MAX_DELAY_S,
    )  # fmt: skip
    duration_s: float = spec(
        "s", f"an event trigger: how long it lasts (60: the rest of the run): {RUN_SECONDS}",
        default=60.0, gt=0, le=MAX_RUN_S,
    )  # fmt: skip
    condition_signal: str = spec(
        "-", "trigger condition: the truth angular rate of A compared (p roll, q pitch, r yaw)",
        default="p", options=FAULT_CONDITION_SIGNALS,
    )  # fmt: skip
    condition_above_dps: float = spec(
        "deg/s", "trigger condition: active while |rate| exceeds this", default=0.0, ge=0
    )
    probability: float = spec(
        "-",
        "kind intermittent: the chance that an active sample is dropped",
        default=0.0,
        ge=0,
        le=1,
    )
    limit_dps: float = spec(
        "deg/s",
        "kind saturate (imu): each gyro axis reads at most this in magnitude",
        default=2000.0,
        gt=0,
    )


@dataclass(frozen=True)
class FaultsConfig:
    """Injected faults (docs/fsil.md, "Actuator and faults"); all off by default."""

    release_right: ReleaseFaultConfig
    release_left: ReleaseFaultConfig
    both_at_once: bool = spec("-", "one release command frees both hinges")
    sensor: SensorFaultConfig


@dataclass(frozen=True)
class ClosedLoopConfig:
    """The closed-loop release policy (docs/fsil.md, "Sequencer interface"): the left wing at
    deployment.T_SL; the right wing margin_s after the left encoder reads trigger_angle_deg (the
    left latch switch closing counts too); from T_SL + timeout_s, at once if the sequencer is
    blind to the left wing (fallback sensed) or whatever the sensors say (fallback timeout)."""

    trigger_angle_deg: float = spec(
        "deg",
        "assumption: the left wing is far enough out (150 deg: about 0.7 s into the nominal "
        "deployment) for the right wing to follow without meeting it",
        gt=0,
        le=180,
    )
    margin_s: float = spec(
        "s",
        f"assumption: a short wait after the trigger; at most 30 s: {RUN_SECONDS}",
        ge=0,
        le=MAX_DELAY_S,
    )
    timeout_s: float = spec(
        "s",
        f"the fallback's time: from T_SL + timeout_s (1.0: the paper's T_SR); at most 30 s: "
        f"{RUN_SECONDS}",
        gt=0,
        le=MAX_DELAY_S,
    )
    fallback: str = spec(
        "-",
        "assumption: sensed (past the timeout the right wing goes only when the left one cannot "
        "be seen: no valid left encoder or latch switch reading; a left wing seen short of the "
        "trigger, held by the air, is waited for, never released into) | timeout (at the "
        "timeout whatever the sensors say: the fixed delay's blindness, for comparison)",
        options=CLOSED_LOOP_FALLBACKS,
    )
    debounce_samples: int = spec(
        "samples", "the trigger must hold on this many consecutive samples", ge=1
    )


@dataclass(frozen=True)
class FlightSoftwareConfig:
    """The release sequencer the offline loop (and the graph) runs."""

    sequencer: str = spec(
        "-",
        "fixed (the releases at T_SL, T_SR), closed_loop (the sensor policy below) or "
        "module:Class (a sim_core.sequencers.Sequencer of one's own)",
    )
    closed_loop: ClosedLoopConfig
    max_time_s: float = spec(
        "s",
        "a run whose sequencer has not commanded both wings ends here (after the last command "
        f"it ends simulation.duration_after_last_release_s later); at most 60 s: {RUN_SECONDS}",
        gt=0,
        le=MAX_RUN_S,
    )
    params: dict[str, Any] = spec(
        "-",
        "free keys for the sequencer, passed to its reset as its params (typed and checked by "
        "its Params dataclass when it declares one: sim_core.sequencers); part of the "
        "configuration hash, so a parameter value is a configuration, not a subclass",
        default_factory=dict,
    )


@dataclass(frozen=True)
class Config:
    """The whole model configuration (see ``data/defaults.yaml`` for the default values)."""

    bodies: BodiesConfig
    geometry: GeometryConfig
    hinges: HingesConfig
    tail: TailConfig
    aero: AeroConfig
    atmosphere: AtmosphereConfig
    gravity: GravityConfig
    initial: InitialConfig
    gust: GustConfig
    deployment: DeploymentConfig
    limits: LimitsConfig
    evaluation: EvaluationConfig
    simulation: SimulationConfig
    integrator: IntegratorConfig
    output: OutputConfig
    dispersions: DispersionsConfig
    robustness: RobustnessConfig
    sensors: SensorsConfig
    actuators: ActuatorsConfig
    faults: FaultsConfig
    flight_software: FlightSoftwareConfig
    source_dir: str = field(default="", compare=False)  # where relative data paths resolve

    def step(self, dispersion: str) -> float:
        """The finite-difference step of a dispersion (its key's unit): step_sigma x sigma."""
        return self.robustness.step_sigma * getattr(self.dispersions, dispersion).sigma

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (the YAML shape), without ``source_dir``."""
        d = dataclasses.asdict(self)
        d.pop("source_dir")
        return d

    def replace(self, **overrides: Any) -> Config:
        """A copy with dotted-key overrides, e.g. ``replace(**{"deployment.F": 0.5})``: each
        replaced value checked against its declaration, then the cross-field rules, as
        :func:`from_dict` would check the whole tree (the same ConfigError naming the key).

        A config that :func:`from_dict` validated keeps its other values as they are: only the
        sections on the path to a replaced key are rebuilt (the rest is shared, immutable). A
        config made otherwise, or a whole section replaced, is rebuilt from its tree."""
        rebuild = any(_is_section(k) or _in_free_mapping(k) for k in overrides)
        if not self.__dict__.get(_VALIDATED) or rebuild:
            return _rebuilt(self, overrides)
        return _replaced(self, overrides) if overrides else self

    def table_path(self) -> Path:
        """Resolved path of the aerodynamic table file."""
        p = Path(self.aero.table_file)
        if p.is_absolute():
            return p
        if self.source_dir and (Path(self.source_dir) / p).exists():
            return Path(self.source_dir) / p
        return _shipped_data() / p


@functools.cache
def _shipped_data() -> Path:
    """The folder of the shipped data files (``sim_core/data``)."""
    return Path(str(resources.files("sim_core") / "data"))


def config_hash(cfg: Config) -> str:
    """A short hash of the effective configuration: every value of the tree, with the aerodynamic
    table taken by its contents (so the same table reached by another path hashes the same).

    Nodes of the ROS graph report it to show they run the one configuration they were given.
    """
    tree = cfg.to_dict()
    tree["aero"]["table_file"] = hashlib.sha256(cfg.table_path().read_bytes()).hexdigest()
    return hashlib.sha256(json.dumps(tree, sort_keys=True).encode()).hexdigest()[:16]


def resolved_yaml(cfg: Config) -> str:
    """The whole configuration as a YAML file any node can load on its own: every key, and the
    aerodynamic table by absolute path unless it is the shipped one."""
    tree = cfg.to_dict()
    shipped = _shipped_data() / cfg.aero.table_file
    if cfg.table_path() != shipped:
        tree["aero"]["table_file"] = str(cfg.table_path().resolve())
    return dump_yaml(tree, sort_keys=False)


def dump_yaml(tree: Any, **kw: Any) -> str:
    """YAML text that :func:`load_yaml` reads back as ``tree``: PyYAML's safe dump, except that a
    string YamlLoader would read as a float (``"1e9"``) is quoted."""
    return yaml.dump(tree, Dumper=YamlDumper, **kw)


def default_yaml_text() -> str:
    return (resources.files("sim_core") / "data" / "defaults.yaml").read_text()


# ---- YAML: the one loader of config files, --set values, scenario and suite files ---------------
class YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a number with an exponent and no decimal point (``1e9``,
    ``-2E-8``) or an unsigned exponent (``1.0e6``) is a float, as in YAML 1.2 (PyYAML's YAML 1.1
    resolver leaves both strings, and a config key would then refuse them as text)."""


_FLOAT_TAG = "tag:yaml.org,2002:float"


class YamlDumper(yaml.SafeDumper):
    """PyYAML's safe dumper with YamlLoader's float resolver: a string that would load as a
    float is written quoted, so a dumped tree loads back equal (the nodes hash what fsil did)."""


for _cls in (YamlLoader, YamlDumper):
    _cls.yaml_implicit_resolvers = {
        first: [r for r in resolvers if r[0] != _FLOAT_TAG]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
_FLOAT_RE = re.compile(
    r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
    re.X,
)
for _cls in (YamlLoader, YamlDumper):
    _cls.add_implicit_resolver(_FLOAT_TAG, _FLOAT_RE, list("-+0123456789."))


# A YAML document's size once its aliases are expanded, in nodes (scalars, sequences, mappings):
# the largest shipped input (the example suite) has about 2 000, a suite of the 1000 cases a matrix
# may make about 200 000 at most; an alias bomb (a few hundred bytes that expand to billions of
# nodes) is refused before it is built, as every later step (merging, hashing, dumping) would walk
# the expanded tree.
YAML_MAX_NODES = 1_000_000


class YamlTooLarge(yaml.YAMLError):
    """A YAML document whose expanded size is above YAML_MAX_NODES (or that refers to itself)."""


def _expanded_nodes(root: yaml.Node, limit: int) -> int:
    """The number of nodes of ``root`` with every alias expanded (an alias counts its whole
    target again), computed once per distinct node; YamlTooLarge above ``limit``."""
    sizes: dict[int, int] = {}
    done = object()

    def size(node: yaml.Node, depth: int) -> int:
        key = id(node)
        got = sizes.get(key)
        if got is not None:
            if got is done:  # reached again while its own size is being counted: a cycle
                raise YamlTooLarge("the document refers to itself (a recursive alias)")
            return got
        if depth > 1000:
            raise YamlTooLarge("nested more than 1000 levels deep")
        sizes[key] = done
        n = 1
        if isinstance(node, yaml.SequenceNode):
            n += sum(size(c, depth + 1) for c in node.value)
        elif isinstance(node, yaml.MappingNode):
            n += sum(size(k, depth + 1) + size(v, depth + 1) for k, v in node.value)
        if n > limit:
            raise YamlTooLarge(f"it expands to more than {limit} nodes (aliases expanded)")
        sizes[key] = n
        return n

    return size(root, 0)


def load_yaml(text: str, max_nodes: int = YAML_MAX_NODES) -> Any:
    """A YAML document read with :class:`YamlLoader` (``1e9`` is a float); YamlTooLarge when it
    would expand to more than ``max_nodes`` nodes (checked on the composed document, before
    anything is built)."""
    loader = YamlLoader(text)  # a SafeLoader: builds no objects
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_nodes(node, max_nodes)
        return loader.construct_document(node)
    finally:
        loader.dispose()


# The largest file each kind of input may be, in bytes, and why (a regular file only: a FIFO, a
# device such as /dev/zero or a directory is refused before it is opened for reading)
INPUT_MAX_BYTES = {
    "config": 1 << 20,  # 1 MiB: the shipped defaults are 12 kB; a partial tree is smaller
    "scenario": 1 << 20,  # 1 MiB: one scenario is a few hundred bytes
    "suite": 16 << 20,  # 16 MiB: the example suite is 6 kB; 1000 written-out cases, under 2 MB
    "table": 16 << 20,  # 16 MiB: the shipped aerodynamic table (0.01 deg steps) is 300 kB
    "cache": 16 << 20,  # 16 MiB: lastfailed.json lists names only
}


def read_input_text(path: str | Path, what: str, kind: str) -> str:
    """The UTF-8 text of an input file, bounded: a ConfigError naming ``what`` (the input the file
    was given as) and the file when it is missing, not a regular file (a FIFO, a device, a
    directory: refused without reading), larger than INPUT_MAX_BYTES[kind] (said with its
    reason) or not UTF-8."""
    limit = INPUT_MAX_BYTES[kind]
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read '{path}': {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind_text = (
            "a directory"
            if stat.S_ISDIR(st.st_mode)
            else "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a device"
            if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "not a regular file"
        )
        raise ConfigError(f"{what}: '{path}' is {kind_text}, not a regular file")
    too_big = ConfigError(
        f"{what}: '{path}' is larger than {limit >> 20} MiB, the most a {kind} file may be "
        "(sim_core.config.INPUT_MAX_BYTES)"
    )
    if st.st_size > limit:
        raise too_big
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)  # a file that grew since stat is bounded too
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read '{path}': {exc.strerror or exc}") from None
    if len(data) > limit:
        raise too_big
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{what}: '{path}' is not UTF-8 text (byte {exc.start}: {exc.reason})"
        ) from None


def read_yaml_file(path: str | Path, what: str, kind: str = "config") -> Any:
    """The YAML document of the file at ``path`` (:func:`load_yaml`), read with
    :func:`read_input_text`. A file that cannot be read, is not a regular file, is too large,
    is not UTF-8 text, is not valid YAML or expands too far is a ConfigError naming ``what``,
    the input the file was given as (``--config``, ``--scenario``, ``suite file``), and the
    file."""
    text = read_input_text(path, what, kind)
    try:
        return load_yaml(text)
    except YamlTooLarge as exc:
        raise ConfigError(f"{what}: '{path}' is refused: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{what}: '{path}' is not valid YAML: {exc}") from None


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        inside = _in_free_mapping(".".join(parts[: i + 1]))
        if inside and isinstance(node, dict) and not isinstance(node.get(part), dict):
            node[part] = {}  # a free mapping takes any key, nested ones too
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"unknown config key '{'.'.join(parts[: i + 1])}' (in --set {key})")
        node = node[part]
    free = _in_free_mapping(".".join(parts[:-1])) and len(parts) > 1
    if not isinstance(node, dict) or (parts[-1] not in node and not free):
        raise ConfigError(f"unknown config key '{key}'")
    node[parts[-1]] = value


def parse_set(items: list[str]) -> dict[str, Any]:
    """Parse ``section.key=value`` strings; values are read as YAML scalars or lists."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set needs section.key=value, got '{item}'")
        key, text = item.split("=", 1)
        key = key.strip()
        try:
            value = load_yaml(text) if text.strip() else text
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot parse value '{text}': {exc}") from None
        out[key] = value
    return out


def _merge(base: dict[str, Any], over: dict[str, Any], path: str = "") -> dict[str, Any]:
    """Deep-merge ``over`` into a copy of ``base``; keys not in base are errors."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        dotted = f"{path}{key}"
        if key not in out and not _in_free_mapping(path.rstrip(".")):
            raise ConfigError(f"unknown config key '{dotted}'")
        if dotted in FREE_MAPPINGS:
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}' must be a mapping, got {value!r}")
            out[key] = {**out[key], **copy.deepcopy(value)}  # its keys are free
        elif isinstance(out.get(key), dict):
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}' must be a mapping, got {value!r}")
            out[key] = _merge(out[key], value, dotted + ".")
        else:
            out[key] = value
    return out


def convert_value(tp: Any, value: Any, key: str) -> Any:
    """``value`` as the type ``tp`` (float, int, bool, str, list[...], dict), the one conversion
    of the configuration's keys; ConfigError naming ``key``."""
    return _convert(tp, value, key)


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"config key '{key}' must be a mapping, got {value!r}")
        return _build(tp, value, key + ".")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{key}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"config key '{key}' must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{key}' must be a string, got {value!r}")
        return value
    if origin is dict:  # a free mapping (FREE_MAPPINGS): string keys, plain YAML values
        if not isinstance(value, dict):
            raise ConfigError(f"config key '{key}' must be a mapping, got {value!r}")
        return {k: _plain(v, f"{key}.{k}") for k, v in value.items() if _word_key(k, key)}
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"config key '{key}' must be a list, got {value!r}")
        return [_convert(item_tp, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"unsupported union type for {key}")
    raise TypeError(f"unsupported config type {tp!r} for {key}")


def _word_key(k: Any, key: str) -> bool:
    if not isinstance(k, str) or not k or "." in k:
        raise ConfigError(f"config key '{key}': its keys are names without dots, got {k!r}")
    return True


def _plain(v: Any, key: str) -> Any:
    """A free mapping's value: YAML's plain data (None, bool, int, finite float, str, and lists
    and mappings of them), copied."""
    if v is None or isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError(f"config key '{key}' must be finite, got {v!r}")
        return v
    if isinstance(v, list):
        return [_plain(x, f"{key}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, dict):
        return {k: _plain(x, f"{key}.{k}") for k, x in v.items() if _word_key(k, key)}
    raise ConfigError(f"config key '{key}' must be plain YAML data, got {v!r}")


def _in_free_mapping(key: str) -> bool:
    """Whether a dotted key names a free mapping (FREE_MAPPINGS) or lies inside one."""
    return any(key == m or key.startswith(m + ".") for m in FREE_MAPPINGS)


class _Declared(typing.NamedTuple):
    """One field of a section as declared: the field, its resolved type, whether it is a section
    (a dataclass) itself."""

    field: dataclasses.Field
    type: Any
    section: bool


@functools.cache
def _declared(cls: Any) -> dict[str, _Declared]:
    """The fields of a section by name (``source_dir`` aside), their types resolved once: the
    declarations do not change while the program runs."""
    hints = typing.get_type_hints(cls)
    return {
        f.name: _Declared(f, hints[f.name], dataclasses.is_dataclass(hints[f.name]))
        for f in dataclasses.fields(cls)
        if f.name != "source_dir"
    }


def _checked(d: _Declared, value: Any, key: str) -> Any:
    """``value`` converted to the declared type of the field ``d`` and checked against its
    declaration (a section: built and checked key by key); ConfigError naming ``key``."""
    value = _convert(d.type, value, key)
    if not d.section:
        what = _declaration(d.field, key).violation(value)
        if what is not None:
            raise ConfigError(f"config key '{key}' {what}, got {value!r}")
    return value


def _build(cls: Any, data: dict[str, Any], path: str = "") -> Any:
    """Convert and check every key of one section against its declaration."""
    fields = _declared(cls)
    for key in data:
        if key not in fields:
            raise ConfigError(f"unknown config key '{path}{key}'")
    kwargs = {}
    for name, d in fields.items():
        if name not in data:
            f = d.field
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
                continue
            raise ConfigError(f"missing config key '{path}{name}'")
        kwargs[name] = _checked(d, data[name], path + name)
    return cls(**kwargs)


# ---- replacing keys of a validated config -------------------------------------------------------
# from_dict marks the configs it validated (an instance attribute, not a field: equality, the
# tree and the hash ignore it); Config.replace rebuilds only the path to each replaced key of a
# marked one. A config made any other way (its constructor, dataclasses.replace) is not marked.
_VALIDATED = "_validated"


@functools.cache
def _key_path(key: str) -> tuple[tuple[int, _Declared], ...]:
    """The (index in its section, declaration) of each part of a dotted key, from Config down;
    an unknown key is the ConfigError :func:`_set_dotted` raises for it (not cached)."""
    parts = key.split(".")
    cls: Any = Config
    out = []
    for i, part in enumerate(parts):
        fields = _declared(cls) if cls is not None else {}
        if part not in fields:
            if i < len(parts) - 1:
                raise ConfigError(
                    f"unknown config key '{'.'.join(parts[: i + 1])}' (in --set {key})"
                )
            raise ConfigError(f"unknown config key '{key}'")
        d = fields[part]
        out.append((list(fields).index(part), d))
        cls = d.type if d.section else None
    return tuple(out)


def _is_section(key: str) -> bool:
    """Whether a known dotted key names a whole section (an unknown key: False)."""
    try:
        return _key_path(key)[-1][1].section
    except ConfigError:
        return False


def _rebuilt(cfg: Config, overrides: dict[str, Any]) -> Config:
    """``cfg`` with dotted-key overrides, rebuilt and validated from its whole tree."""
    data = cfg.to_dict()
    for key, value in overrides.items():
        _set_dotted(data, key, value)
    return from_dict(data, cfg.source_dir)


def _replaced(cfg: Config, overrides: dict[str, Any]) -> Config:
    """A validated ``cfg`` with dotted leaf keys replaced: the keys looked up in the order given,
    each value checked in declaration order (the order in which from_dict meets them), the
    sections on their paths rebuilt, then every cross-field rule."""
    paths = {key: _key_path(key) for key in overrides}
    changes: dict[tuple[str, ...], Any] = {}
    for key in sorted(overrides, key=lambda k: [i for i, _ in paths[k]]):
        changes[tuple(key.split("."))] = _checked(paths[key][-1][1], overrides[key], key)
    new = _with_changes(cfg, changes)
    for rule in RULES:
        rule(new)
    object.__setattr__(new, _VALIDATED, True)
    return new


def _with_changes(node: Any, changes: dict[tuple[str, ...], Any]) -> Any:
    """A copy of the section ``node`` with the values at the given paths (relative to it)
    replaced; the sections off those paths are shared."""
    below: dict[str, dict[tuple[str, ...], Any]] = {}
    direct = {}
    for path, value in changes.items():
        if len(path) == 1:
            direct[path[0]] = value
        else:
            below.setdefault(path[0], {})[path[1:]] = value
    for name, sub in below.items():
        direct[name] = _with_changes(getattr(node, name), sub)
    new = object.__new__(type(node))  # a frozen dataclass: its fields are its __dict__
    new.__dict__.update(node.__dict__)
    new.__dict__.update(direct)
    new.__dict__.pop(_VALIDATED, None)
    return new


def _declaration(f: dataclasses.Field, key: str) -> Spec:
    if "spec" not in f.metadata:
        raise TypeError(f"config key '{key}' has no declaration (declare it with spec(...))")
    return f.metadata["spec"]


def _need(cond: bool, key: str, value: Any, what: str) -> None:
    if not cond:
        raise ConfigError(f"config key '{key}' {what}, got {value!r}")


# ---- cross-field rules: what no single key's bounds can say -----------------------------------------
def inertia_is_physical(cfg: Config) -> None:
    """Each body's `inertia_kgm2` is positive definite, and its principal moments satisfy the
    triangle inequality."""
    for name in ("A", "B", "C"):
        inertia = getattr(cfg.bodies, name).inertia_kgm2
        if _PHYSICAL_INERTIA.get(id(inertia)) is inertia:
            continue  # this very tensor was checked (a frozen section of floats)
        what = _inertia_violation(inertia)
        if what is not None:
            _need(False, f"bodies.{name}.inertia_kgm2", dataclasses.asdict(inertia), what)
        if len(_PHYSICAL_INERTIA) >= MAX_REMEMBERED_INERTIA:
            _PHYSICAL_INERTIA.clear()
        _PHYSICAL_INERTIA[id(inertia)] = inertia  # kept alive: its id names it


# The inertia tensors found physical, by id (a config derived by Config.replace shares its bodies,
# so its check is a lookup); a few base configurations per process.
_PHYSICAL_INERTIA: dict[int, InertiaConfig] = {}
MAX_REMEMBERED_INERTIA = 64


def _inertia_violation(inertia: InertiaConfig) -> str | None:
    """What an inertia tensor breaks (positive definiteness, the triangle inequality), or None."""
    eig = np.linalg.eigvalsh(inertia.matrix())
    if not eig.min() > 0:
        return f"must be positive definite (eigenvalues {np.round(eig, 6).tolist()})"
    e = np.sort(eig)
    if not e[0] + e[1] >= e[2] * (1 - 1e-9):
        return "violates the triangle inequality of principal moments"
    return None


def limits_are_ordered(cfg: Config) -> None:
    """`limits.load_factor_min` < `limits.load_factor_max`, and `limits.bending_min_Nm` <
    `limits.bending_max_Nm`."""
    lim = cfg.limits
    _need(
        lim.load_factor_min < lim.load_factor_max,
        "limits.load_factor_min",
        lim.load_factor_min,
        "must be below limits.load_factor_max",
    )
    _need(
        lim.bending_min_Nm < lim.bending_max_Nm,
        "limits.bending_min_Nm",
        lim.bending_min_Nm,
        "must be below limits.bending_max_Nm",
    )


def steps_are_ordered(cfg: Config) -> None:
    """`integrator.h_max_s` >= `integrator.h_min_s`, and `integrator.h_init_s` lies in
    [`h_min_s`, `h_max_s`]."""
    it = cfg.integrator
    _need(it.h_max_s >= it.h_min_s, "integrator.h_max_s", it.h_max_s, "must be >= h_min_s")
    _need(
        it.h_min_s <= it.h_init_s <= it.h_max_s,
        "integrator.h_init_s",
        it.h_init_s,
        "must lie in [h_min_s, h_max_s]",
    )


def dispersions_set_numeric_keys(cfg: Config) -> None:
    """Each `dispersions.*.key` names a numeric config key outside `dispersions` and
    `robustness`."""
    for name, disp in cfg.dispersions.items():
        try:  # a built config holds each key's declared type: a numeric key is a float one
            numeric = _key_path(disp.key)[-1][1].type is float
        except ConfigError:  # no such key
            numeric = False
        _need(
            numeric and not disp.key.startswith(("dispersions", "robustness")),
            f"dispersions.{name}.key",
            disp.key,
            "must name a numeric config key",
        )


def table_file_exists(cfg: Config) -> None:
    """`aero.table_file` names a file: an absolute path, one beside the `--config` file, or a
    shipped table."""
    p = cfg.table_path()
    if p.exists() and not p.is_file():
        raise ConfigError(
            f"config key 'aero.table_file': '{cfg.aero.table_file}' is not a regular file"
        )
    if not p.is_file():
        raise ConfigError(f"config key 'aero.table_file': no such file '{cfg.aero.table_file}'")


def sequencer_is_named(cfg: Config) -> None:
    """`flight_software.sequencer` is `fixed`, `closed_loop` or `module:Class`."""
    name = cfg.flight_software.sequencer
    _need(
        name in SEQUENCER_NAMES or re.match(SEQUENCER_PATTERN, name) is not None,
        "flight_software.sequencer",
        name,
        "must be fixed, closed_loop or module:Class",
    )


def sensor_fault_is_meaningful(cfg: Config) -> None:
    """`faults.sensor.t_end_s` >= `t_start_s`, a latch switch has no `bias_step`, and only the
    imu saturates."""
    f = cfg.faults.sensor
    _need(f.t_end_s >= f.t_start_s, "faults.sensor.t_end_s", f.t_end_s, "must be >= t_start_s")
    _need(
        not (f.kind == "bias_step" and f.channel.startswith("latch")),
        "faults.sensor.kind",
        f.kind,
        f"does not apply to channel {f.channel} (a switch has no bias)",
    )
    _need(
        not (f.kind == "saturate" and f.channel != "imu"),
        "faults.sensor.kind",
        f.kind,
        f"applies to channel imu only (its gyro), not {f.channel}",
    )


def output_interval_is_meaningful(cfg: Config) -> None:
    """`output.dt_s` is 0 (every step) or at least 1e-4 s: a finer series samples nothing the
    integrator resolves and writes millions of rows per second of flight."""
    dt = cfg.output.dt_s
    _need(
        dt == 0 or dt >= MIN_OUTPUT_DT_S,
        "output.dt_s",
        dt,
        f"must be 0 (every step) or >= {MIN_OUTPUT_DT_S:g} s",
    )


RULES: tuple[Callable[[Config], None], ...] = (
    inertia_is_physical,
    limits_are_ordered,
    steps_are_ordered,
    dispersions_set_numeric_keys,
    table_file_exists,
    sequencer_is_named,
    sensor_fault_is_meaningful,
    output_interval_is_meaningful,
)


def from_dict(data: dict[str, Any], source_dir: str = "") -> Config:
    """Build and validate a Config from a complete nested dict: every key against its declaration,
    then the cross-field rules."""
    cfg = dataclasses.replace(_build(Config, data), source_dir=source_dir)
    for rule in RULES:
        rule(cfg)
    object.__setattr__(cfg, _VALIDATED, True)
    return cfg


# ---- presets: named configurations shipped beside the defaults -------------------------------------
PRESET_HELP = "a shipped named configuration under --config (mars-deploy presets lists them)"


def add_layer_args(
    parser: argparse.ArgumentParser,
    config_help: str = "YAML file overriding the shipped defaults",
    set_help: str = "override one config value (repeatable), e.g. --set gust.speed_mps=0",
    preset_help: str = PRESET_HELP,
) -> None:
    """The configuration layers of every command: ``--preset NAME``, ``--config FILE`` and the
    repeatable ``--set SECTION.KEY=VALUE`` (into ``overrides``), laid in that order over the
    shipped defaults (sim_core.scenario.run_config, a scenario between --config and --set)."""
    parser.add_argument("--preset", metavar="NAME", help=preset_help)
    parser.add_argument("--config", metavar="FILE", help=config_help)
    parser.add_argument(
        "--set",
        dest="overrides",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        help=set_help,
    )


def presets() -> dict[str, Path]:
    """The shipped presets by name (``sim_core/data/presets/NAME.yaml``): partial trees, each a
    named model, laid over the defaults by ``--preset NAME`` (or taken by ``--config FILE``)."""
    return {p.stem: p for p in sorted((_shipped_data() / "presets").glob("*.yaml"))}


def preset_summary(name: str) -> str:
    """A preset's one-line description: its file's first comment line."""
    for line in presets()[name].read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def _preset_tree(name: str) -> dict[str, Any]:
    found = presets()
    if name not in found:
        have = ", ".join(found) or "none"
        raise ConfigError(f"--preset: no preset named '{name}' (presets: {have})")
    tree = read_yaml_file(found[name], "--preset")
    if not isinstance(tree, dict):
        raise ConfigError(f"--preset: '{found[name]}' must hold a mapping at top level")
    return tree


def load_config(
    path: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    preset: str | None = None,
) -> Config:
    """Defaults, then the preset (a shipped named configuration), then the YAML file at ``path``
    (a partial tree), then dotted ``overrides``."""
    data = load_yaml(default_yaml_text())
    if preset is not None:
        data = _merge(data, _preset_tree(preset))
    source_dir = ""
    if path is not None:
        p = Path(path)
        user = read_yaml_file(p, "--config") or {}
        if not isinstance(user, dict):
            raise ConfigError(f"--config: '{path}' must hold a mapping at top level")
        data = _merge(data, user)
        source_dir = str(p.resolve().parent)
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value)
    return from_dict(data, source_dir)


# ---- the reference page (docs/configuration.md), generated from the declarations ----------------
def declared_keys(cls: Any = Config, path: str = "") -> Iterator[tuple[str, Any, Spec | None]]:
    """(dotted key, type, declaration or None) of every leaf key, in declaration order."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name == "source_dir":
            continue
        if dataclasses.is_dataclass(hints[f.name]):
            yield from declared_keys(hints[f.name], f"{path}{f.name}.")
        else:
            yield f"{path}{f.name}", hints[f.name], f.metadata.get("spec")


# the keys whose value is a free mapping (a dict field: its keys are the user's, not declared)
FREE_MAPPINGS = tuple(k for k, tp, _ in declared_keys() if typing.get_origin(tp) is dict)


@functools.cache
def unit_of(key: str) -> str:
    """The declared unit of a dotted config key ("-" for none, "" for an undeclared key)."""
    for k, _, spec_ in declared_keys():
        if k == key:
            return spec_.unit if spec_ is not None else ""
    return ""


def _sections(cls: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            yield f"{path}{f.name}", hints[f.name]
            yield from _sections(hints[f.name], f"{path}{f.name}.")


def _doc(obj: Any) -> str:
    return " ".join(inspect.cleandoc(obj.__doc__ or "").split())


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"`{value}`"
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def reference_markdown() -> str:
    """Every config key (default from data/defaults.yaml, unit, bounds or options, reason) by
    section, then the cross-field rules: the body of docs/configuration.md's generated block."""
    defaults = load_yaml(default_yaml_text())
    out = []
    for name, cls in _sections(Config):
        if "." in name:
            continue
        out.append(f"### `{name}`\n\n{_doc(cls)}\n")
        seen: dict[Any, list[str]] = {}
        for sub, sub_cls in _sections(cls, name + "."):
            seen.setdefault(sub_cls, []).append(f"`{sub}`")
        out += [f"* {', '.join(paths)}: {_doc(c)}" for c, paths in seen.items()]
        out.append("" if seen else None)
        out.append("| key | default | unit | bounds or options | reason |\n|---|---|---|---|---|")
        for key, _, s in declared_keys(cls, name + "."):
            if s is None:
                raise TypeError(
                    f"config key '{key}' has no declaration (declare it with spec(...))"
                )
            value: Any = defaults
            for part in key.split("."):
                value = value[part]
            cells = [f"`{key}`", _show(value), s.unit, s.bounds() or "-", s.doc]
            out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        out.append("")
    out.append("### Cross-field rules\n")
    out += [f"* `{rule.__name__}`: {_doc(rule)}" for rule in RULES]
    return "\n".join(line for line in out if line is not None) + "\n"
