"""The one scenario description (YAML) of ``simulate``, ``grid``, ``montecarlo`` and the graph's
suites (docs/fsil.md, "Scenarios").

A scenario is a mapping::

    name: gust_high_closed_loop        # required in a suite
    description: ...                   # optional, free text
    config: {gust.speed_mps: 36.0}     # config overrides, dotted or nested (faults, sensors, ...)
    dispersions: {gust: 1.0}           # {dispersion: multiple of its sigma}, on its mean
    seed: 3                            # sensors.seed (sensor noise and actuator jitter), or
                                       # {per_case: 3}: each case its own (case_seed)
    sequencer: closed_loop             # flight_software.sequencer
    expect: {status: success}          # the verdict, margins, events, order, holds
                                       # (sim_core.expectations)
    timeout: 60                        # s of wall time through the graph (fsil, graph)
    tags: [gust, closed_loop]          # words to select by (fsil -k), defaults' tags added
    matrix: {gust.speed_mps: [24, 36]} # a sweep: one case per combination (expand_matrix)

A suite is ``scenarios: [ ... ]`` with an optional ``defaults:`` mapping merged into each
(its ``config``, ``dispersions`` and ``expect`` key by key). ``--scenario`` takes a scenario file,
or one scenario of a suite as ``SUITE.yaml::NAME`` (:func:`load_scenario_ref`). Bad input raises
ConfigError naming the key; the CLI exits 2. :func:`select` picks scenarios by a ``-k``
expression over their names and tags.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .config import Config, ConfigError, _set_dotted, from_dict, load_config, read_yaml_file

# reason_text: re-exported (the graph's runner reads it from here)
from .expectations import Expectation, expectation_from_dict, reason_text  # noqa: F401

SCENARIO_KEYS = (
    "name",
    "description",
    "config",
    "dispersions",
    "seed",
    "sequencer",
    "expect",
    "timeout",
    "tags",
    "matrix",
)
# s of wall time a scenario may take through the graph (start-up included), at most: a day (the
# graph commands' own --timeout bound); a few seconds of flight never need more
TIMEOUT_MAX_S = 86400.0
# a tag, and a word of a -k expression: letters, digits, _ . - (no spaces, no parentheses)
WORD = re.compile(r"[A-Za-z0-9_.\-]+")
KEYWORDS = ("and", "or", "not")  # the -k operators, never a tag
# a word of a -k expression may also hold what a matrix case's name does: = , [ ] +
K_WORD = re.compile(r"[A-Za-z0-9_.\-=,\[\]+]+")
# cases of one matrix, at most: a sweep that large is a Monte Carlo or a grid (mars-deploy
# montecarlo, grid), not a suite of graph runs
MATRIX_MAX_CASES = 1000
CASE_KEYS = ("config", "dispersions", "seed", "sequencer", "expect", "tags", "description")


def flatten_keys(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested mapping (a scenario's config, a configuration's tree) as dotted keys."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        if not isinstance(k, str):
            raise ConfigError(f"scenario key '{prefix}{k}' must be a string")
        if isinstance(v, dict):
            out.update(flatten_keys(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass(frozen=True)
class Scenario:
    """One scenario: overrides, dispersions, seed, sequencer and the expected verdict."""

    name: str = "scenario"
    description: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    dispersions: dict[str, float] = field(default_factory=dict)
    seed: int | None = None
    sequencer: str | None = None
    expect: Expectation = field(default_factory=Expectation)
    timeout: float | None = None  # s of wall time through the graph (None: the command's)
    tags: tuple[str, ...] = ()  # words a -k expression selects it by (with its name)

    def config(self, base: Config) -> Config:
        """``base`` with this scenario applied: overrides, then the dispersions (key and mean
        set to mean + multiple x sigma), then the seed and the sequencer; validated."""
        data = base.to_dict()
        try:
            for key, value in self.overrides.items():
                _set_dotted(data, key, value)
            for name, k in self.dispersions.items():
                d = data["dispersions"].get(name)
                if d is None:
                    raise ConfigError(f"scenario key 'dispersions.{name}': no such dispersion")
                value = d["mean"] + k * d["sigma"]
                d["mean"] = value
                _set_dotted(data, d["key"], value)
            if self.seed is not None:
                data["sensors"]["seed"] = self.seed
            if self.sequencer is not None:
                data["flight_software"]["sequencer"] = self.sequencer
            return from_dict(data, base.source_dir)
        except ConfigError as exc:
            raise ConfigError(f"scenario '{self.name}': {exc}") from None


def run_config(
    scenario: Scenario | None = None,
    *,
    base: Config | None = None,
    preset: str | None = None,
    config: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> Config:
    """The one configuration of a run, in every command the same layers in the same order, the
    later winning: the shipped defaults, the preset (``--preset``), the file (``--config``) (or,
    for those three, ``base``), the scenario (its config, dispersions, seed and sequencer), then
    the command line's dotted ``overrides`` (``--set``, and the options that stand for one:
    ``--sequencer``, ``--F``, ``--t-sr``)."""
    cfg = base if base is not None else load_config(config, preset=preset)
    if scenario is not None:
        cfg = scenario.config(cfg)
    return cfg.replace(**overrides) if overrides else cfg


# The longest scenario name (a matrix case's with its labels included): it titles a JUnit case,
# a report entry and the folder of the scenario's logs (fsil shortens that one further)
NAME_MAX_CHARS = 200


def scenario_from_dict(d: Any, where: str = "scenario") -> Scenario:
    """A Scenario from its YAML mapping; ConfigError naming a bad key."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a mapping, got {d!r}")
    for key in d:
        if key not in SCENARIO_KEYS:
            raise ConfigError(
                f"{where}: unknown scenario key '{key}' (allowed: {', '.join(SCENARIO_KEYS)})"
            )
    name = d.get("name", "scenario")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: scenario key 'name' must be a non-empty string, got {name!r}")
    if len(name) > NAME_MAX_CHARS:
        raise ConfigError(
            f"{where}: scenario key 'name' is {len(name)} characters long, more than "
            f"{NAME_MAX_CHARS} (a name titles a JUnit case, a report entry and a folder): "
            f"{name[:40]!r}..."
        )
    where = f"scenario '{name}'"
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{where}: scenario key 'description' must be a string")
    over = d.get("config") or {}
    if not isinstance(over, dict):
        raise ConfigError(f"{where}: scenario key 'config' must be a mapping, got {over!r}")
    disp = d.get("dispersions") or {}
    if not isinstance(disp, dict):
        raise ConfigError(f"{where}: scenario key 'dispersions' must be a mapping, got {disp!r}")
    for k, v in disp.items():
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not ok:
            raise ConfigError(
                f"{where}: scenario key 'dispersions.{k}' must be a number of sigmas, got {v!r}"
            )
    if "matrix" in d:
        raise ConfigError(
            f"{where}: a scenario with a matrix is a family of cases; load it as a suite "
            "(load_suite, fsil FILE, --scenario FILE::CASE)"
        )
    seed = _seed(d.get("seed"), name, where)
    seq = d.get("sequencer")
    if seq is not None and not isinstance(seq, str):
        raise ConfigError(f"{where}: scenario key 'sequencer' must be a string, got {seq!r}")
    expect = expectation_from_dict(d.get("expect"), where)
    timeout = d.get("timeout")
    if timeout is not None and not (
        isinstance(timeout, (int, float))
        and not isinstance(timeout, bool)
        and math.isfinite(timeout)
        and 0 < timeout <= TIMEOUT_MAX_S
    ):
        raise ConfigError(
            f"{where}: scenario key 'timeout' must be a number of seconds in "
            f"(0, {TIMEOUT_MAX_S:g}], got {timeout!r}"
        )
    return Scenario(
        name,
        desc,
        flatten_keys(over),
        {k: float(v) for k, v in disp.items()},
        seed,
        seq,
        expect,
        None if timeout is None else float(timeout),
        _tags(d.get("tags"), where),
    )


