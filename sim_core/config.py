"""Configuration: typed, validated objects loaded from YAML (defaults shipped in ``data/``).

Every number of the model lives here; ``data/defaults.yaml`` says where each comes from. Loading
rejects an unknown key, a wrong type, a non-finite number or a physically impossible value with a
:class:`ConfigError` naming the dotted key, before anything runs.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class ConfigError(ValueError):
    """Bad configuration or input; the message names the offending key and value."""


# the named options of the model (each value's physics: data/defaults.yaml and docs/model.md)
LOCK_MODELS = ("latch", "kinematic", "linear_stop")
ABSORBER_LAWS = ("progressive_damper", "none")
GUST_MODELS = ("steady", "one_minus_cos", "ramp_hold")
GUST_AXES = ("inertial", "body")
SIDESLIP_RULES = ("crossflow", "isotropic")
LOAD_FACTORS = ("aero_normal", "aero_lift", "accelerometer")


@dataclass(frozen=True)
class Inertia:
    """Inertia tensor about the body's CG in its body axes (X fwd, Y right, Z down), kg m^2."""

    xx: float
    yy: float
    zz: float
    xy: float = 0.0
    xz: float = 0.0
    yz: float = 0.0

    def matrix(self) -> np.ndarray:
        """The 3x3 tensor; off-diagonal entries are the tensor elements as given."""
        return np.array(
            [[self.xx, self.xy, self.xz], [self.xy, self.yy, self.yz], [self.xz, self.yz, self.zz]]
        )


@dataclass(frozen=True)
class Body:
    mass_kg: float
    cg_m: list[float]
    inertia_kgm2: Inertia


@dataclass(frozen=True)
class Bodies:
    A: Body
    B: Body
    C: Body


@dataclass(frozen=True)
class Geometry:
    chord_m: float
    span_centre_m: float
    span_outer_m: float
    plate_thickness_m: float


@dataclass(frozen=True)
class Stop:
    stiffness_Nm_per_rad: float
    damping_ratio: float
    damping_ramp_deg: float


@dataclass(frozen=True)
class Seat:
    stiffness_Nm_per_rad: float
    damping_ratio: float


@dataclass(frozen=True)
class Absorber:
    """Arrival absorber: a progressive rotary damper over the end of the stroke."""

    law: str  # "progressive_damper" or "none"
    stroke_deg: float  # engaged over the last stroke_deg before aligned
    c_max_Nms_per_rad: float  # coefficient at full engagement
    exponent: float  # c = c_max x^p over the engagement x in [0, 1]


@dataclass(frozen=True)
class Latch:
    """The latch that engages at aligned and holds the wing with structural stiffness."""

    stiffness_Nm_per_rad: float
    damping_ratio: float
    damping_ramp_deg: float


@dataclass(frozen=True)
class Lock:
    model: str  # "latch", "kinematic" or "linear_stop"


@dataclass(frozen=True)
class Hinges:
    right_y_m: float
    right_z_m: float
    left_y_m: float
    left_z_m: float
    lock: Lock
    absorber: Absorber
    latch: Latch
    stop: Stop
    seat: Seat


@dataclass(frozen=True)
class HorizontalTail:
    area_m2: float
    chord_m: float
    x_m: float
    z_m: float
    incidence_deg: float


@dataclass(frozen=True)
class VerticalTail:
    area_m2: float
    chord_m: float
    x_m: float
    z_m: float


@dataclass(frozen=True)
class Tail:
    horizontal: HorizontalTail
    vertical: VerticalTail


@dataclass(frozen=True)
class Aero:
    enabled: bool
    table_file: str
    sideslip: str  # "crossflow" or "isotropic"
    spanwise_friction_cd: float
    fuselage_drag_area_m2: float
    C_L_W_max: float


@dataclass(frozen=True)
class Atmosphere:
    T_low_c0: float
    T_low_slope: float
    T_high_c0: float
    T_high_slope: float
    h_break_m: float
    p0_kPa: float
    p_decay_per_m: float
    gas_constant_kJ_per_kgK: float


