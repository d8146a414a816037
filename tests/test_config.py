"""Declared configuration: every key is declared once (type, unit, bounds or options, reason), the
one validator enforces each declaration naming the key and the bound, the cross-field rules hold,
and the option codes of the kernels come from the declared tables (tests/test_docs.py checks that
docs/configuration.md is generated from the declarations)."""

import dataclasses
import math
import re
import typing

import pytest
import yaml

from sim_core import config as C
from sim_core import layout as L
from sim_core.cli import main
from sim_core.config import ConfigError, Spec, declared_keys, load_config
from sim_core.evaluation import LOAD_FACTOR_SERIES
from sim_core.model import build_model

DECLARED = {key: s for key, _, s in declared_keys()}
TYPES = {key: tp for key, tp, _ in declared_keys()}
DEFAULTS = yaml.safe_load(C.default_yaml_text())


def _leaves(tree: dict, path: str = "") -> list[str]:
    """The dotted leaf keys of a tree; a free mapping (FREE_MAPPINGS) is one leaf."""
    from sim_core.config import FREE_MAPPINGS

    out = []
    for k, v in tree.items():
        leaf = not isinstance(v, dict) or f"{path}{k}" in FREE_MAPPINGS
        out += [f"{path}{k}"] if leaf else _leaves(v, f"{path}{k}.")
    return out


def _default(key: str):
    value = DEFAULTS
    for part in key.split("."):
        value = value[part]
    return value


# ---- every key declared ---------------------------------------------------------------------------
def test_every_leaf_field_has_a_declaration_with_unit_and_reason():
    assert len(DECLARED) > 100
    for key, s in DECLARED.items():
        assert isinstance(s, Spec), f"{key}: no declaration (declare it with spec(...))"
        assert s.unit.strip(), f"{key}: no unit ('-' for none)"
        assert s.doc.strip() and "\n" not in s.doc, f"{key}: the reason is one line"


def test_declared_keys_are_the_keys_of_the_defaults():
    assert sorted(DECLARED) == sorted(_leaves(DEFAULTS))


def test_a_field_without_declaration_is_refused():
    @dataclasses.dataclass(frozen=True)
    class Section:
        declared: float = C.spec("m", "a declared key", gt=0)
        undeclared: float = 0.0

    with pytest.raises(TypeError, match=re.escape("'s.undeclared' has no declaration")):
        C._build(Section, {"declared": 1.0, "undeclared": 2.0}, "s.")


def test_every_section_is_named_with_a_config_suffix():
    def sections(cls):
        for f in dataclasses.fields(cls):
            tp = typing.get_type_hints(cls)[f.name]
            if dataclasses.is_dataclass(tp):
                yield tp
                yield from sections(tp)

    names = {cls.__name__ for cls in sections(C.Config)}
    assert "DeploymentConfig" in names
    assert all(n.endswith("Config") for n in names), sorted(names)


def test_the_defaults_pass_every_declaration():
    cfg = load_config()
    assert cfg.deployment.F == 0.7
    assert isinstance(cfg.deployment, C.DeploymentConfig)
    for key, s in DECLARED.items():
        assert s.violation(_default(key)) is None, key


# ---- bounds ---------------------------------------------------------------------------------------
def _outside(s: Spec) -> list[float]:
    """A value just outside each declared bound."""
    out = []
    for bound, step in ((s.gt, 0.0), (s.ge, -1.0), (s.lt, 0.0), (s.le, 1.0)):
        if bound is not None:
            out.append(bound + step)
    return out


BOUNDED = [(k, v) for k, s in DECLARED.items() for v in _outside(s)]