def _whole(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int) and v >= 0


def case_seed(base: int, name: str) -> int:
    """The seed of the scenario ``name`` under the rule ``seed: {per_case: base}``: drawn from
    base and the name, a matrix case's labels taken in sorted order, so a case keeps its seed
    when other cases are added or the axes reordered."""
    stem, bracket, labels = name.partition("[")
    key = stem + (bracket + ",".join(sorted(labels.rstrip("]").split(","))) if bracket else "")
    digest = hashlib.sha256(f"{base}/{key}".encode()).digest()
    return int.from_bytes(digest[:4], "big") % 2**31


def _seed(v: Any, name: str, where: str) -> int | None:
    """``seed: N`` (every case the same: common random numbers) or ``seed: {per_case: N}``
    (each case its own, :func:`case_seed`)."""
    if v is None or _whole(v):
        return v
    if isinstance(v, dict) and list(v) == ["per_case"] and _whole(v["per_case"]):
        return case_seed(v["per_case"], name)
    raise ConfigError(
        f"{where}: scenario key 'seed' must be an integer >= 0 or {{per_case: N}} (N >= 0), "
        f"got {v!r}"
    )


def _label(v: Any) -> str:
    """A value as it reads in a case's name."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def expand_matrix(d: dict, where: str) -> list[dict]:
    """The cases of a scenario mapping with a ``matrix:`` (itself, without one). Each axis is
    either ``KEY: [values]`` (KEY a config key, ``sequencer``, ``seed`` or
    ``dispersions.NAME``) or ``AXIS: {LABEL: fragment}``, a fragment being part of a scenario
    (CASE_KEYS) merged in as a suite's defaults are. Every combination is one case, named
    ``NAME[label,label,...]`` (a KEY's label: its last part = the value; an AXIS's: AXIS=LABEL),
    the axes in their order, the later merged over the earlier."""
    if "matrix" not in d:
        return [d]
    matrix = d["matrix"]
    if not isinstance(matrix, dict) or not matrix:
        raise ConfigError(f"{where}: scenario key 'matrix' must be a non-empty mapping of axes")
    axes: list[list[tuple[str, dict]]] = []
    for axis, values in matrix.items():
        key = f"matrix.{axis}"
        if not isinstance(axis, str) or not WORD.fullmatch(axis):
            raise ConfigError(f"{where}: scenario key '{key}': an axis is one word (a key)")
        if isinstance(values, list):
            if not values:
                raise ConfigError(f"{where}: scenario key '{key}' has no values")
            short = axis.rpartition(".")[2]
            if axis in ("sequencer", "seed"):
                options = [(f"{short}={_label(v)}", {axis: v}) for v in values]
            elif axis.startswith("dispersions."):
                name = axis.partition(".")[2]
                options = [(f"{name}={_label(v)}", {"dispersions": {name: v}}) for v in values]
            else:
                options = [(f"{short}={_label(v)}", {"config": {axis: v}}) for v in values]
        elif isinstance(values, dict) and values:
            options = []
            for label, frag in values.items():
                if not isinstance(frag, dict):
                    raise ConfigError(
                        f"{where}: scenario key '{key}.{label}' must be a mapping of scenario "
                        f"keys ({', '.join(CASE_KEYS)})"
                    )
                for k in frag:
                    if k not in CASE_KEYS:
                        raise ConfigError(
                            f"{where}: unknown scenario key '{key}.{label}.{k}' (a case may set "
                            f"{', '.join(CASE_KEYS)})"
                        )
                options.append((f"{axis}={label}", frag))
        else:
            raise ConfigError(
                f"{where}: scenario key '{key}' must be a list of values or a mapping of "
                "labelled cases"
            )
        labels = [label for label, _ in options]
        twice = sorted({lb for lb in labels if labels.count(lb) > 1})
        if twice:
            raise ConfigError(
                f"{where}: scenario key '{key}': values read the same in a case's name "
                f"({', '.join(twice)}): give each a value of its own, or label them "
                "(AXIS: {LABEL: ...})"
            )
        axes.append(options)
    n = math.prod(len(a) for a in axes)
    if n > MATRIX_MAX_CASES:
        raise ConfigError(
            f"{where}: the matrix has {n} cases, more than {MATRIX_MAX_CASES} (a grid or a Monte "
            "Carlo sweeps that many: mars-deploy grid, montecarlo)"
        )
    base = {k: v for k, v in d.items() if k != "matrix"}
    cases = []
    for combo in itertools.product(*axes):
        case = base
        for _, frag in combo:
            case = _merge_defaults(case, frag)
        case["name"] = f"{d.get('name', 'scenario')}[{','.join(label for label, _ in combo)}]"
        cases.append(case)
    return cases


def _tags(v: Any, where: str) -> tuple[str, ...]:
    if v is None:
        return ()
    if not isinstance(v, list):
        raise ConfigError(f"{where}: scenario key 'tags' must be a list of words, got {v!r}")
    for tag in v:
        if not isinstance(tag, str) or not WORD.fullmatch(tag) or tag in KEYWORDS:
            raise ConfigError(
                f"{where}: scenario key 'tags' holds {tag!r}: a tag is one word of letters, "
                f"digits, '_', '.' or '-', not {', '.join(KEYWORDS)}"
            )
    return tuple(dict.fromkeys(v))


def select(scenarios: list[Scenario], expr: str | None, what: str = "-k") -> list[Scenario]:
    """The scenarios an expression selects, in their order (all when ``expr`` is None), as
    pytest's ``-k``: words joined by ``and``, ``or``, ``not`` and parentheses; a word matches a
    scenario whose tags hold it or whose name contains it (case-insensitive). A malformed
    expression, or one that selects none, is a ConfigError naming ``what``."""
    if expr is None:
        return list(scenarios)
    tokens = re.findall(r"\(|\)|[^\s()]+", expr)
    for tok in tokens:
        if tok not in "()" and not K_WORD.fullmatch(tok):
            raise ConfigError(
                f"{what} {expr!r}: {tok!r} is not a word (letters, digits, _ . - = , [ ] +)"
            )
    pos = 0

    def peek() -> str | None:
        return tokens[pos] if pos < len(tokens) else None

    def take() -> str:
        nonlocal pos
        tok = peek()
        if tok is None:
            raise ConfigError(f"{what} {expr!r}: ends where a word or '(' was expected")
        pos += 1
        return tok

    def joined(op: str, operand, combine):
        """operand (op operand)*, its matches combined (any for 'or', all for 'and')."""
        parts = [operand()]
        while peek() == op:
            take()
            parts.append(operand())
        return lambda sc: combine(f(sc) for f in parts)

    def disjunction():
        return joined("or", conjunction, any)

    def conjunction():
        return joined("and", negation, all)

    def negation():
        tok = take()
        if tok == "not":
            inner = negation()
            return lambda sc: not inner(sc)
        if tok == "(":
            inner = disjunction()
            if peek() != ")":
                raise ConfigError(f"{what} {expr!r}: '(' without its ')'")
            take()
            return inner
        if tok in (")", "and", "or"):
            raise ConfigError(f"{what} {expr!r}: {tok!r} where a word or '(' was expected")
        word = tok.lower()
        return lambda sc: word in sc.name.lower() or tok in sc.tags

    if not tokens:
        raise ConfigError(f"{what}: the expression is empty")
    match = disjunction()
    if peek() is not None:
        raise ConfigError(f"{what} {expr!r}: unexpected {peek()!r}")
    chosen = [sc for sc in scenarios if match(sc)]
    if not chosen:
        tags = sorted({t for sc in scenarios for t in sc.tags})
        raise ConfigError(
            f"{what} {expr!r} selects none of the {len(scenarios)} scenarios (names: "
            f"{', '.join(sc.name for sc in scenarios)}; tags: {', '.join(tags) or 'none'})"
        )
    return chosen


SUITE_KEYS = ("scenarios", "defaults", "description")  # a suite file's top-level keys


SUITE_SEPARATOR = "::"  # SUITE.yaml::NAME, one scenario of a suite (as pytest names a test)


def load_scenario_ref(ref: str | Path, what: str = "--scenario") -> Scenario:
    """The scenario ``ref`` names: a scenario file (one scenario mapping at top level), or
    ``SUITE.yaml::NAME``, the scenario NAME of a suite file with its ``defaults:`` merged (as
    :func:`load_suite`). A suite file without ``::NAME``, or a NAME the suite does not hold, is a
    ConfigError listing the suite's scenarios; ``what`` names the input in every message."""
    text = str(ref)
    path, sep, name = text.rpartition(SUITE_SEPARATOR)
    if sep:
        scenarios = {sc.name: sc for sc in load_suite(path, what)}
        if name not in scenarios:
            raise ConfigError(
                f"{what}: suite '{path}' has no scenario {name!r} (its scenarios: "
                f"{', '.join(scenarios)})"
            )
        return scenarios[name]
    data = read_yaml_file(text, what, "suite")
    if isinstance(data, dict) and ("scenarios" in data or "matrix" in data):
        names = [sc.name for sc in load_suite(text, what)]
        kind = "suite" if "scenarios" in data else "matrix"
        raise ConfigError(
            f"{what}: '{text}' is a {kind} of {len(names)} scenarios; name one as "
            f"'{text}{SUITE_SEPARATOR}NAME' (its scenarios: {', '.join(names)})"
        )
    return scenario_from_dict(data, f"scenario file '{text}'")