@dataclass(frozen=True)
class Gravity:
    enabled: bool
    g0_mps2: float
    radius_m: float


@dataclass(frozen=True)
class Initial:
    height_m: float
    speed_mps: float
    pitch_deg: float


@dataclass(frozen=True)
class Gust:
    speed_mps: float  # amplitude U, m/s
    model: str  # "steady", "one_minus_cos" or "ramp_hold"
    gradient_m: float  # H, m of fall
    axis: str  # "inertial" or "body"


@dataclass(frozen=True)
class Deployment:
    F: float
    T_SR: float
    T_SL: float
    design_height_m: float
    design_speed_mps: float


@dataclass(frozen=True)
class Limits:
    load_factor_min: float
    load_factor_max: float
    hinge_moment_max_Nm: float
    bending_min_Nm: float
    bending_max_Nm: float


@dataclass(frozen=True)
class Evaluation:
    """Evaluation-only choices: a store is re-scored with other values without re-running."""

    load_factor: str  # "aero_normal", "aero_lift" or "accelerometer"


@dataclass(frozen=True)
class Simulation:
    duration_after_last_release_s: float
    contact_enabled: bool


@dataclass(frozen=True)
class Integrator:
    method: str
    rtol: float
    atol: float
    h_init_s: float
    h_min_s: float
    h_max_s: float


@dataclass(frozen=True)
class Output:
    dt_s: float


@dataclass(frozen=True)
class Dispersion:
    """One dispersive input: the config key it sets, its mean and standard deviation (in the
    key's unit). The finite-difference step is ``robustness.step_sigma`` times sigma."""

    key: str
    mean: float
    sigma: float


@dataclass(frozen=True)
class Dispersions:
    drop_speed: Dispersion
    gust: Dispersion
    pitch: Dispersion
    height: Dispersion

    def items(self) -> list[tuple[str, Dispersion]]:
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]


@dataclass(frozen=True)
class Robustness:
    difference: str
    step_sigma: float  # finite-difference step of Eq. (6), in standard deviations
    sigma_target: float


@dataclass(frozen=True)
class Config:
    """The whole model configuration (see ``data/defaults.yaml`` for sources and reasons)."""

    bodies: Bodies
    geometry: Geometry
    hinges: Hinges
    tail: Tail
    aero: Aero
    atmosphere: Atmosphere
    gravity: Gravity
    initial: Initial
    gust: Gust
    deployment: Deployment
    limits: Limits
    evaluation: Evaluation
    simulation: Simulation
    integrator: Integrator
    output: Output
    dispersions: Dispersions
    robustness: Robustness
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
        """A copy with dotted-key overrides, e.g. ``replace(**{"deployment.F": 0.5})``."""
        data = self.to_dict()
        for key, value in overrides.items():
            _set_dotted(data, key, value)
        return from_dict(data, self.source_dir)

    def table_path(self) -> Path:
        """Resolved path of the aerodynamic table file."""
        p = Path(self.aero.table_file)
        if p.is_absolute():
            return p
        if self.source_dir and (Path(self.source_dir) / p).exists():
            return Path(self.source_dir) / p
        return Path(str(resources.files("sim_core") / "data" / p))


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
    shipped = Path(str(resources.files("sim_core") / "data" / cfg.aero.table_file))
    if cfg.table_path() != shipped:
        tree["aero"]["table_file"] = str(cfg.table_path().resolve())
    return yaml.safe_dump(tree, sort_keys=False)


def default_yaml_text() -> str:
    return (resources.files("sim_core") / "data" / "defaults.yaml").read_text()


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"unknown config key '{'.'.join(parts[: i + 1])}' (in --set {key})")
        node = node[part]
    if not isinstance(node, dict) or parts[-1] not in node:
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
            value = yaml.safe_load(text) if text.strip() else text
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key}: cannot parse value '{text}': {exc}") from None
        if isinstance(value, str):
            try:  # YAML 1.1 reads "1e-8" (no dot) as a string; a number is meant
                value = float(value)
            except ValueError:
                pass
        out[key] = value
    return out


