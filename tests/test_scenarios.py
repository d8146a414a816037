"""Selecting scenarios (`fsil -k`): tags on scenarios and in a suite's defaults, pytest's -k
expression over names and tags, and bad input refused naming the key or the expression."""

import pytest

from sim_core.config import ConfigError, load_config
from sim_core.scenario import load_suite, scenario_from_dict, select

SUITE = """\
defaults: {tags: [graph]}
scenarios:
  - {name: nominal, tags: [design_point]}
  - {name: gust_high, tags: [gust, dispersion]}
  - {name: gust_high_closed_loop, tags: [gust, closed_loop, dispersion]}
  - {name: pitch_up, tags: [pitch, dispersion]}
  - {name: fault_right_late, tags: [fault]}
"""


@pytest.fixture
def suite(tmp_path):
    f = tmp_path / "suite.yaml"
    f.write_text(SUITE)
    return load_suite(f)


def _names(scenarios) -> list[str]:
    return [sc.name for sc in scenarios]


def test_a_suite_s_default_tags_come_first_then_the_scenario_s_own(suite):
    assert suite[0].tags == ("graph", "design_point")
    assert suite[2].tags == ("graph", "gust", "closed_loop", "dispersion")
    assert scenario_from_dict({"name": "a"}).tags == ()
    assert scenario_from_dict({"name": "a", "tags": ["x", "x", "y"]}).tags == ("x", "y")


@pytest.mark.parametrize(
    "expr, names",
    [
        (None, ["nominal", "gust_high", "gust_high_closed_loop", "pitch_up", "fault_right_late"]),
        ("gust", ["gust_high", "gust_high_closed_loop"]),  # a tag
        ("LATE", ["fault_right_late"]),  # a part of a name, case-insensitive
        ("gust and not closed_loop", ["gust_high"]),
        ("dispersion and not (gust or pitch)", []),
        ("pitch or design_point", ["nominal", "pitch_up"]),  # in the suite's order
        ("not graph", []),
        ("graph and not dispersion and not fault", ["nominal"]),
        ("(gust or pitch) and dispersion", ["gust_high", "gust_high_closed_loop", "pitch_up"]),
        ("not not fault", ["fault_right_late"]),
    ],
)
def test_k_selects_by_tag_or_name_with_and_or_not(suite, expr, names):
    if names:
        assert _names(select(suite, expr)) == names
    else:  # selecting nothing is an error naming the expression, the names and the tags
        with pytest.raises(ConfigError, match="selects none of the 5 scenarios") as e:
            select(suite, expr)
        assert "gust_high_closed_loop" in str(e.value) and "closed_loop" in str(e.value)


def test_and_binds_tighter_than_or(suite):
    # pitch or (gust and closed_loop), not (pitch or gust) and closed_loop
    assert _names(select(suite, "pitch or gust and closed_loop")) == [
        "gust_high_closed_loop",
        "pitch_up",
    ]


@pytest.mark.parametrize(
    "expr, needle",
    [
        ("", "empty"),
        ("gust and", "ends where a word"),
        ("(gust", "without its ')'"),
        ("gust)", "unexpected ')'"),
        ("or gust", "'or' where a word"),
        ("gust pitch", "unexpected 'pitch'"),
        ("gust;pitch", "is not a word"),
    ],
)
def test_a_malformed_expression_is_refused_naming_it(suite, expr, needle):
    with pytest.raises(ConfigError, match="-k") as e:
        select(suite, expr)
    assert needle in str(e.value)


@pytest.mark.parametrize(
    "tags, needle",
    [
        ("gust", "must be a list"),
        (["two words"], "'two words'"),
        (["and"], "'and'"),
        ([3], "3"),
    ],
)
def test_a_bad_tag_is_refused_naming_the_key(tags, needle):
    with pytest.raises(ConfigError, match="scenario key 'tags'") as e:
        scenario_from_dict({"name": "a", "tags": tags})
    assert needle in str(e.value)


MATRIX = """\
defaults: {tags: [sweep]}
scenarios:
  - name: calm
  - name: sweep
    seed: {per_case: 4}
    sequencer: closed_loop
    config: {gust.speed_mps: 30.0, initial.height_m: 7000.0}
    matrix:
      gust.speed_mps: [24.0, 36.0]
      dispersions.pitch: [-1, 1]
      fault:
        none: {}
        right_late:
          config: {faults.release_right: {kind: late, late_s: 0.8}}
          expect: {status: failure}
          tags: [fault]
    expect: {events: [{event: contact, count: 0}]}
"""