def load_scenario(path: str | Path, what: str = "--scenario") -> Scenario:
    """The scenario of a scenario file, or of ``SUITE.yaml::NAME`` (:func:`load_scenario_ref`)."""
    return load_scenario_ref(path, what)


def _merge_defaults(defaults: dict, d: dict) -> dict:
    out = copy.deepcopy(defaults)
    for k, v in d.items():
        if k == "tags" and isinstance(out.get(k), list) and isinstance(v, list):
            out[k] = [*out[k], *v]  # the defaults' tags and the scenario's own
        elif k in ("config", "dispersions", "expect") and isinstance(out.get(k), dict):
            if not isinstance(v, dict):
                out[k] = v  # reported by scenario_from_dict
            else:
                out[k] = (
                    {**flatten_keys(out[k]), **flatten_keys(v)}
                    if k == "config"
                    else {**out[k], **v}
                )
        else:
            out[k] = v
    return out


def load_suite(path: str | Path, what: str = "suite file") -> list[Scenario]:
    """The scenarios of a suite file: ``scenarios:`` (a list), ``defaults:`` merged into each;
    a scenario file (one scenario mapping with its ``name``, as ``grid scenario`` writes) is a
    suite of one. ``what`` names the input the file was given as in the messages of a file that
    cannot be read (``mars-deploy fsil SUITE.yaml``: the suite file; ``--scenario
    SUITE.yaml::NAME``)."""
    data = read_yaml_file(path, what, "suite")
    if isinstance(data, dict) and "scenarios" not in data and "name" in data:
        where = f"scenario file '{path}'"
        return _unique([scenario_from_dict(c, where) for c in expand_matrix(data, where)], where)
    return _suite_from_data(data, path)


