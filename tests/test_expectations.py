"""A scenario's expectations beyond its status: ordered events with time windows, counts,
margins and signals held within bounds. Each is checked on a known trace (met and missed, the
message saying what was expected, what came and when), offline on a real run, and on the same
run's recording read back as the graph's runner reads it; bad input names the key."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sim_core.config import ConfigError, load_config
from sim_core.expectations import expectation_from_dict
from sim_core.scenario import scenario_from_dict
from sim_core.trace import Trace, trace_from_messages

# a run as the trace sees it: the left wing released at 0, its encoder past 150 deg at 0.20 s,
# locked at 0.27 s; the right commanded and released at 0.30 s, locked at 1.02 s; ended at 4 s
T = np.round(np.arange(0.0, 4.0001, 0.01), 6)
THETA_L = np.clip(80.0 + 370.0 * T, None, 180.0)  # deg: 180 from 0.27 s
THETA_L[T > 3.0] = 182.5  # a latch that lets the wing drift after 3 s (holds must see it)
TRACE = Trace(
    events={
        "started": [0.0],
        "release_command.left": [0.0],
        "release.left": [0.0],
        "lock.left": [0.27],
        "release_command.right": [0.3],
        "release.right": [0.3],
        "lock.right": [1.02],
        "finished": [4.0],
    },
    signals={"theta.left": (T, THETA_L), "encoder.left": (T, THETA_L.copy())},
)


def misses(expect: dict, verdict: dict | None = None, trace: Trace = TRACE) -> list:
    exp = expectation_from_dict(expect, "scenario 'x'")
    return exp.misses(verdict or {"status": "success", "margins": {}}, trace)


def only(expect: dict, **kw) -> str:
    (m,) = misses(expect, **kw)
    return str(m)


def test_events_within_their_windows_are_met():
    assert (
        misses(
            {
                "crossings": {"left_past_150": {"signal": "encoder.left", "above": 150}},
                "events": [
                    {"event": "release.left", "within": [0, 0.01]},
                    {"event": "lock.left", "before": 1.5},
                    {"event": "release.right", "after": "left_past_150 + 0.05"},
                    {"event": "release_command.left", "count": {"max": 1}},
                    {"event": "contact", "count": 0, "between": ["release.left", "finished"]},
                    {"event": "lock.right", "within": ["release.right + 0.5", "release.right + 1"]},
                ],
                "order": ["release.left", "lock.left", "release.right", "lock.right"],
                "holds": [{"signal": "theta.left", "min": 179, "max": 181, "from": "lock.left",
                           "to": 3.0}],
            }
        )
        == []
    )  # fmt: skip


def test_a_late_event_says_by_how_much_and_when_it_came():
    m = misses({"events": [{"event": "lock.left", "before": 0.25}]})
    assert [x.t for x in m] == [0.27]
    assert str(m[0]) == (
        "expected lock.left at or before 0.2500 s; got lock.left at 0.2700 s, 0.02 s late"
    )


def test_an_early_event_relative_to_a_crossing_is_named_with_the_crossing_s_time():
    text = only(
        {
            "crossings": {"left_past_150": {"signal": "encoder.left", "above": 150}},
            "events": [{"event": "release.right", "after": "left_past_150 + 0.15"}],
        }
    )
    # encoder.left = 80 + 370 t reaches 150 at the sample t = 0.19 (150.3 deg)
    assert "at or after left_past_150 + 0.15 s (0.3400 s)" in text
    assert "release.right at 0.3000 s, 0.04 s early" in text


def test_an_event_that_never_came_says_when_the_run_ended():
    trace = Trace({k: v for k, v in TRACE.events.items() if k != "lock.right"}, TRACE.signals)
    text = only({"events": [{"event": "lock.right", "before": 1.5}]}, trace=trace)
    assert text == (
        "expected lock.right at or before 1.5000 s; got no lock.right (the run ended at 4.0000 s)"
    )
    text = only({"events": [{"event": "lock.right", "after": "lock.left"}]}, trace=trace)
    assert "no lock.right" in text


def test_a_second_release_command_is_counted_with_its_time():
    trace = Trace({**TRACE.events, "release_command.left": [0.0, 0.45]}, TRACE.signals)
    m = misses({"events": [{"event": "release_command.left", "count": {"max": 1}}]}, trace=trace)
    assert str(m[0]) == ("expected at most 1 release_command.left; got 2 (at 0.0000 s, 0.4500 s)")
    assert m[0].t == 0.45  # the first one too many


def test_no_event_between_two_others():
    trace = Trace({**TRACE.events, "contact": [2.5]}, TRACE.signals)
    expect = {"events": [{"event": "contact", "count": 0, "between": ["lock.right", "finished"]}]}
    assert only(expect, trace=trace) == (
        "expected 0 contact between lock.right (1.0200 s) and finished (4.0000 s); "
        "got 1 (at 2.5000 s)"
    )
    expect["events"][0]["between"] = ["release.left", "lock.right"]  # before the contact
    assert misses(expect, trace=trace) == []


def test_order_names_the_pair_that_came_the_wrong_way():
    text = only({"order": ["release.left", "release.right", "lock.left"]})
    assert text == (
        "expected the order release.left < release.right < lock.left; "
        "got lock.left at 0.2700 s before release.right at 0.3000 s"
    )


def test_a_hold_reports_its_first_sample_outside_and_the_farthest():
    m = misses({"holds": [{"signal": "theta.left", "min": 179, "max": 181, "from": "lock.left"}]})
    assert len(m) == 1 and m[0].t == pytest.approx(3.01)
    assert str(m[0]) == (
        "expected theta.left within [179, 181] deg from lock.left (0.2700 s) to finished "
        "(4.0000 s); got 182.5 deg at 3.0100 s (the first of 100 of 374 samples outside, the "
        "farthest 182.5 deg)"
    )


def test_a_signal_miss_carries_what_shows_it():
    """A failed hold carries its signal over its window with its bounds and its first sample
    outside; a miss whose window hangs on a crossing carries the crossing's signal with its
    threshold and the sample that crossed (a report plots them; JSON has them)."""
    from sim_core.expectations import SignalView

    (m,) = misses(
        {"holds": [{"signal": "theta.left", "min": 179, "max": 181, "from": "lock.left"}]}
    )
    assert m.signals == (SignalView("theta.left", 0.27, 4.0, 179, 181, (3.01, 182.5), "hold"),)
    (m,) = misses(
        {
            "crossings": {"left_past_150": {"signal": "encoder.left", "above": 150}},
            "events": [{"event": "release.right", "after": "left_past_150 + 0.15"}],
        }
    )
    (view,) = m.signals
    assert (view.signal, view.lo, view.hi, view.what) == (
        "encoder.left",
        150,
        None,
        "crossing left_past_150",
    )
    assert view.mark == pytest.approx((0.19, 80.0 + 370.0 * 0.19))
    assert (view.t0, view.t1) == (0.0, 4.0)
    d = m.to_dict()["signals"][0]
    assert d["mark"] == list(view.mark) and d["what"] == "crossing left_past_150"
    # a miss about events alone names no signal (and its JSON has no "signals")
    (m,) = misses({"events": [{"event": "lock.right", "before": 0.5}]})
    assert m.signals == () and "signals" not in m.to_dict()


def test_a_sample_without_data_does_not_hold_a_bound():
    enc = THETA_L.copy()
    enc[100] = np.nan  # an encoder dropout at t = 1.00 s
    trace = Trace(TRACE.events, {"encoder.left": (T, enc)})
    text = only({"holds": [{"signal": "encoder.left", "min": 179, "from": "lock.left", "to": 2}]},
                trace=trace)  # fmt: skip
    assert "got no data at 1.0000 s" in text


def test_a_hold_from_an_event_that_never_came_is_not_met():
    trace = Trace({k: v for k, v in TRACE.events.items() if k != "lock.left"}, TRACE.signals)
    text = only({"holds": [{"signal": "theta.left", "min": 179, "from": "lock.left"}]}, trace=trace)
    assert "no lock.left (the run ended at 4.0000 s): the window is not defined" in text


def test_margins_with_their_units():
    verdict = {"status": "danger", "margins": {"hinge_moment": -34.33, "load_factor": 2.2}}
    assert misses({"margins": {"load_factor": {"min": 2.0, "max": 3}}}, verdict) == []
    assert only({"margins": {"hinge_moment": {"min": 2.0}}}, verdict=verdict) == (
        "expected margin hinge_moment >= 2 N m; got -34.33 N m"
    )
    failed = {"status": "failure", "margins": {"hinge_moment": None}}
    assert only({"margins": {"hinge_moment": {"min": 0}}}, verdict=failed) == (
        "expected margin hinge_moment >= 0 N m; got no margin (failure)"
    )


def test_every_miss_is_reported_not_only_the_first():
    verdict = {"status": "danger", "margins": {"hinge_moment": -1.0}, "danger_reasons": []}
    m = misses(
        {
            "status": "success",
            "margins": {"hinge_moment": {"min": 0}},
            "events": [{"event": "lock.left", "before": 0.1}],
        },
        verdict,
    )
    assert [x.expected.split()[0] for x in m] == ["success", "margin", "lock.left"]


@pytest.mark.parametrize(
    "expect, key",
    [
        ({"event": [{"event": "lock.left"}]}, "'expect.event'"),
        ({"events": [{"event": "lock.middle"}]}, "'expect.events[0].event' is 'lock.middle'"),
        ({"events": [{"event": "lock.left", "before": "soon"}]}, "'expect.events[0].before'"),
        ({"events": [{"event": "lock.left", "before": "lock.left * 2"}]}, "not a time"),
        ({"events": [{"event": "lock.left", "before": 1, "count": 1}]}, "not both"),
        ({"events": [{"event": "lock.left", "within": [1]}]}, "within' must be [FROM, TO]"),
        ({"events": [{"event": "lock.left", "count": -1}]}, "'expect.events[0].count'"),
        ({"events": [{"event": "lock.left", "count": {"min": 2, "max": 1}}]}, "above max"),
        ({"events": [{"event": "lock.left", "between": [0, 1]}]}, "between' needs a count"),
        ({"events": "lock.left"}, "'expect.events' must be a list"),
        ({"order": ["lock.left"]}, "two events or more"),
        ({"holds": [{"signal": "theta.middle", "min": 0}]}, "'expect.holds[0].signal'"),
        ({"holds": [{"signal": "theta.left"}]}, "'expect.holds[0]' needs min, max or both"),
        ({"holds": [{"signal": "theta.left", "min": 2, "max": 1}]}, "min 2 is above max 1"),
        ({"margins": {"hinge": {"min": 1}}}, "'expect.margins.hinge': no such margin"),
        ({"margins": {"hinge_moment": {"least": 1}}}, "'expect.margins.hinge_moment.least'"),
        ({"crossings": {"lock.left": {"signal": "theta.left", "above": 1}}}, "not an event"),
        ({"crossings": {"c": {"signal": "theta.left"}}}, "needs one of above or below"),
        (
            {"crossings": {"c": {"signal": "theta.left", "above": "x"}}},
            "'expect.crossings.c.above'",
        ),
        (
            {
                "crossings": {
                    "a": {"signal": "theta.left", "above": 1, "after": "b"},
                    "b": {"signal": "theta.left", "above": 2, "after": "a + 0.1"},
                }
            },
            "start after each other in a ring (a -> b -> a)",
        ),
    ],
)
def test_a_bad_expectation_names_its_key(expect, key):
    with pytest.raises(ConfigError) as e:
        scenario_from_dict({"name": "x", "expect": expect})
    assert "scenario 'x'" in str(e.value) and key in str(e.value), str(e.value)


def test_crossings_may_start_after_an_event_and_name_each_other():
    exp = {
        "crossings": {
            "back_below": {"signal": "theta.left", "below": 180.0, "after": "drifted"},
            "drifted": {"signal": "theta.left", "above": 181.0},
        },
        "events": [
            {"event": "drifted", "within": [3.0, 3.02]},
            {"event": "back_below", "count": 0},
        ],
    }
    assert misses(exp) == []


# ---- a real run: offline, and its recording read back as the graph's runner reads it ----------
SCENARIO = {
    "name": "closed_loop_events",
    "sequencer": "closed_loop",
    "expect": {
        "crossings": {"left_past_150": {"signal": "encoder.left", "above": 150}},
        "events": [
            {"event": "release.left", "within": [0, 0.01]},
            {"event": "lock.left", "before": 1.5},
            {"event": "release.right", "after": "left_past_150 + 0.05"},
            {"event": "release_command.right", "count": 1},
            {"event": "contact", "count": 0},
        ],
        # the right wing follows the left one at 150 deg, before the damper has brought it to
        # its latch (150 deg at 0.27 s, latched at 0.58 s)
        "order": ["release.left", "release.right", "lock.left", "lock.right"],
        "holds": [
            {
                "signal": "theta.left",
                "min": 179,
                "max": 181,
                "from": "lock.left",
            },  # the latch: 0.7 deg
            {"signal": "encoder.left", "min": 150, "from": "lock.left"},
        ],
    },
}


@pytest.fixture(scope="module")
def closed_loop_run():
    from sim_core.simulation import simulate

    sc = scenario_from_dict(SCENARIO)
    return sc, simulate(sc.config(load_config()), record_sensors=True)


def test_the_closed_loop_sequencer_meets_its_events_offline(closed_loop_run):
    from sim_core.recording import simulation_messages

    sc, result = closed_loop_run
    trace = trace_from_messages(simulation_messages(result))
    assert sc.expect.misses({"status": "danger", "margins": {}}, trace) == []
    assert set(trace.events) >= {"started", "release.left", "lock.right", "finished"}
    # commanded for the sample time it was issued at (a stamp, to the ns), released then
    assert trace.events["release_command.right"] == pytest.approx(trace.events["release.right"])


def test_a_recording_gives_the_offline_run_s_trace(closed_loop_run, tmp_path):
    """The graph's runner reads a scenario's events and signals from its recording (decoded
    ROS messages); the offline check reads the same messages as dicts: the traces agree."""
    from sim_core.recording import simulation_messages, write_mcap
    from sim_core.trace import recording_trace

    _, result = closed_loop_run
    offline = trace_from_messages(simulation_messages(result))
    write_mcap(result, tmp_path / "r.mcap")
    read, why = recording_trace(tmp_path / "r.mcap")
    assert why is None
    assert read.events == offline.events
    assert set(read.signals) == set(offline.signals)
    for name, (t, v) in offline.signals.items():
        np.testing.assert_array_equal(read.signals[name][0], t)
        np.testing.assert_allclose(read.signals[name][1], v, rtol=0, atol=1e-9, err_msg=name)


def test_a_saved_trace_reads_back_float_for_float(closed_loop_run, tmp_path):
    """What fsil --offline's worker leaves (save_trace) is the trace it took, bit for bit, and
    no partial file is left beside it."""
    from sim_core.recording import simulation_messages
    from sim_core.trace import load_trace, save_trace

    _, result = closed_loop_run
    trace = trace_from_messages(simulation_messages(result))
    save_trace(trace, tmp_path / "t.npz")
    back = load_trace(tmp_path / "t.npz")
    assert back.events == trace.events and list(back.signals) == sorted(trace.signals)
    for name, (t, v) in trace.signals.items():
        np.testing.assert_array_equal(back.signals[name][0], t)
        np.testing.assert_array_equal(back.signals[name][1], v)  # NaN (no data) kept as NaN
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]


def test_simulate_scenario_reports_each_miss_with_its_time(tmp_path, capsys):
    import yaml

    from sim_core.cli import main

    sc = dict(SCENARIO, expect={"events": [{"event": "lock.right", "before": 0.5}],
                                "order": ["release.right", "release.left"]})  # fmt: skip
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    assert main(["simulate", "--scenario", str(f)]) == 1
    err = capsys.readouterr().err
    assert "scenario closed_loop_events: NOT MET: expected lock.right at or before 0.5000 s" in err
    assert "got lock.right at 1.1" in err and "s late" in err, err
    assert "expected the order release.right < release.left; got release.left at 0.0000 s" in err


def test_a_recording_that_cannot_give_a_trace_says_why(closed_loop_run, tmp_path):
    from sim_core.recording import write_mcap
    from sim_core.trace import recording_trace

    (tmp_path / "not.mcap").write_text("hello")
    assert recording_trace(tmp_path / "not.mcap") == (
        None,
        f"its recording cannot be read: '{tmp_path / 'not.mcap'}' is not an MCAP file (bad magic)",
    )
    write_mcap(closed_loop_run[1], tmp_path / "r.mcap")
    data = (tmp_path / "r.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])  # a recorder killed mid-run
    trace, why = recording_trace(tmp_path / "cut.mcap")
    assert trace is None and "is damaged" in why and "did not finish" in why


def test_simulate_json_lists_the_misses(tmp_path, capsys):
    import json

    import yaml

    from sim_core.cli import main

    sc = dict(
        SCENARIO, expect={"status": "success", "events": [{"event": "lock.left", "after": 1}]}
    )
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    assert main(["simulate", "--scenario", str(f), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)["scenario"]
    assert out["met"] is False and out["expect"]["status"] == "success"
    (miss,) = out["misses"]
    assert miss["expected"] == "lock.left at or after 1.0000 s"
    assert miss["t"] == pytest.approx(0.584, abs=1e-3)  # the left wing's lock


def test_an_event_exactly_at_an_edge_or_beside_another_is_on_time():
    """A stamp (whole ns) against an event's computed float: 0.3 s and 0.30000000000000004 s
    are one instant, for windows, order and counts alike."""
    t_ev = 0.1 + 0.2  # 0.30000000000000004, as a run computes it
    trace = Trace({"release_command.right": [0.3], "release.right": [t_ev], "finished": [3.0]}, {})
    exp = {
        "events": [
            {"event": "release.right", "after": "release_command.right"},
            {"event": "release_command.right", "before": t_ev},
            {"event": "release.right", "within": [0.3, 0.3]},
            {"event": "release.right", "count": 1, "between": [0.3, 0.3]},
        ],
        "order": ["release.right", "release_command.right"],
    }
    assert misses(exp, trace=trace) == []


@pytest.mark.parametrize(
    "exp, needle",
    [
        ({"events": [{"event": "release.right", "within": [1, 0]}]}, "expect.events[0]"),
        (
            {"holds": [{"signal": "theta.left", "min": 0, "from": "finished", "to": "started"}]},
            "expect.holds[0]",
        ),
        (
            {"events": [{"event": "lock.left", "after": "lock.left + 0.2", "before": "lock.left"}]},
            "expect.events[0]",
        ),
        (
            {
                "events": [
                    {"event": "contact", "count": 0, "between": ["finished + 0.1", "lock.left"]}
                ]
            },
            "expect.events[0].between",
        ),
    ],
)
def test_a_window_that_ends_before_it_starts_is_refused_at_load(exp, needle):
    """A window whose start surely comes after its end (`within: [1, 0]`, a hold from finished
    to started: once accepted and then reported as "no sample in that window") is exit 2 at
    load, naming the key; windows that may hold in a run stay accepted."""
    with pytest.raises(ConfigError, match=re.escape(needle) + ".*ends before it starts"):
        expectation_from_dict(exp, "scenario 'x'")
    for ok in (
        {"events": [{"event": "lock.left", "within": [0, 1]}]},
        {"holds": [{"signal": "theta.left", "min": 0, "from": "lock.left", "to": "finished"}]},
        {"holds": [{"signal": "theta.left", "min": 0, "from": "finished", "to": 1.0}]},
        {"events": [{"event": "lock.left", "after": "release.left", "before": "lock.right"}]},
    ):
        expectation_from_dict(ok, "scenario 'x'")