@pytest.mark.parametrize(("key", "value"), BOUNDED, ids=[f"{k}={v:g}" for k, v in BOUNDED])
def test_every_declared_bound_is_enforced_naming_the_key_and_the_bound(key, value):
    s = DECLARED[key]
    value = int(value) if TYPES[key] is int else float(value)  # an integer key takes integers
    with pytest.raises(ConfigError) as exc:
        load_config(overrides={key: value})
    what = "must be positive" if s.bounds() == "> 0" else s.bounds()
    assert f"config key '{key}' " in str(exc.value)
    assert what in str(exc.value)
    assert str(exc.value).endswith(f"got {value!r}")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("hinges.latch.stiffness_Nm_per_rad", -1, "must be positive, got -1.0"),
        ("bodies.B.mass_kg", 0, "must be positive, got 0.0"),
        ("hinges.absorber.stroke_deg", 180.5, "must lie in (0, 180], got 180.5"),
        ("hinges.absorber.stroke_deg", 0, "must lie in (0, 180], got 0.0"),
        ("initial.pitch_deg", -90, "must lie in (-90, 90), got -90.0"),
        ("hinges.left_y_m", 0.0, "must be < 0, got 0.0"),
        ("output.dt_s", -0.001, "must be >= 0, got -0.001"),
        ("deployment.T_SR", -1, "must lie in [0, 30], got -1.0"),
        ("bodies.A.cg_m", [0.2, 0.0], "must have 3 components, got [0.2, 0.0]"),
    ],
)
def test_out_of_bounds_messages(key, value, message):
    with pytest.raises(ConfigError, match=re.escape(f"config key '{key}' {message}")):
        load_config(overrides={key: value})


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("hinges.absorber.stroke_deg", 180.0),
        ("output.dt_s", 0.0),
        ("deployment.F", 0.0),
        ("initial.pitch_deg", 89.9),
        ("hinges.absorber.exponent", 0.0),
    ],
)
def test_inclusive_bounds_admit_the_bound(key, value):
    assert load_config(overrides={key: value}) is not None


def test_spec_bounds_text():
    assert Spec("-", "x", gt=0).bounds() == "> 0"
    assert Spec("-", "x", ge=0).bounds() == ">= 0"
    assert Spec("-", "x", lt=0).bounds() == "< 0"
    assert Spec("-", "x", gt=0, le=180).bounds() == "(0, 180]"
    assert Spec("-", "x", ge=-1, lt=2.5).bounds() == "[-1, 2.5)"
    assert Spec("-", "x", options=("a", "b")).bounds() == "`a`, `b`"
    assert Spec("-", "x").bounds() == ""
    assert Spec("-", "x").violation(-math.inf) is None


# ---- options, unknown keys, types -------------------------------------------------------------------
OPTION_KEYS = [k for k, s in DECLARED.items() if s.options]


def test_the_option_keys():
    assert set(OPTION_KEYS) == {
        "hinges.lock.model",
        "hinges.absorber.law",
        "aero.sideslip",
        "gust.model",
        "gust.axis",
        "evaluation.load_factor",
        "integrator.method",
        "integrator.latched_wing",
        "robustness.difference",
        "faults.release_right.kind",
        "faults.release_left.kind",
        "faults.sensor.kind",
        "faults.sensor.channel",
        "faults.sensor.trigger",
        "faults.sensor.condition_signal",
        "flight_software.closed_loop.fallback",
    }


@pytest.mark.parametrize("key", OPTION_KEYS)
def test_bad_option_is_refused_and_each_option_accepted(key):
    options = DECLARED[key].options
    with pytest.raises(ConfigError) as exc:
        load_config(overrides={key: "no_such_option"})
    assert str(exc.value) == (
        f"config key '{key}' must be one of {', '.join(options)}, got 'no_such_option'"
    )
    for option in options:
        assert load_config(overrides={key: option}) is not None


def _refused(overrides: dict) -> str:
    with pytest.raises(ConfigError) as exc:
        load_config(overrides=overrides)
    return str(exc.value)


def test_unknown_key_and_wrong_type():
    assert "unknown config key 'hinges.latch.colour'" in _refused({"hinges.latch.colour": 1})
    data = load_config().to_dict()
    data["deployment"]["G"] = 1.0
    with pytest.raises(ConfigError) as exc:
        C.from_dict(data)
    assert "unknown config key 'deployment.G'" in str(exc.value)
    assert "'hinges.lock.model' must be a string, got 3" in _refused({"hinges.lock.model": 3})
    assert "'gravity.enabled' must be true or false" in _refused({"gravity.enabled": "yes"})
    assert "'deployment.F' must be finite" in _refused({"deployment.F": math.nan})


