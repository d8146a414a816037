"""Selecting scenarios (`fsil -k`): tags on scenarios and in a suite's defaults, pytest's -k
expression over names and tags, and bad input refused naming the key or the expression."""

import pytest

from sim_core.config import ConfigError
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
        ("gust,pitch", "is not a word"),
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
