"""The shared work of a run gives the very numbers of a run built from scratch.

A grid worker builds its base configuration once, ``Config.replace`` rebuilds only the sections
on the path to a replaced key, ``build_model`` builds the part the bodies, geometry, hinges and
tail determine once for those sections, an aerodynamic table file is parsed once, and the peak
refinement of the evaluation is compiled. Each of these is checked here against the plain path
(the whole tree rebuilt and validated by ``from_dict``, every cache emptied): equal configs with
equal hashes, the same ConfigError for a bad value, bit-identical models and, through the
worker's job loop, the same stored margins, statuses, lock times and extrema (``==`` on the
numbers, and their float.hex text, so even a zero's sign is the same).
"""

import dataclasses
import math
import os
import re

import numpy as np
import pytest

from sim_core import aero
from sim_core import config as C
from sim_core import layout as L
from sim_core import model as M
from sim_core.config import ConfigError, config_hash, declared_keys, from_dict, load_config
from sim_core.evaluation import AUX_SERIES, peak, peaks, refined
from sim_core.robustness import runner
from sim_core.simulation import simulate

KEYS = {key: (tp, s) for key, tp, s in declared_keys()}


def _clear_caches() -> None:
    M._FRAMES.clear()
    aero._TABLES.clear()
    runner._WORKER.clear()