# ---- cross-field rules ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"limits.load_factor_min": 5.0},
            "'limits.load_factor_min' must be below limits.load_factor_max",
        ),
        (
            {"limits.bending_max_Nm": -20.0},
            "'limits.bending_min_Nm' must be below limits.bending_max_Nm",
        ),
        ({"integrator.h_max_s": 1e-8}, "'integrator.h_max_s' must be >= h_min_s"),
        ({"integrator.h_init_s": 0.01}, "'integrator.h_init_s' must lie in [h_min_s, h_max_s]"),
        (
            {"dispersions.gust.key": "gust.model"},
            "'dispersions.gust.key' must name a numeric config key",
        ),
        (
            {"dispersions.gust.key": "robustness.step_sigma"},
            "'dispersions.gust.key' must name a numeric",
        ),
        ({"bodies.B.inertia_kgm2.xx": -1.0}, "'bodies.B.inertia_kgm2' must be positive definite"),
        (
            {"bodies.C.inertia_kgm2.zz": 0.5},
            "'bodies.C.inertia_kgm2' violates the triangle inequality",
        ),
        ({"aero.table_file": "missing.csv"}, "'aero.table_file': no such file 'missing.csv'"),
    ],
)
def test_cross_field_rules(overrides, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config(overrides=overrides)


def test_every_rule_is_documented():
    for rule in C.RULES:
        assert rule.__doc__ and rule.__name__ in C.reference_markdown()


# ---- the command line: exit 2 naming the key --------------------------------------------------------
@pytest.mark.parametrize(
    ("item", "needle"),
    [
        (
            "hinges.latch.stiffness_Nm_per_rad=-1",
            "config key 'hinges.latch.stiffness_Nm_per_rad' must be positive, got -1.0",
        ),
        ("hinges.absorber.stroke_deg=200", "'hinges.absorber.stroke_deg' must lie in (0, 180]"),
        ("gust.model=sideways", "'gust.model' must be one of steady, one_minus_cos, ramp_hold"),
        (
            "hinges.lock.model=glue",
            "'hinges.lock.model' must be one of linear_stop, latch, kinematic",
        ),
        ("hinges.latch.colour=red", "unknown config key 'hinges.latch.colour'"),
        ("limits.load_factor_max=-5", "'limits.load_factor_min' must be below"),
    ],
)
def test_cli_exits_2_naming_the_key_and_the_bound(item, needle, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["simulate", "--set", item, "--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


# ---- option codes ---------------------------------------------------------------------------------
def test_kernel_option_codes_are_the_declared_tables_indices():
    codes = {
        C.LOCK_MODELS: (L.LOCK_LINEAR_STOP, L.LOCK_LATCH, L.LOCK_KINEMATIC),
        C.GUST_MODELS: (L.GUST_STEADY, L.GUST_ONE_MINUS_COS, L.GUST_RAMP_HOLD),
        C.GUST_AXES: (L.AXIS_INERTIAL, L.AXIS_BODY),
        C.SIDESLIP_RULES: (L.SIDESLIP_CROSSFLOW, L.SIDESLIP_ISOTROPIC),
    }
    for table, constants in codes.items():
        assert constants == tuple(range(len(table))), table
    assert tuple(LOAD_FACTOR_SERIES) == C.LOAD_FACTORS


@pytest.mark.parametrize(
    ("key", "slot"),
    [
        ("hinges.lock.model", L.P_HINGE + L.H_LOCK_MODEL),
        ("gust.model", L.P_GUST_MODEL),
        ("gust.axis", L.P_GUST_AXIS),
        ("aero.sideslip", L.P_SIDESLIP),
    ],
)
def test_the_model_packs_each_option_as_its_code(key, slot):
    for code, option in enumerate(DECLARED[key].options):
        assert build_model(load_config(overrides={key: option})).P[slot] == code


ADDED_SINCE_STORES = (  # keys a stored configuration may lack (stores made before them)
    "faults.sensor.trigger",
    "faults.sensor.delay_s",
    "faults.sensor.duration_s",
    "faults.sensor.condition_signal",
    "faults.sensor.condition_above_dps",
    "faults.sensor.probability",
    "faults.sensor.limit_dps",
    "flight_software.params",
)


def test_a_key_added_after_stores_were_made_defaults_to_data_defaults_yaml():
    """A stored configuration without the keys added since still reads: each such key's declared
    default is its value in data/defaults.yaml, and a tree without them builds the defaults."""
    import copy

    from sim_core.config import _declared, from_dict

    old = copy.deepcopy(DEFAULTS)
    for key in ADDED_SINCE_STORES:
        *path, name = key.split(".")
        cls, node = C.Config, old
        for part in path:
            cls, node = _declared(cls)[part].type, node[part]
        f = _declared(cls)[name].field
        value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        assert value == _default(key), key
        del node[name]
    assert from_dict(old) == load_config()


def test_a_dumped_tree_loads_back_equal_even_a_string_that_reads_as_a_number():
    """The nodes load the resolved YAML fsil wrote and hash it: a string parameter such as
    "1e3" (a float to YAML 1.2) is quoted, so both hash the same configuration."""
    from sim_core.config import config_hash, dump_yaml, from_dict, load_yaml, resolved_yaml

    tree = {"a": "1e9", "b": 1e9, "c": "1.0e6", "d": "-.5", "e": 0.5}
    assert load_yaml(dump_yaml(tree)) == tree
    cfg = load_config(None, {"flight_software.params.tag": "1e3"})
    again = from_dict(load_yaml(resolved_yaml(cfg)))
    assert again.flight_software.params == {"tag": "1e3"}
    assert config_hash(again) == config_hash(cfg)


# ---- presets: the shipped named configurations ----------------------------------------------
def test_the_shipped_presets_are_listed_and_laid_under_config_and_set(tmp_path, capsys):
    """`mars-deploy presets` names each shipped preset with its one-line summary and file;
    --preset NAME lays it over the defaults, under --config and --set (the later layer wins);
    an unknown name is exit 2 listing the presets."""
    import json

    from sim_core.cli import main

    found = C.presets()
    assert set(found) == {"paper", "hardware"}
    assert main(["presets", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == set(found) and all(r["summary"] for r in rows.values())
    assert main(["presets", "paper"]) == 0
    assert capsys.readouterr().out == found["paper"].read_text()
    paper = C.load_config(preset="paper")
    assert paper.hinges.lock.model == "linear_stop" and paper.hinges.absorber.law == "none"
    f = tmp_path / "c.yaml"
    f.write_text("hinges: {stop: {stiffness_Nm_per_rad: 12.0}}\n")
    both = C.load_config(f, {"hinges.stop.damping_ratio": 0.3}, preset="paper")
    assert both.hinges.stop.stiffness_Nm_per_rad == 12.0  # --config over the preset
    assert both.hinges.stop.damping_ratio == 0.3  # --set over both
    assert both.hinges.lock.model == "linear_stop"  # the preset's, under the file
    with pytest.raises(C.ConfigError, match=r"no preset named 'nope' .presets: hardware, paper"):
        C.load_config(preset="nope")
    assert main(["simulate", "--preset", "nope"]) == 2
    # the file of a preset is a configuration --config takes as it is
    assert C.config_hash(C.load_config(found["paper"])) == C.config_hash(paper)


def test_the_defaults_are_the_default_preset():
    """The shipped defaults are the preset the third study's rule names (docs/calibration.md,
    part 3): every key that preset sets has its value in defaults.yaml too."""
    import json
    from pathlib import Path

    from sim_core.scenario import flatten_keys

    study = json.loads(
        (Path(__file__).parents[1] / "docs" / "results" / "calibration_3.json").read_text()
    )
    name = study["default"]["preset"]
    tree = C.read_yaml_file(C.presets()[name], "--preset")
    defaults, preset = C.load_config().to_dict(), C.load_config(preset=name).to_dict()
    assert defaults == preset, [
        k for k in flatten_keys(tree) if flatten_keys(defaults)[k] != flatten_keys(preset)[k]
    ]