@pytest.fixture
def matrix(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text(MATRIX)
    return f


def test_a_matrix_expands_to_one_named_case_per_combination(matrix):
    scenarios = load_suite(matrix)
    assert _names(scenarios)[:3] == [
        "calm",
        "sweep[speed_mps=24,pitch=-1,fault=none]",
        "sweep[speed_mps=24,pitch=-1,fault=right_late]",
    ]
    assert len(scenarios) == 1 + 2 * 2 * 2
    late = next(sc for sc in scenarios if sc.name == "sweep[speed_mps=36,pitch=1,fault=right_late]")
    # the axes over the scenario's own keys; a labelled case's fragment merged as defaults are
    assert late.overrides == {
        "gust.speed_mps": 36.0,
        "initial.height_m": 7000.0,
        "faults.release_right.kind": "late",
        "faults.release_right.late_s": 0.8,
    }
    assert late.dispersions == {"pitch": 1.0} and late.sequencer == "closed_loop"
    assert late.expect.status == "failure" and late.expect.events  # both kept
    assert late.tags == ("sweep", "fault")
    cfg = late.config(load_config())
    assert cfg.faults.release_right.late_s == 0.8 and cfg.gust.speed_mps == 36.0


def test_per_case_seeds_differ_and_stay_when_the_matrix_grows(matrix, tmp_path):
    seeds = {sc.name: sc.seed for sc in load_suite(matrix)}
    assert seeds["calm"] is None
    assert len({s for n, s in seeds.items() if n != "calm"}) == 8  # each case its own
    grown = tmp_path / "grown.yaml"
    grown.write_text(MATRIX.replace("[24.0, 36.0]", "[20.0, 24.0, 36.0]"))
    again = {sc.name: sc.seed for sc in load_suite(grown)}
    assert len(again) == 1 + 12 and all(again[n] == s for n, s in seeds.items())
    swapped = tmp_path / "swapped.yaml"  # the axes in another order: the same seeds
    swapped.write_text(
        MATRIX.replace("      gust.speed_mps: [24.0, 36.0]\n", "").replace(
            "      dispersions.pitch: [-1, 1]\n",
            "      dispersions.pitch: [-1, 1]\n      gust.speed_mps: [24.0, 36.0]\n",
        )
    )
    turned = {sc.name: sc.seed for sc in load_suite(swapped)}
    assert "sweep[pitch=-1,speed_mps=24,fault=none]" in turned
    assert sorted(turned.values(), key=str) == sorted(seeds.values(), key=str)
    common = tmp_path / "common.yaml"
    common.write_text(MATRIX.replace("seed: {per_case: 4}", "seed: 4"))
    assert {sc.seed for sc in load_suite(common)} == {None, 4}  # common random numbers


def test_k_picks_matrix_cases_by_their_labels(matrix):
    chosen = select(load_suite(matrix), "pitch=1 and fault=none")
    assert _names(chosen) == [
        "sweep[speed_mps=24,pitch=1,fault=none]",
        "sweep[speed_mps=36,pitch=1,fault=none]",
    ]


def test_a_matrix_case_is_named_for_simulate_and_a_matrix_file_lists_its_cases(matrix, tmp_path):
    from sim_core.scenario import load_scenario_ref

    sc = load_scenario_ref(f"{matrix}::sweep[speed_mps=24,pitch=-1,fault=none]")
    assert sc.overrides["gust.speed_mps"] == 24.0
    one = tmp_path / "one.yaml"
    one.write_text("name: s\nmatrix: {initial.pitch_deg: [-5, 5]}\n")
    with pytest.raises(ConfigError, match=r"is a matrix of 2 scenarios; name one as") as e:
        load_scenario_ref(one)
    assert "s[pitch_deg=-5], s[pitch_deg=5]" in str(e.value)
    assert _names(load_suite(one)) == ["s[pitch_deg=-5]", "s[pitch_deg=5]"]


@pytest.mark.parametrize(
    "matrix, needle",
    [
        ("[]", "'matrix' must be a non-empty mapping"),
        ("{gust.speed_mps: []}", "'matrix.gust.speed_mps' has no values"),
        ("{gust.speed_mps: 3}", "must be a list of values or a mapping of labelled cases"),
        ("{fault: {late: 3}}", "'matrix.fault.late' must be a mapping"),
        ("{fault: {late: {name: x}}}", "unknown scenario key 'matrix.fault.late.name'"),
        ("{gust.speed_mpz: [1]}", "gust.speed_mpz"),
        ("{dispersions.wind: [1]}", "no such dispersion"),
        ("{a: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], b: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10],"
         " c: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]}", "1100 cases, more than 1000"),
        ("{initial.pitch_deg: [1, 1.0]}", "values read the same in a case's name (pitch_deg=1)"),
        ("{fault: {a: {}, b: {}}, f: {a: {}}}", None),
    ],
)  # fmt: skip
def test_a_bad_matrix_names_its_key(matrix, needle, tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(f"scenarios:\n  - name: s\n    matrix: {matrix}\n")
    if needle is None:  # labels of different axes may repeat
        assert len(load_suite(f)) == 2
        return
    with pytest.raises(ConfigError) as e:
        for sc in load_suite(f):
            sc.config(load_config())
    assert needle in str(e.value), str(e.value)


def test_a_bad_seed_rule_names_the_key():
    with pytest.raises(ConfigError, match=r"'seed' must be an integer >= 0 or \{per_case: N\}"):
        scenario_from_dict({"name": "a", "seed": {"per_case": -1}})