def _unique(scenarios: list[Scenario], where: str) -> list[Scenario]:
    seen: set[str] = set()
    for sc in scenarios:
        if sc.name in seen:
            raise ConfigError(f"{where}: scenario key 'name' repeats '{sc.name}'")
        seen.add(sc.name)
    return scenarios


def _suite_from_data(data: Any, path: str | Path) -> list[Scenario]:
    if not isinstance(data, dict) or "scenarios" not in data:
        raise ConfigError(
            f"suite '{path}' must hold a mapping with a 'scenarios' list (or be one scenario "
            "with its 'name')"
        )
    for key in data:
        if key not in SUITE_KEYS:
            allowed = ", ".join(SUITE_KEYS)
            raise ConfigError(f"suite '{path}': unknown key '{key}' (allowed: {allowed})")
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise ConfigError(f"suite '{path}': key 'defaults' must be a mapping")
    items = data["scenarios"]
    if not isinstance(items, list) or not items:
        raise ConfigError(f"suite '{path}': key 'scenarios' must be a non-empty list")
    out, seen = [], set()
    for i, item in enumerate(items):
        where = f"suite '{path}' scenarios[{i}]"
        if not isinstance(item, dict):
            raise ConfigError(f"{where} must be a mapping")
        if "name" not in item:
            raise ConfigError(f"{where}: scenario key 'name' is required in a suite")
        for case in expand_matrix(_merge_defaults(defaults, item), where):
            sc = scenario_from_dict(case, where)
            if sc.name in seen:
                raise ConfigError(f"{where}: scenario key 'name' repeats '{sc.name}'")
            seen.add(sc.name)
            out.append(sc)
    return out