def _merge(base: dict[str, Any], over: dict[str, Any], path: str = "") -> dict[str, Any]:
    """Deep-merge ``over`` into a copy of ``base``; keys not in base are errors."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        dotted = f"{path}{key}"
        if key not in out:
            raise ConfigError(f"unknown config key '{dotted}'")
        if isinstance(out[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}' must be a mapping, got {value!r}")
            out[key] = _merge(out[key], value, dotted + ".")
        else:
            out[key] = value
    return out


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
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"config key '{key}' must be a list, got {value!r}")
        return [_convert(item_tp, v, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f"unsupported union type for {key}")
    raise TypeError(f"unsupported config type {tp!r} for {key}")


def _build(cls: Any, data: dict[str, Any], path: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source_dir"}
    for key in data:
        if key not in fields:
            raise ConfigError(f"unknown config key '{path}{key}'")
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is not dataclasses.MISSING:
                continue
            raise ConfigError(f"missing config key '{path}{name}'")
        kwargs[name] = _convert(hints[name], data[name], path + name)
    return cls(**kwargs)


def _check(cfg: Config) -> None:
    """Physical validity beyond types; raises ConfigError naming the key."""

    def need(cond: bool, key: str, value: Any, what: str) -> None:
        if not cond:
            raise ConfigError(f"config key '{key}' {what}, got {value!r}")

    for name in ("A", "B", "C"):
        body: Body = getattr(cfg.bodies, name)
        key = f"bodies.{name}"
        need(body.mass_kg > 0, key + ".mass_kg", body.mass_kg, "must be positive")
        need(len(body.cg_m) == 3, key + ".cg_m", body.cg_m, "must have 3 components")
        eig = np.linalg.eigvalsh(body.inertia_kgm2.matrix())
        need(
            bool(eig.min() > 0),
            key + ".inertia_kgm2",
            dataclasses.asdict(body.inertia_kgm2),
            f"must be positive definite (eigenvalues {np.round(eig, 6).tolist()})",
        )
        e = np.sort(eig)
        need(
            bool(e[0] + e[1] >= e[2] * (1 - 1e-9)),
            key + ".inertia_kgm2",
            dataclasses.asdict(body.inertia_kgm2),
            "violates the triangle inequality of principal moments",
        )
    g = cfg.geometry
    for k in ("chord_m", "span_centre_m", "span_outer_m", "plate_thickness_m"):
        need(getattr(g, k) > 0, f"geometry.{k}", getattr(g, k), "must be positive")
    s = cfg.hinges.stop
    need(
        s.stiffness_Nm_per_rad > 0,
        "hinges.stop.stiffness_Nm_per_rad",
        s.stiffness_Nm_per_rad,
        "must be positive",
    )
    need(s.damping_ratio >= 0, "hinges.stop.damping_ratio", s.damping_ratio, "must be >= 0")
    need(
        s.damping_ramp_deg >= 0, "hinges.stop.damping_ramp_deg", s.damping_ramp_deg, "must be >= 0"
    )
    h = cfg.hinges
    need(h.lock.model in LOCK_MODELS, "hinges.lock.model", h.lock.model,
         f"must be one of {', '.join(LOCK_MODELS)}")  # fmt: skip
    a = h.absorber
    need(a.law in ABSORBER_LAWS, "hinges.absorber.law", a.law,
         f"must be one of {', '.join(ABSORBER_LAWS)}")  # fmt: skip
    need(
        0 < a.stroke_deg <= 180, "hinges.absorber.stroke_deg", a.stroke_deg, "must lie in (0, 180]"
    )
    need(a.c_max_Nms_per_rad >= 0, "hinges.absorber.c_max_Nms_per_rad", a.c_max_Nms_per_rad,
         "must be >= 0")  # fmt: skip
    need(a.exponent >= 0, "hinges.absorber.exponent", a.exponent, "must be >= 0")
    la = h.latch
    need(la.stiffness_Nm_per_rad > 0, "hinges.latch.stiffness_Nm_per_rad", la.stiffness_Nm_per_rad,
         "must be positive")  # fmt: skip
    need(la.damping_ratio >= 0, "hinges.latch.damping_ratio", la.damping_ratio, "must be >= 0")
    need(la.damping_ramp_deg >= 0, "hinges.latch.damping_ramp_deg", la.damping_ramp_deg,
         "must be >= 0")  # fmt: skip
    st = cfg.hinges.seat
    need(
        st.stiffness_Nm_per_rad > 0,
        "hinges.seat.stiffness_Nm_per_rad",
        st.stiffness_Nm_per_rad,
        "must be positive",
    )
    need(st.damping_ratio >= 0, "hinges.seat.damping_ratio", st.damping_ratio, "must be >= 0")
    need(cfg.hinges.right_y_m > 0, "hinges.right_y_m", cfg.hinges.right_y_m, "must be > 0")
    need(cfg.hinges.left_y_m < 0, "hinges.left_y_m", cfg.hinges.left_y_m, "must be < 0")
    for part in ("horizontal", "vertical"):
        t = getattr(cfg.tail, part)
        need(t.area_m2 >= 0, f"tail.{part}.area_m2", t.area_m2, "must be >= 0")
        need(t.chord_m > 0, f"tail.{part}.chord_m", t.chord_m, "must be positive")
    need(
        cfg.aero.spanwise_friction_cd >= 0,
        "aero.spanwise_friction_cd",
        cfg.aero.spanwise_friction_cd,
        "must be >= 0",
    )
    need(
        cfg.aero.fuselage_drag_area_m2 >= 0,
        "aero.fuselage_drag_area_m2",
        cfg.aero.fuselage_drag_area_m2,
        "must be >= 0",
    )
    need(cfg.aero.C_L_W_max > 0, "aero.C_L_W_max", cfg.aero.C_L_W_max, "must be positive")
    need(cfg.aero.sideslip in SIDESLIP_RULES, "aero.sideslip", cfg.aero.sideslip,
         f"must be one of {', '.join(SIDESLIP_RULES)}")  # fmt: skip
    gu = cfg.gust
    need(
        gu.model in GUST_MODELS, "gust.model", gu.model, f"must be one of {', '.join(GUST_MODELS)}"
    )
    need(gu.gradient_m > 0, "gust.gradient_m", gu.gradient_m, "must be positive")
    need(gu.axis in GUST_AXES, "gust.axis", gu.axis, f"must be one of {', '.join(GUST_AXES)}")
    need(cfg.evaluation.load_factor in LOAD_FACTORS, "evaluation.load_factor",
         cfg.evaluation.load_factor, f"must be one of {', '.join(LOAD_FACTORS)}")  # fmt: skip
    need(cfg.gravity.g0_mps2 >= 0, "gravity.g0_mps2", cfg.gravity.g0_mps2, "must be >= 0")
    need(cfg.gravity.radius_m > 0, "gravity.radius_m", cfg.gravity.radius_m, "must be positive")
    need(
        cfg.atmosphere.gas_constant_kJ_per_kgK > 0,
        "atmosphere.gas_constant_kJ_per_kgK",
        cfg.atmosphere.gas_constant_kJ_per_kgK,
        "must be positive",
    )
    need(cfg.initial.height_m > 0, "initial.height_m", cfg.initial.height_m, "must be positive")
    need(cfg.initial.speed_mps >= 0, "initial.speed_mps", cfg.initial.speed_mps, "must be >= 0")
    need(
        abs(cfg.initial.pitch_deg) < 90,
        "initial.pitch_deg",
        cfg.initial.pitch_deg,
        "must lie in (-90, 90)",
    )
    d = cfg.deployment
    need(d.F >= 0, "deployment.F", d.F, "must be >= 0")
    need(d.T_SR >= 0, "deployment.T_SR", d.T_SR, "must be >= 0")
    need(d.T_SL >= 0, "deployment.T_SL", d.T_SL, "must be >= 0")
    need(d.design_height_m > 0, "deployment.design_height_m", d.design_height_m, "must be > 0")
    need(d.design_speed_mps > 0, "deployment.design_speed_mps", d.design_speed_mps, "must be > 0")
    lim = cfg.limits
    need(
        lim.load_factor_min < lim.load_factor_max,
        "limits.load_factor_min",
        lim.load_factor_min,
        "must be below limits.load_factor_max",
    )
    need(
        lim.bending_min_Nm < lim.bending_max_Nm,
        "limits.bending_min_Nm",
        lim.bending_min_Nm,
        "must be below limits.bending_max_Nm",
    )
    need(
        lim.hinge_moment_max_Nm > 0,
        "limits.hinge_moment_max_Nm",
        lim.hinge_moment_max_Nm,
        "must be positive",
    )
    need(
        cfg.simulation.duration_after_last_release_s > 0,
        "simulation.duration_after_last_release_s",
        cfg.simulation.duration_after_last_release_s,
        "must be positive",
    )
    it = cfg.integrator
    need(
        it.method in ("abm", "dop853"), "integrator.method", it.method, "must be 'abm' or 'dop853'"
    )
    need(it.rtol > 0, "integrator.rtol", it.rtol, "must be positive")
    need(it.atol > 0, "integrator.atol", it.atol, "must be positive")
    need(it.h_min_s > 0, "integrator.h_min_s", it.h_min_s, "must be positive")
    need(it.h_max_s >= it.h_min_s, "integrator.h_max_s", it.h_max_s, "must be >= h_min_s")
    need(
        it.h_min_s <= it.h_init_s <= it.h_max_s,
        "integrator.h_init_s",
        it.h_init_s,
        "must lie in [h_min_s, h_max_s]",
    )
    need(cfg.output.dt_s >= 0, "output.dt_s", cfg.output.dt_s, "must be >= 0")
    flat = cfg.to_dict()
    for name, disp in cfg.dispersions.items():
        key = f"dispersions.{name}"
        target: Any = flat
        for part in disp.key.split("."):
            target = target.get(part) if isinstance(target, dict) else None
        need(
            isinstance(target, float) and not disp.key.startswith(("dispersions", "robustness")),
            key + ".key",
            disp.key,
            "must name a numeric config key",
        )
        need(disp.sigma > 0, key + ".sigma", disp.sigma, "must be positive")
    need(
        cfg.robustness.difference in ("forward", "central"),
        "robustness.difference",
        cfg.robustness.difference,
        "must be 'forward' or 'central'",
    )
    need(cfg.robustness.step_sigma > 0, "robustness.step_sigma", cfg.robustness.step_sigma,
         "must be positive")  # fmt: skip
    need(
        cfg.robustness.sigma_target > 0,
        "robustness.sigma_target",
        cfg.robustness.sigma_target,
        "must be positive",
    )


def from_dict(data: dict[str, Any], source_dir: str = "") -> Config:
    """Build and validate a Config from a complete nested dict."""
    cfg = _build(Config, data)
    cfg = dataclasses.replace(cfg, source_dir=source_dir)
    _check(cfg)
    if not cfg.table_path().is_file():
        raise ConfigError(f"config key 'aero.table_file': no such file '{cfg.aero.table_file}'")
    return cfg


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> Config:
    """Defaults, then the YAML file at ``path`` (a partial tree), then dotted ``overrides``."""
    data = yaml.safe_load(default_yaml_text())
    source_dir = ""
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise ConfigError(f"--config: cannot read '{path}': {exc.strerror}") from None
        try:
            user = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"--config: '{path}' is not valid YAML: {exc}") from None
        if not isinstance(user, dict):
            raise ConfigError(f"--config: '{path}' must hold a mapping at top level")
        data = _merge(data, user)
        source_dir = str(p.resolve().parent)
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value)
    return from_dict(data, source_dir)