def _bits(x):
    """x with every float as its float.hex text (NaN as 'nan'): equal bits compare equal."""
    if isinstance(x, float):
        return "nan" if math.isnan(x) else float.hex(x)
    if isinstance(x, dict):
        return {k: _bits(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_bits(v) for v in x]
    return x


def _same_numbers(a, b) -> None:
    assert _bits(a) == _bits(b)
    finite = [v for v in _floats(a) if not math.isnan(v)]
    assert finite == [v for v in _floats(b) if not math.isnan(v)]  # and == on the numbers


def _floats(x):
    if isinstance(x, float):
        yield x
    elif isinstance(x, dict):
        for k in sorted(x):
            yield from _floats(x[k])
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _floats(v)


def _scratch(cfg: C.Config, overrides: dict) -> C.Config:
    """The config of the overrides by the plain path: the whole tree set and validated."""
    data = cfg.to_dict()
    for key, value in overrides.items():
        C._set_dotted(data, key, value)
    return from_dict(data, cfg.source_dir)


def _outcome(make):
    """("ok", config) or ("error", the ConfigError's text) of building a config."""
    try:
        return "ok", make()
    except ConfigError as exc:
        return "error", str(exc)


def _same_outcome(cfg: C.Config, overrides: dict) -> str:
    fast = _outcome(lambda: cfg.replace(**overrides))
    slow = _outcome(lambda: _scratch(cfg, overrides))
    assert fast[0] == slow[0], (overrides, fast, slow)
    if fast[0] == "error":
        assert fast[1] == slow[1]
    else:
        new, ref = fast[1], slow[1]
        assert new == ref
        assert new.to_dict() == ref.to_dict()
        assert config_hash(new) == config_hash(ref)
        assert new.source_dir == ref.source_dir
    return fast[0]


# ---- Config.replace ----------------------------------------------------------------------------
def _value(key: str, cfg: C.Config):
    v = cfg
    for part in key.split("."):
        v = getattr(v, part)
    return v


def _candidates(key: str, cfg: C.Config) -> list:
    """Values to set a key to: valid ones, ones outside its bounds, ones of the wrong type."""
    tp, s = KEYS[key]
    v = _value(key, cfg)
    if s.options:
        return [*s.options, "no_such_option", 3]
    if tp is bool:
        return [not v, 1, "yes"]
    if tp is int:
        return [v + 1, -1, 1.5, "x", True]
    if tp is float:
        return [v * 1.01 + 1e-3, 0.0, -abs(v) - 1.0, 1e9, math.nan, math.inf, "1", None]
    if tp is str:
        return [
            v,
            "closed_loop",
            "my.module:Policy",
            "not a name",
            "missing.csv",
            "flat_plate_360_gentle.csv",
            "initial.speed_mps",
            "gust.model",
            "robustness.step_sigma",
            "bodies.A.cg_m",
            "initial",
            "source_dir",
            2.0,
        ]
    if isinstance(v, dict):  # a free mapping (config.FREE_MAPPINGS)
        return [{"a": 1.0}, {"a": {"b": [1, "x"]}}, {}, "x", [1.0], {"a": math.nan}, {1: 2}]
    return [[x * 1.01 for x in v], v[:2], "x", [1.0, "a", 2.0], [True, 0.0, 0.0]]


def test_replace_of_every_key_equals_the_tree_rebuilt_and_refuses_what_it_refuses(cfg):
    outcomes = {"ok": 0, "error": 0}
    for key in KEYS:
        for value in _candidates(key, cfg):
            outcomes[_same_outcome(cfg, {key: value})] += 1
    assert outcomes["ok"] > 300 and outcomes["error"] > 600  # both kinds exercised


def test_replace_names_the_key_of_a_bad_value(cfg):
    with pytest.raises(ConfigError, match=r"^config key 'deployment.F' must be >= 0, got -0.5$"):
        cfg.replace(**{"deployment.F": -0.5})
    with pytest.raises(ConfigError, match=r"^config key 'deployment.T_SR' must be a number"):
        cfg.replace(**{"deployment.T_SR": "1.0"})
    with pytest.raises(ConfigError, match=re.escape("'limits.load_factor_min' must be below")):
        cfg.replace(**{"limits.load_factor_min": 100.0})  # a cross-field rule


@pytest.mark.parametrize(
    "overrides",
    [
        {"deployment.F": 0.55, "deployment.T_SR": 1.25},
        # the runs of a grid: the design variables and every dispersion at once
        {
            "deployment.F": 0.3,
            "deployment.T_SR": 0.2,
            "initial.speed_mps": 71.5,
            "gust.speed_mps": 1.2,
            "initial.pitch_deg": -4.0,
            "initial.height_m": 6400.0,
        },
        # two bad values: the one first in declaration order is named, as from_dict names it
        {"deployment.F": -1.0, "initial.speed_mps": -1.0},
        {"limits.load_factor_max": -9.0, "integrator.h_init_s": 1.0},
        # unknown keys at every depth
        {"deployment.G": 1.0},
        {"deployment.F.x": 1.0},
        {"deployment.F.x.y": 1.0},
        {"nosuch.key": 1.0},
        {"nosuch": 1.0},
        {"source_dir": "/tmp"},
        {"bodies.A.cg_m.0": 1.0},
        {"dispersions.items": 1.0},
        # a whole section, complete or not
        {"deployment": {"F": 0.4}},
        {"limits": dict(dataclasses.asdict(load_config().limits), hinge_moment_max_Nm=9.0)},
        {"bodies.B.inertia_kgm2": {"xx": 0.1, "yy": 0.1, "zz": 0.15}},
        # keys that cross-field rules read together
        {"integrator.h_min_s": 1e-4, "integrator.h_init_s": 1e-4},
        {"faults.sensor.t_start_s": 2.0, "faults.sensor.t_end_s": 1.0},
        {"faults.sensor.kind": "bias_step", "faults.sensor.channel": "latch_left"},
        {"dispersions.pitch.key": "geometry.chord_m", "dispersions.pitch.sigma": 0.01},
        {"bodies.C.inertia_kgm2.zz": 0.5},
        {"output.dt_s": 1e-5},
        {},
    ],
)
def test_replace_of_several_keys_equals_the_tree_rebuilt(cfg, overrides):
    _same_outcome(cfg, overrides)


def test_replace_rebuilds_only_the_path_to_the_key(cfg):
    new = cfg.replace(**{"deployment.F": 0.5, "initial.pitch_deg": 2.0})
    assert new.deployment.F == 0.5 and new.initial.pitch_deg == 2.0
    for f in dataclasses.fields(C.Config):
        if f.name not in ("deployment", "initial", "source_dir"):
            assert getattr(new, f.name) is getattr(cfg, f.name), f.name
    assert new.deployment is not cfg.deployment and cfg.deployment.F == 0.7  # cfg unchanged
    # a replaced config replaces again the same way, step by step or at once
    again = new.replace(**{"gust.speed_mps": 0.5})
    assert again == _scratch(
        cfg, {"deployment.F": 0.5, "initial.pitch_deg": 2.0, "gust.speed_mps": 0.5}
    )


def test_a_config_not_validated_by_from_dict_is_rebuilt_and_checked(cfg):
    """A config made with dataclasses.replace is not known to be valid: replacing one key of it
    checks the whole tree, as the plain path does."""
    unchecked = dataclasses.replace(
        cfg, limits=dataclasses.replace(cfg.limits, load_factor_min=10.0)
    )
    with pytest.raises(ConfigError, match=re.escape("'limits.load_factor_min' must be below")):
        unchecked.replace(**{"deployment.F": 0.5})
    fine = dataclasses.replace(cfg, source_dir=cfg.source_dir)
    assert fine.replace(**{"deployment.F": 0.5}) == _scratch(cfg, {"deployment.F": 0.5})


def test_the_numeric_key_rule_reads_the_declarations_as_the_tree_reads_the_values(cfg):
    """dispersions_set_numeric_keys takes a key's declared type; the tree of a built config holds
    a float exactly where the declaration says float."""
    tree = cfg.to_dict()

    def numeric_in_tree(key: str) -> bool:
        target = tree
        for part in key.split("."):
            target = target.get(part) if isinstance(target, dict) else None
        return isinstance(target, float)

    probes = [*KEYS, "initial", "bodies.A", "bodies.A.cg_m.0", "source_dir", "", "a..b", "x.y"]
    for key in probes:
        if key.startswith(("dispersions", "robustness")):
            continue
        ok = _outcome(lambda key=key: cfg.replace(**{"dispersions.gust.key": key}))[0] == "ok"
        assert ok == numeric_in_tree(key), key


# ---- the model ---------------------------------------------------------------------------------
def _model_bytes(m: M.Model) -> tuple:
    return (
        m.P.tobytes(),
        m.plates.tobytes(),
        m.table.tobytes(),
        m.plate_names,
        _bits([m.T_aero, m.T_deploy, *m.I_hinge]),
    )


def test_a_derived_model_equals_one_built_from_scratch_for_every_numeric_key(cfg):
    """build_model shares the frame of the bodies, geometry, hinges and tail between configs
    that Config.replace derived: for a change of any numeric key (and each option), the model is
    bit for bit the one built with every cache empty."""
    M.build_model(cfg)  # the base's frame is built
    changes = [
        {key: _value(key, cfg) * 1.01 + 1e-3} for key, (tp, _) in KEYS.items() if tp is float
    ]
    changes += [{k: o} for k, (_, s) in KEYS.items() for o in s.options]
    changes += [
        {"faults.release_left.kind": "weak_spring", "faults.release_left.spring_fraction": 0.5}
    ]
    checked = 0
    for over in changes:
        kind, derived = _outcome(lambda over=over: cfg.replace(**over))
        if kind == "error":
            continue
        fast = _model_bytes(M.build_model(derived))
        _clear_caches()
        scratch = _model_bytes(M.build_model(_scratch(cfg, over)))
        assert fast == scratch, over
        M.build_model(cfg)
        checked += 1
    assert checked > 150


def test_a_model_owns_its_arrays(cfg):
    a, b = M.build_model(cfg), M.build_model(cfg)
    for name in ("P", "plates", "table"):
        assert not np.shares_memory(getattr(a, name), getattr(b, name)), name
    a.P[:] = 0.0
    a.table[:] = 0.0
    assert M.build_model(cfg).P.tobytes() == b.P.tobytes()
    assert M.build_model(cfg).table.tobytes() == b.table.tobytes()


def test_a_table_file_is_read_again_once_it_changes(tmp_path, cfg):
    path = tmp_path / "table.csv"
    text = cfg.table_path().read_text()
    path.write_text(text)
    first = aero.load_table(path)
    kept = first.copy()
    assert np.array_equal(first, aero.load_table(path))
    first[:] = 0.0  # a caller's copy
    assert np.array_equal(aero.load_table(path), kept)
    rows = text.splitlines()
    i = next(k for k, r in enumerate(rows) if r.startswith("0.0,"))
    rows[i] = "0.0,0.500000,0.020000,0.000000"  # CL(0) = 0.5 instead of 0
    path.write_text("\n".join(rows) + "\n")
    os.utime(path, ns=(1, 1))  # another modification time, whatever the clock's resolution
    assert aero.load_table(path)[180, 1] == 0.5
    path.write_text("alpha_deg,CL,CD,CM\n0,1,2,3\n")
    for _ in range(2):  # a bad table is refused each time, never remembered
        with pytest.raises(ConfigError, match="angles must increase uniformly"):
            aero.load_table(path)


# ---- the evaluation's peak refinement ----------------------------------------------------------
def _refined_reference(t, values, sign=1.0):
    """The refinement of sim_core.evaluation.refined written with whole-array numpy operations."""
    v = sign * np.asarray(values, float)
    t = np.asarray(t, float)
    r = v.copy()
    if len(v) >= 3:
        t0, t1, t2 = t[:-2], t[1:-1], t[2:]
        v0, v1, v2 = v[:-2], v[1:-1], v[2:]
        with np.errstate(divide="ignore", invalid="ignore"):
            d1 = (v1 - v0) / (t1 - t0)
            d2 = ((v2 - v1) / (t2 - t1) - d1) / (t2 - t0)
            tv = 0.5 * (t0 + t1) - d1 / (2 * d2)
            top = v0 + d1 * (tv - t0) + d2 * (tv - t0) * (tv - t1)
        local = (t0 < t1) & (t1 < t2) & (v1 >= v0) & (v1 >= v2) & (d2 < 0)
        inside = local & (t0 <= tv) & (tv <= t2)
        r[1:-1] = np.where(inside, np.maximum(v1, top), v1)
    return sign * r


def _series(cfg):
    rng = np.random.default_rng(7)
    result = simulate(cfg)
    for i in AUX_SERIES.values():
        yield result.t, result.aux[:, i]
    t = np.cumsum(rng.uniform(0.0, 1e-3, 400))
    t[50:53] = t[50]  # repeated times (an event point)
    yield t, rng.standard_normal(400)
    yield t, np.round(rng.standard_normal(400), 1)  # plateaus and ties
    v = np.sin(40.0 * t)
    v[[10, 200, 201]] = math.nan
    yield t, v
    yield t, np.where(rng.random(400) < 0.5, 0.0, -0.0)
    yield t[:2], np.array([1.0, 2.0])
    yield t[:0], np.array([])


def test_the_compiled_refinement_is_the_array_formula_bit_for_bit(cfg):
    for t, v in _series(cfg):
        for sign in (1.0, -1.0):
            got, want = refined(t, v, sign), _refined_reference(t, v, sign)
            assert got.tobytes() == want.tobytes()
            if len(v):
                want = sign * float(np.max(sign * _refined_reference(t, v, sign)))
                assert _bits(peak(t, v, sign)) == _bits(want)
                assert _bits(peaks(t, v)["max" if sign > 0 else "min"]) == _bits(want)


# ---- a grid worker's job loop ------------------------------------------------------------------
DESIGN_POINTS = [(0.7, 1.0), (0.15, 0.4), (1.3, 1.8), (0.7, 0.0), (0.0, 0.5)]


def test_grid_jobs_through_the_worker_equal_each_run_simulated_from_scratch(cfg):
    """Several design points (one that fails: F = 0), every dispersion, both sides (central
    differences): the records of the worker's job loop, which builds the base config once and
    derives each run from it, hold exactly the numbers of ``simulate`` on a config made and
    validated from the whole tree with every cache emptied first."""
    base = cfg.replace(**{"robustness.difference": "central"})
    jobs = [j for F, T in DESIGN_POINTS for j in runner.sensitivity_jobs(base, F, T)]
    assert {j.side for j in jobs} == {0, 1, -1}
    assert {j.dispersion for j in jobs} == {"nominal", *dict(base.dispersions.items())}
    _clear_caches()
    records = runner.run_batch(base.to_dict(), base.source_dir, jobs)
    assert len(M._FRAMES) == 1  # every run of the worker shared its base's frame
    statuses = set()
    for job, rec in zip(jobs, records, strict=True):
        _clear_caches()
        over = {"deployment.F": job.F, "deployment.T_SR": job.T_SR, **job.inputs}
        ev = simulate(_scratch(base, over)).evaluation
        assert (rec.status, rec.failure_reason) == (ev.status, ev.failure_reason), job.run_key
        _same_numbers(rec.margins, ev.margins)
        _same_numbers(rec.lock_time, ev.lock_time)
        _same_numbers(rec.extrema, ev.extrema)
        statuses.add(rec.status)
    assert "failure" in statuses and len(statuses) >= 2


def test_a_design_change_through_simulate_equals_the_config_built_from_scratch(cfg):
    fast = simulate(cfg, F=0.45, T_SR=1.4)
    _clear_caches()
    ref = simulate(_scratch(cfg, {"deployment.F": 0.45, "deployment.T_SR": 1.4}))
    assert fast.config == ref.config
    assert fast.t.tobytes() == ref.t.tobytes() and fast.y.tobytes() == ref.y.tobytes()
    assert fast.aux.tobytes() == ref.aux.tobytes()
    _same_numbers(fast.evaluation.to_dict(), ref.evaluation.to_dict())
    assert fast.y.shape[1] == L.N_STATE
