"""`mars-deploy fsil`: a suite through the node graph started once, the nodes reset per scenario.

The example suite (examples/fsil_suite.yaml) meets every expected verdict, each verdict agrees
with the offline simulation of its scenario, the JUnit report has one testcase per scenario and
names the violated limit or the failure reason, every scenario gets its own MCAP, a sequencer in
another process (examples/external_sequencer.py) takes the shipped one's place, and a node on
another configuration is caught per scenario. Loopback DDS, a domain ID per graph.
"""

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import GRAPH_MARGIN_TOL, fresh_domain, require

require("rclpy")
require("marsdeploy_ros")

from marsdeploy_ros.fsil import load_suite, run_suite  # noqa: E402

from sim_core import load_config, simulate  # noqa: E402
from sim_core.cli import main  # noqa: E402
from sim_core.interface import contract as C  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "examples" / "fsil_suite.yaml"
MARGINS = ("load_factor", "hinge_moment", "wing_bending")


def domain(n: int = 1) -> int:
    """Fresh ROS_DOMAIN_IDs (n consecutive ones for --jobs n)."""
    return fresh_domain(n)


@pytest.fixture(autouse=True)
def _in_a_temporary_directory(tmp_path, monkeypatch):
    """fsil keeps its --rerun-failed record under the working directory: not the source tree."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("fsil")
    junit, rec = d / "suite.xml", d / "rec"
    argv = [str(SUITE), "--junit", str(junit), "--record", str(rec), "--jobs", "2"]
    argv += ["--json", "--domain-id", str(domain(2)), "--logs", str(d / "logs")]
    import subprocess

    out = subprocess.run(
        [sys.executable, "-m", "sim_core.cli", "fsil", *argv],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=d,
    )
    return out, junit, rec


def test_example_suite_meets_every_expected_verdict(example_run):
    out, _, _ = example_run
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    res = json.loads(out.stdout)
    assert len(res["scenarios"]) >= 10
    assert all(r["met"] for r in res["scenarios"])
    assert len({r["domain_id"] for r in res["scenarios"]}) == 2  # two graphs, two domains
    assert {r["verdict"]["scenario"] for r in res["scenarios"]} == {
        s.name for s in load_suite(SUITE)
    }


def test_each_verdict_agrees_with_the_offline_simulation(example_run):
    """Status, failure reason, lock times and margins are simulate's for every scenario (the
    margins to conftest.GRAPH_MARGIN_TOL: the same numbers, float rounding aside)."""
    out, _, _ = example_run
    res = {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}
    base = load_config()
    for sc in load_suite(SUITE):
        ref = simulate(sc.config(base)).evaluation
        v = res[sc.name]["verdict"]
        assert v["status"] == ref.status, sc.name
        assert v["failure_reason"] == ref.failure_reason, sc.name
        for w in ("left", "right"):
            if ref.lock_time[w] is None:
                assert v["lock_time"][w] is None, (sc.name, w)
            else:
                assert v["lock_time"][w] == pytest.approx(ref.lock_time[w], abs=1e-9)
        assert v["config"]["agree"] is True
        for k in MARGINS:
            assert v["margins"][k] == pytest.approx(ref.margins[k], abs=GRAPH_MARGIN_TOL), (
                sc.name,
                k,
            )


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory):
    """The example suite as example_run runs it, through the offline loop (fsil --offline)."""
    d = tmp_path_factory.mktemp("fsil_offline")
    junit, rec = d / "suite.xml", d / "rec"
    argv = [str(SUITE), "--offline", "--junit", str(junit), "--record", str(rec), "--jobs", "2"]
    out = subprocess.run(
        [sys.executable, "-m", "sim_core.cli", "fsil", *argv, "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=d,
    )
    return out, junit, rec


# |offline - graph| of an event time (s): both read it from the same run's messages, the graph's
# after a trip through CDR and DDS as float64 (docs/fsil.md, "The suite offline")
EVENT_TIME_TOL = 1e-9


def test_the_suite_offline_gives_the_graphs_verdicts_margins_and_event_times(
    example_run, offline_run
):
    """fsil --offline: every scenario's outcome, status, failure reason, misses, margins (to
    GRAPH_MARGIN_TOL), lock and release times and every event of its recording (to
    EVENT_TIME_TOL) are the graph's; its JUnit says each case ran offline."""
    out, junit, _ = offline_run
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    off = {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}
    graph = {r["name"]: r for r in json.loads(example_run[0].stdout)["scenarios"]}
    assert list(off) == list(graph)
    for name, g in graph.items():
        o = off[name]
        assert (o["executor"], g["executor"]) == ("offline", "graph")
        assert o["outcome"] == g["outcome"] and o["misses"] == g["misses"], name
        ov, gv = o["verdict"], g["verdict"]
        assert (ov["status"], ov["failure_reason"]) == (gv["status"], gv["failure_reason"])
        for k in MARGINS:
            assert ov["margins"][k] == pytest.approx(gv["margins"][k], abs=GRAPH_MARGIN_TOL)
        for key in ("lock_time", "release_time"):
            for w in ("left", "right"):
                if gv[key][w] is None:
                    assert ov[key][w] is None, (name, key, w)
                else:
                    assert ov[key][w] == pytest.approx(gv[key][w], abs=EVENT_TIME_TOL)
        oe, ge = _events(o["recording"]), _events(g["recording"])
        assert set(oe) == set(ge), name
        for ev, times in ge.items():
            assert oe[ev] == pytest.approx(times, abs=EVENT_TIME_TOL), (name, ev)
    cases = ET.parse(junit).getroot().findall(".//testcase")
    assert [c.get("name") for c in cases] == list(graph)
    for c in cases:
        props = {p.get("name"): p.get("value") for p in c.find("properties")}
        assert props["executor"] == "offline", c.get("name")


def _events(path: str) -> dict[str, list[float]]:
    """A recording's events (sim_core.trace's names and times), only its event and command
    topics decoded (the trace's reader decodes every message: a few times slower)."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Header, String

    from sim_core.interface.mcap_reader import read_recording
    from sim_core.trace import trace_from_messages

    types = {C.EVENTS: String, **dict.fromkeys(C.RELEASE.values(), Header)}
    rec = read_recording(path, decode=False)
    msgs = [
        (m.topic, deserialize_message(m.data, types[m.topic]), m.log_ns * 1e-9)
        for m in rec.messages
        if m.topic in types
    ]
    return trace_from_messages(msgs).events


def test_a_reset_scenario_is_a_fresh_graph_run(example_run, tmp_path):
    """The suite's verdict of a scenario run after others equals a graph started for it alone."""
    from marsdeploy_ros.graph import run_graph

    out, _, _ = example_run
    res = {r["name"]: r["verdict"] for r in json.loads(out.stdout)["scenarios"]}
    alone = run_graph(F=0.3, T_SR=2.0, domain_id=domain(), timeout=240, log_dir=str(tmp_path))
    for key in ("status", "margins", "extrema", "lock_time", "release_time", "samples"):
        assert res["t_sr_2.0_f_0.3"][key] == alone[key], key


def test_junit_has_one_testcase_per_scenario(example_run):
    _, junit, _ = example_run
    root = ET.parse(junit).getroot()
    cases = root.findall(".//testcase")
    assert [c.get("name") for c in cases] == [s.name for s in load_suite(SUITE)]
    assert root.find("testsuite").get("failures") == "0"
    hinge = next(c for c in cases if c.get("name") == "hinge_limit_5Nm")
    offline, graph, data = hinge.find("system-out").text.splitlines()
    assert json.loads(data)["status"] == "danger"
    # the one command that reruns it offline, and the one through the graph
    ref = f"{SUITE}::hinge_limit_5Nm"
    assert offline == f"offline: mars-deploy simulate --scenario {ref}"
    assert graph == f"graph: mars-deploy fsil {ref}"
    # what identifies the run, as the testcase's properties
    from sim_core.config import config_hash

    props = {p.get("name"): p.get("value") for p in hinge.find("properties")}
    sc = next(s for s in load_suite(SUITE) if s.name == "hinge_limit_5Nm")
    cfg = sc.config(load_config())
    assert props == {
        "executor": "graph",  # which way the case ran (fsil --offline: "offline")
        "tags": ",".join(sc.tags),
        "seed": str(cfg.sensors.seed),
        "sequencer": cfg.flight_software.sequencer,
        "config_hash": config_hash(cfg),
    }


def test_the_repro_commands_rerun_the_scenario(tmp_path, capsys):
    """Each testcase's two commands, run as they are written, rerun that scenario alone and
    meet its expectation again (SUITE.yaml::NAME for fsil; the base --set carried over)."""
    import shlex

    junit = tmp_path / "r.xml"
    argv = ["fsil", f"{SUITE}::closed_loop", "--junit", str(junit), "--set", "sensors.seed=5"]
    assert main([*argv, "--domain-id", str(domain())]) == 0
    (case,) = ET.parse(junit).getroot().findall(".//testcase")
    lines = case.find("system-out").text.splitlines()
    commands = {k: shlex.split(v) for k, _, v in (ln.partition(": ") for ln in lines[:2])}
    assert commands["offline"][-2:] == ["--set", "sensors.seed=5"]
    assert main(commands["offline"][1:]) == 0
    assert "scenario closed_loop: expectation met" in capsys.readouterr().err
    assert main([*commands["graph"][1:], "--domain-id", str(domain())]) == 0
    assert "1 of 1 scenarios met" in capsys.readouterr().out


def test_one_recording_per_scenario_with_every_message(example_run):
    from mcap.reader import make_reader

    out, _, rec = example_run
    res = json.loads(out.stdout)["scenarios"]
    files = sorted(rec.glob("*.mcap"))
    assert len(files) == len(res)
    for r in res:
        counts = {}
        with open(r["recording"], "rb") as fh:
            for _, channel, _ in make_reader(fh).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
        v = r["verdict"]
        for topic, n in v["published"].items():
            assert counts.get(topic, 0) == n, (r["name"], topic)
        assert counts[C.VERDICT] == 1, r["name"]
        assert counts[C.DIAGNOSTICS] == v["diagnostics_published"], r["name"]
        assert counts[C.ODOM["A"]] == counts[C.CLOCK]  # recorded: the truth is published
        # each scenario's file shows its aircraft: its geometry, the fixed and per-sample transforms
        assert counts[C.GEOMETRY] == counts[C.TF_STATIC] == 1, r["name"]
        assert counts[C.TF] == counts[C.CLOCK], r["name"]
        assert C.SCENARIO not in counts  # the protocol is not part of a recording


def test_junit_failure_names_the_violated_limit(tmp_path):
    suite = tmp_path / "wrong.yaml"
    suite.write_text(
        "scenarios:\n"
        "  - {name: tight, config: {gust.speed_mps: 0.0, limits.hinge_moment_max_Nm: 5.0},"
        " expect: {status: success}}\n"
        "  - {name: no_right, config: {faults.release_right.kind: stuck}, expect: {status: success}}\n"
        "  - {name: ok, config: {gust.speed_mps: 0.0}, expect: {status: success}}\n"
    )
    junit = tmp_path / "r.xml"
    code = main(
        [
            "fsil",
            str(suite),
            "--junit",
            str(junit),
            "--domain-id",
            str(domain()),
            "--logs",
            str(tmp_path / "logs"),
        ]
    )
    assert code == 1
    fails = {
        c.get("name"): c.find("failure").get("message")
        for c in ET.parse(junit).getroot().findall(".//testcase")
        if c.find("failure") is not None
    }
    assert set(fails) == {"tight", "no_right"}
    assert "hinge_moment" in fails["tight"] and "danger" in fails["tight"]
    assert "right wing not locked" in fails["no_right"]


def test_an_external_sequencer_process_runs_the_suite(tmp_path, capsys):
    """--sequencer-cmd: the example flight software, which knows only the topics."""
    suite = tmp_path / "ext.yaml"
    suite.write_text(
        "scenarios:\n"
        "  - {name: nominal}\n"
        "  - {name: late, config: {deployment.T_SR: 2.0}}\n"
        "  - {name: both, config: {faults.both_at_once: true},"
        " expect: {status: failure, failure_contains: contact}}\n"
        "  - {name: held, config: {initial.pitch_deg: 10.0}, expect: {status: success}}\n"
    )
    cmd = f"{sys.executable} {ROOT / 'examples' / 'external_sequencer.py'}"
    code = main(
        [
            "fsil",
            str(suite),
            "--sequencer-cmd",
            cmd,
            "--json",
            "--domain-id",
            str(domain()),
            "--logs",
            str(tmp_path / "logs"),
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.out[-3000:] + out.err[-3000:]
    res = {r["name"]: r["verdict"] for r in json.loads(out.out)["scenarios"]}
    assert res["late"]["release_time"] == {"right": 2.0, "left": 0.0}  # lockstep: exact times
    assert res["nominal"]["release_time"] == {"right": 1.0, "left": 0.0}
    # nose 10 deg up the air holds the left wing past T_SR: the example reads its encoder and
    # waits (the fixed delay would release the right wing into it: contact, examples/fsil_suite)
    assert res["held"]["release_time"]["right"] > 1.5
    log = (tmp_path / "logs" / "job0" / "release_sequencer.log").read_text()
    assert re.search(r"right wing at t = \d\.\d+ s: left encoder 1[5-8]\d\.\d deg", log), log


def test_several_suites_and_a_directory_run_in_one_graph(tmp_path, capsys):
    """Two suite files and a directory of them in one run: one graph for all their scenarios,
    one JUnit testsuite per file, each file's --rerun-failed record its own, each rerun command
    naming the scenario's own file; a name in two suites, a file given twice and an empty
    directory are refused at once."""
    d = tmp_path / "more"
    d.mkdir()
    (tmp_path / "a.yaml").write_text("scenarios:\n  - {name: a1}\n")
    (d / "b.yaml").write_text(
        "scenarios:\n  - {name: b1, config: {deployment.T_SR: 0.0}, expect: {status: success}}\n"
    )
    (d / "c.yml").write_text("scenarios:\n  - {name: c1, config: {deployment.T_SR: 2.0}}\n")
    argv = ["fsil", "a.yaml", str(d), "--json", "--junit", "r.xml", "--domain-id", str(domain())]
    code = main(argv)
    out = capsys.readouterr()
    assert code == 1, out.err  # b1 expects success; both wings at once touch
    res = {r["name"]: r for r in json.loads(out.out)["scenarios"]}
    assert [r["outcome"] for r in res.values()] == ["met", "not met", "met"]
    assert str((d / "b.yaml").resolve()) + "::b1" in res["b1"]["repro"]["graph"]
    root = ET.parse(tmp_path / "r.xml").getroot()
    suites = {s.get("name"): [c.get("name") for c in s.iter("testcase")] for s in root}
    assert suites == {"a": ["a1"], "b": ["b1"], "c": ["c1"]}
    assert root.get("tests") == "3" and root.get("failures") == "1"
    cache = json.loads((tmp_path / ".fsil_cache" / "lastfailed.json").read_text())
    assert cache[str((d / "b.yaml").resolve())] == ["b1"]
    assert cache[str((tmp_path / "a.yaml").resolve())] == []
    assert main(["fsil", "a.yaml", str(d), "--rerun-failed", "--list"]) == 0
    assert capsys.readouterr().out.split()[0] == "b1"
    (d / "dup.yaml").write_text("scenarios:\n  - {name: a1}\n")
    for args, needle in (
        (["a.yaml", str(d)], "scenario 'a1' is in both"),
        (["a.yaml", "a.yaml"], "is given twice"),
        ([str(tmp_path / "empty")], "holds no *.yaml"),
    ):
        (tmp_path / "empty").mkdir(exist_ok=True)
        assert main(["fsil", *args, "--list"]) == 2
        assert needle in capsys.readouterr().err, needle


def test_a_node_on_another_configuration_is_caught_per_scenario(tmp_path):
    scenarios = load_suite(SUITE)[:2]
    results = run_suite(
        scenarios,
        load_config(),
        domain_id=domain(),
        log_dir=str(tmp_path),
        extra={"release_sequencer": {"T_SR": 0.5}},  # its own shorthand: another configuration
    ).results
    for r in results:
        assert not r["met"]
        assert "did not all run" in r["message"] and "release_sequencer" in r["message"]


@pytest.mark.parametrize(
    "text, needle",
    [
        ("scenarios: []\n", "empty"),
        ("scenarios:\n  - {name: a, colour: red}\n", "colour"),
        ("scenarios:\n  - {name: a, expect: {status: fine}}\n", "expect.status"),
        ("scenarios:\n  - {name: a, config: {deployment.FF: 1}}\n", "deployment.FF"),
        ("scenarios:\n  - {name: a, sequencer_fault: late}\n", "sequencer_fault"),
        ("scenarios:\n  - {name: a, config: {faults.release_right.kind: late2}}\n", "kind"),
        ("scenarios:\n  - {name: a}\n  - {name: a}\n", "repeats"),
    ],
)
def test_bad_suite_is_exit_2_naming_the_key(text, needle, tmp_path, capsys):
    suite = tmp_path / "bad.yaml"
    suite.write_text(text)
    assert main(["fsil", str(suite)]) == 2
    assert needle in capsys.readouterr().err


def test_list_prints_the_selected_scenarios_and_starts_no_graph(capsys):
    assert main(["fsil", str(SUITE), "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(load_suite(SUITE)) == 26  # 22 and a matrix of 4 cases
    assert lines[0].split()[:3] == ["nominal", "[design_point,", "events]"]
    assert main(["fsil", str(SUITE), "--list", "-k", "closed_loop and not sensor"]) == 0
    assert [ln.split()[0] for ln in capsys.readouterr().out.splitlines()] == [
        "pitch_plus_10deg_closed_loop",
        "closed_loop",
        "gust_sweep[speed_mps=24,sequencer=closed_loop]",  # a matrix case, by its label
        "gust_sweep[speed_mps=36,sequencer=closed_loop]",
    ]
    sweep = [ln.split() for ln in _listed(capsys, "sequencer=fixed")]
    assert [ln[0] for ln in sweep] == [
        "gust_sweep[speed_mps=24,sequencer=fixed]",
        "gust_sweep[speed_mps=36,sequencer=fixed]",
    ]
    seeds = [ln[ln.index("seed") + 1] for ln in sweep]  # each case its own (seed: per_case)
    assert seeds[0] != seeds[1] and all(s.isdigit() for s in seeds)


def _listed(capsys, expr: str) -> list[str]:
    capsys.readouterr()
    assert main(["fsil", str(SUITE), "--list", "-k", expr]) == 0
    return capsys.readouterr().out.splitlines()


def test_k_that_selects_nothing_is_exit_2_naming_the_tags(capsys):
    assert main(["fsil", str(SUITE), "-k", "no_such_thing"]) == 2
    err = capsys.readouterr().err
    assert "-k 'no_such_thing' selects none of the 26 scenarios" in err and "closed_loop" in err


def test_k_runs_only_the_selected_scenarios_through_the_graph(tmp_path, capsys):
    """`fsil -k`: the graph runs the selection alone, in the suite's order; the JUnit report
    holds only those testcases."""
    junit = tmp_path / "k.xml"
    argv = ["fsil", str(SUITE), "-k", "fault and release and not contact", "--json"]
    argv += ["--junit", str(junit), "--domain-id", str(domain()), "--logs", str(tmp_path / "l")]
    assert main(argv) == 0
    out = capsys.readouterr()
    res = json.loads(out.out)
    assert [s["name"] for s in res["scenarios"]] == ["fault_never_right", "fault_right_late"]
    assert res["met"] == 2 and "selects 2 of the 26 scenarios" in out.err
    cases = ET.parse(junit).getroot().iter("testcase")
    assert [c.get("name") for c in cases] == ["fault_never_right", "fault_right_late"]


def test_maxfail_stops_the_suite_after_that_many_misses(tmp_path, capsys):
    """`fsil --maxfail 1`: the first scenario that misses its expectation ends the suite; the
    one under way is stopped and, with the rest, not run (JUnit: skipped), each saying why;
    exit 1."""
    suite = tmp_path / "s.yaml"
    suite.write_text(
        "scenarios:\n"
        "  - {name: meets, config: {gust.speed_mps: 0.0}, expect: {status: success}}\n"
        "  - {name: misses, expect: {status: danger}}\n"  # the nominal run succeeds
        # 30 s of flight, several seconds of wall time: under way when the limit is reached
        "  - {name: after, config: {simulation.duration_after_last_release_s: 30}}\n"
        "  - {name: last, expect: {status: success}}\n"
    )
    junit = tmp_path / "s.xml"
    argv = ["fsil", str(suite), "--maxfail", "1", "--json", "--junit", str(junit)]
    assert main([*argv, "--domain-id", str(domain()), "--logs", str(tmp_path / "l")]) == 1
    res = {s["name"]: s for s in json.loads(capsys.readouterr().out)["scenarios"]}
    assert [res[n]["outcome"] for n in ("meets", "misses", "after", "last")] == [
        "met",
        "not met",
        "not run",
        "not run",
    ]
    assert res["last"]["message"] == "not run: --maxfail 1 reached"
    skipped = ET.parse(junit).getroot().find("testsuite").get("skipped")
    assert skipped == "2"
    # --rerun-failed: the three that did not meet (missed or not run), recorded under the cwd
    assert json.loads((tmp_path / ".fsil_cache" / "lastfailed.json").read_text()) == {
        str(suite.resolve()): ["after", "last", "misses"]
    }
    argv = ["fsil", str(suite), "--rerun-failed", "--json", "--domain-id", str(domain())]
    assert main([*argv, "--logs", str(tmp_path / "l2")]) == 1
    out = capsys.readouterr()
    ran = {s["name"]: s["outcome"] for s in json.loads(out.out)["scenarios"]}
    assert ran == {"misses": "not met", "after": "met", "last": "met"}
    assert "--rerun-failed selects 3 of the 4 scenarios" in out.err
    assert main(["fsil", str(suite), "--rerun-failed", "--list"]) == 0
    assert capsys.readouterr().out.split() == ["misses", "[]"]


def test_rerun_failed_without_a_recorded_run_is_exit_2(tmp_path, capsys):
    assert main(["fsil", str(SUITE), "--rerun-failed", "--cache-dir", str(tmp_path / "c")]) == 2
    assert "no earlier run of" in capsys.readouterr().err


def test_maxfail_below_1_is_exit_2(capsys):
    assert main(["fsil", str(SUITE), "--maxfail", "0"]) == 2
    assert "--maxfail must be at least 1, got 0" in capsys.readouterr().err


def test_graph_runs_one_scenario_file(tmp_path, capsys):
    """`mars-deploy graph --scenario FILE`: the scenario's overrides and expectation."""
    f = tmp_path / "tight.yaml"
    f.write_text(
        "name: tight\nconfig: {limits.hinge_moment_max_Nm: 5.0}\n"
        "expect: {status: danger, failure_contains: hinge_moment}\n"
    )
    argv = ["graph", "--scenario", str(f), "--json", "--domain-id", str(domain())]
    assert main([*argv, "--logs", str(tmp_path / "logs")]) == 0
    v = json.loads(capsys.readouterr().out)
    assert v["status"] == "danger" and v["scenario"] == {
        "name": "tight",
        "expect": {"status": "danger", "failure_contains": "hinge_moment"},
        "met": True,
        "misses": [],
    }


def test_graph_exits_1_when_the_scenario_is_not_met(tmp_path, capsys):
    """One rule for `simulate --scenario`, `graph --scenario` and `fsil`: a verdict that misses
    the scenario's expectation exits 1 (the verdict is still printed)."""
    f = tmp_path / "wrong.yaml"
    f.write_text("name: wrong\nexpect: {status: failure}\n")  # the nominal run succeeds
    argv = ["graph", "--scenario", str(f), "--domain-id", str(domain())]
    assert main([*argv, "--logs", str(tmp_path / "logs")]) == 1
    out = capsys.readouterr()
    assert "scenario wrong: NOT MET: expected failure; got success" in out.out
    assert "monitor verdict: SUCCESS" in out.out
    assert main(["simulate", "--scenario", str(f)]) == 1


def test_a_run_id_of_decimal_digits_stays_a_string(tmp_path, monkeypatch):
    """A run id is 12 random hex digits, all decimal about once in 280 runs: passed to the
    nodes as a quoted string, else rcl reads it as an integer and every node refuses it."""
    from marsdeploy_ros import processes
    from marsdeploy_ros.processes import _ros_args

    assert _ros_args({"run_id": "507827936062", "x": "it's", "e": ""}) == [
        "-p",
        "run_id:='507827936062'",
        "-p",
        "x:='it''s'",
        "-p",
        "e:=''",
    ]
    monkeypatch.setattr(processes, "new_run_id", lambda: "507827936062")
    scenarios = load_suite(SUITE)[:1]
    rep = run_suite(scenarios, load_config(), domain_id=domain(), log_dir=str(tmp_path / "l"))
    assert rep.results[0]["outcome"] == "met", rep.results[0]["message"]
    assert rep.jobs[0]["run_id"] == "507827936062"


def test_rerun_failed_after_a_run_that_met_everything_runs_nothing(tmp_path, capsys):
    cache = tmp_path / "c"
    cache.mkdir()
    (cache / "lastfailed.json").write_text(json.dumps({str(SUITE.resolve()): []}))
    assert main(["fsil", str(SUITE), "--rerun-failed", "--cache-dir", str(cache)]) == 0
    assert "left nothing to rerun" in capsys.readouterr().err


def test_repeats_are_compared_field_by_field_exactly():
    from marsdeploy_ros.fsil import NOT_MET, check_repeats, repeated

    sc = load_suite(SUITE)[:1]
    runs, base_of = repeated(sc, 3)
    assert [r.name for r in runs] == ["nominal[1]", "nominal[2]", "nominal[3]"]
    assert set(base_of.values()) == {"nominal"} and repeated(sc, 1)[0] == sc

    def result(name, hinge, slack=float("nan"), wall=0.1):
        v = {"status": "danger", "margins": {"hinge_moment": hinge}, "lock_slack_s": slack}
        return {"name": name, "verdict": {**v, "wall_time": wall, "run": name}, "outcome": "met"}

    res = [result("nominal[1]", -34.3), result("nominal[2]", -34.3, wall=9.0)]
    res.append(result("nominal[3]", -34.3 + 1e-12))
    check_repeats(res, base_of)
    assert [r["outcome"] for r in res] == ["met", "met", NOT_MET]  # NaN, wall time, run id: same
    assert res[2]["nondeterministic"] and res[2]["message"].startswith(
        "nondeterministic: differs from nominal[1] in margins.hinge_moment: -34.3 vs"
    )
    # the cause first: a release at another time before the 35 numbers that followed from it
    many = {f"F_ZAw{k}": {"max": k} for k in range(35)}
    a = result("nominal[1]", -34.3)
    a["verdict"].update(release_time={"right": 0.972, "left": 0.0}, extrema=many)
    b = result("nominal[2]", -30.1)
    b["verdict"].update(
        release_time={"right": 0.929, "left": 0.0},
        extrema={k: {"max": v["max"] + 1} for k, v in many.items()},
    )
    check_repeats([a, b], base_of)
    assert b["message"].startswith(
        "nondeterministic: differs from nominal[1] in release_time.right: 0.972 vs 0.929; "
        "margins.hinge_moment: -34.3 vs -30.1; extrema."
    ), b["message"]
    assert b["message"].endswith("and 34 more")


def test_repeat_gives_identical_verdicts_through_two_graphs(tmp_path, capsys):
    """`fsil --repeat 3 --jobs 2`: the repeats of a scenario run on both graphs (dealt round-robin)
    and agree exactly: the graph is in lockstep, whatever the machine's load."""
    argv = ["fsil", str(SUITE), "-k", "closed_loop_encoder_dropout or fault_right_late"]
    argv += ["--repeat", "3", "--jobs", "2", "--json", "--domain-id", str(domain(2))]
    assert main([*argv, "--logs", str(tmp_path / "l")]) == 0
    res = json.loads(capsys.readouterr().out)["scenarios"]
    names = [
        f"{n}[{k}]" for n in ("fault_right_late", "closed_loop_encoder_dropout") for k in (1, 2, 3)
    ]
    assert sorted(r["name"] for r in res) == sorted(names)
    assert {r["job"] for r in res} == {0, 1} and all(r["outcome"] == "met" for r in res)
    assert not any(r.get("nondeterministic") for r in res)


def test_repeat_out_of_range_is_exit_2(capsys):
    assert main(["fsil", str(SUITE), "--repeat", "0"]) == 2
    assert "--repeat must lie in 1..100, got 0" in capsys.readouterr().err


EVENTS_SUITE = """\
defaults: {sequencer: closed_loop}
scenarios:
  - name: closed_loop_on_time
    expect:
      crossings: {left_past_150: {signal: encoder.left, above: 150}}
      events:
        - {event: release.left, within: [0, 0.01]}
        - {event: release.right, after: left_past_150 + 0.05}
        - {event: release_command.right, count: 1}
        - {event: contact, count: 0, between: [release.left, finished]}
      order: [release.left, release.right, lock.left, lock.right]
      holds: [{signal: theta.left, min: 179, max: 181, from: lock.left}]
  - name: closed_loop_too_slow
    expect:
      events: [{event: lock.right, before: 0.5}]
      order: [release.right, release.left]
      holds: [{signal: encoder.right, max: 100, from: release.right}]
"""


def test_events_and_signals_are_checked_through_the_graph_as_offline(tmp_path):
    """Expectations on events, their order and timing, and signals held within bounds: through
    the graph (each scenario recorded, without --record, and its recording read back) they give
    the very misses the offline run gives, each with what was expected, what came and when; the
    console, the JUnit failure and --json say them."""
    from sim_core.recording import simulation_messages
    from sim_core.trace import trace_from_messages

    f = tmp_path / "events.yaml"
    f.write_text(EVENTS_SUITE)
    scenarios = load_suite(f)
    rep = run_suite(scenarios, load_config(), domain_id=domain(), log_dir=str(tmp_path / "l"))
    on_time, too_slow = rep.results
    assert on_time["outcome"] == "met" and on_time["misses"] == [], on_time["message"]
    assert too_slow["outcome"] == "not met"
    result = simulate(scenarios[1].config(load_config()), record_sensors=True)
    offline = scenarios[1].expect.misses(
        {"status": result.evaluation.status}, trace_from_messages(simulation_messages(result))
    )
    assert too_slow["misses"] == [m.to_dict() for m in offline]
    assert [m["expected"].split()[0] for m in too_slow["misses"]] == [
        "lock.right",
        "the",
        "encoder.right",
    ]
    assert all(m["t"] is not None and m["t"] > 0 for m in too_slow["misses"][::2])
    assert Path(too_slow["recording"]).parent == Path(
        tmp_path / "l" / "scenarios" / "001-closed_loop_too_slow"
    )

    from marsdeploy_ros.fsil import junit_xml

    root = ET.fromstring(junit_xml("events", rep.results, rep.wall))
    failure = root.find(".//testcase[@name='closed_loop_too_slow']/failure")
    assert failure.get("message") == too_slow["message"]
    assert failure.text.count("\n") == 2 and "(t = " in failure.text


def test_each_scenario_has_its_own_node_logs(tmp_path):
    """The job's node logs split at each scenario's start: a scenario's folder holds every
    node's lines of that scenario alone, and its result points there."""
    scenarios = load_suite(SUITE)[:2]
    logs = tmp_path / "l"
    rep = run_suite(
        scenarios,
        load_config(),
        domain_id=domain(),
        log_dir=str(logs),
        record_dir=str(tmp_path / "r"),
    )
    names = [sc.name for sc in scenarios]
    for r, name in zip(rep.results, names, strict=True):
        d = Path(r["logs"])
        assert d.parent.name.endswith(name) and d.name == "logs", d
        nodes = {p.name for p in d.iterdir()}
        # recorded in the simulator's process: no recorder node
        assert nodes == {"simulator.log", "monitor.log", "release_sequencer.log"}
        for node in nodes:
            text = (d / node).read_text()
            assert text.count("=== scenario: ") == 1 and f"=== scenario: {name}" in text, node
    assert "finished at t = " in (Path(rep.results[0]["logs"]) / "simulator.log").read_text()
    # the job's log keeps its start-up alone: each scenario's output is kept once
    job_log = (logs / "job0" / "simulator.log").read_text()
    assert "=== scenario: " not in job_log and "in their own logs: " + names[0] in job_log


def test_a_chatty_flight_software_is_capped_per_scenario(tmp_path):
    """A sequencer that prints 20 kB at every sample (12 MB a scenario): its scenario's log keeps
    the first and last halves of SCENARIO_LOG_MAX_BYTES and says what it left out, and the job's
    log holds it no second time."""
    import shutil

    from marsdeploy_ros.fsil_executors import SCENARIO_LOG_MAX_BYTES

    shutil.copy(Path(__file__).with_name("misbehaving_fsw.py"), tmp_path)
    s = tmp_path / "s.yaml"
    s.write_text("scenarios:\n  - {name: chatty, sequencer: 'misbehaving_fsw:Chatty'}\n")
    out = subprocess.run(
        [sys.executable, "-m", "sim_core.cli", "fsil", str(s), "--logs", "logs"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"},
    )  # fmt: skip
    assert out.returncode in (0, 1), out.stderr
    (log,) = (tmp_path / "logs" / "scenarios").glob("*chatty/logs/release_sequencer.log")
    text = log.read_text()
    assert SCENARIO_LOG_MAX_BYTES / 2 < len(text.encode()) < SCENARIO_LOG_MAX_BYTES + 1000
    assert "bytes of this scenario's output left out" in text
    times = [float(m) for m in re.findall(r"^t = ([0-9.]+) ", text, re.M)]
    assert min(times) == 0.0 and max(times) > 2.9  # its first samples and its last kept
    job = tmp_path / "logs" / "job0" / "release_sequencer.log"
    assert job.stat().st_size < 100_000


def test_the_offline_rerun_runs_the_configuration_the_graph_ran(tmp_path):
    """Every command lays the layers the same way (sim_core.scenario.run_config: the defaults,
    --preset, --config, the scenario, then --set and --sequencer): the offline rerun command
    carries this run's options as they are and resolves to the configuration fsil ran, the
    command line winning over what the scenario sets itself; with --sequencer-cmd there is no
    offline rerun."""
    import argparse
    import shlex

    from marsdeploy_ros.fsil import repro_commands
    from marsdeploy_ros.processes import resolve_config

    from sim_core.cli import _load, build_parser
    from sim_core.config import config_hash, parse_set
    from sim_core.scenario import run_config

    suite = tmp_path / "s.yaml"
    suite.write_text(
        "scenarios:\n  - {name: own, sequencer: fixed, seed: 2, dispersions: {gust: 1.0},"
        " config: {deployment.T_SR: 2.0}}\n"
    )
    (sc,) = load_suite(suite)
    over = ["deployment.T_SR=0.5", "sensors.seed=3", "gust.speed_mps=10", "initial.pitch_deg=2"]
    args = argparse.Namespace(
        config=None, preset=None, overrides=over, sequencer="closed_loop", sequencer_cmd=None,
        rtf=0.0,
    )  # fmt: skip
    cmds = repro_commands(args, sc, str(suite))
    offline = shlex.split(cmds["offline"])
    assert offline[4:] == [*(a for o in over for a in ("--set", o)), "--sequencer", "closed_loop"]
    fsil_cfg = run_config(
        sc,
        base=resolve_config(None),
        overrides=parse_set([*over, "flight_software.sequencer=closed_loop"]),
    )
    offline_cfg, _ = _load(build_parser().parse_args(offline[1:]))
    assert config_hash(offline_cfg) == config_hash(fsil_cfg)
    assert offline_cfg.flight_software.sequencer == "closed_loop"  # the command line wins
    assert offline_cfg.deployment.T_SR == 0.5 and offline_cfg.sensors.seed == 3
    assert offline_cfg.gust.speed_mps == 10.0  # over the scenario's gust dispersion
    args.sequencer, args.sequencer_cmd = None, "python my_fsw.py"
    cmds = repro_commands(args, sc, str(suite))
    assert cmds["offline"] is None and "--sequencer-cmd" in cmds["graph"]


def test_set_means_the_same_in_simulate_graph_and_fsil(tmp_path):
    """The same scenario and flags through simulate, graph and fsil: a --set of a value the
    scenario sets itself (the trigger angle of a sequencer of one's own) wins in all three, and
    all three give the same verdict and release times (before, simulate took the --set and the
    graph and fsil the scenario's)."""
    import shutil

    shutil.copy(ROOT / "examples" / "threshold_sequencer.py", tmp_path)
    sc = tmp_path / "sc.yaml"
    sc.write_text(
        "name: late\nsequencer: 'threshold_sequencer:Threshold'\n"
        "config: {flight_software.params: {trigger_deg: 120.0}}\n"
    )
    flags = ["--set", "flight_software.params.trigger_deg=170"]

    def run(*args):
        out = subprocess.run(
            [sys.executable, "-m", "sim_core.cli", *args], cwd=tmp_path, capture_output=True,
            text=True, timeout=300, env={k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"},
        )  # fmt: skip
        assert out.returncode in (0, 1), out.stderr
        return json.loads(out.stdout)

    def right(d: dict) -> float:  # the right wing's release, s
        if "release_time" in d:  # the graph's verdict
            return d["release_time"]["right"]
        return next(e["t"] for e in d["events"] if e["kind"] == "release" and e["wing"] == "right")

    off = run("simulate", "--scenario", str(sc), *flags, "--json")
    off_own = run("simulate", "--scenario", str(sc), "--json")
    g = run("graph", "--scenario", str(sc), *flags, "--json")
    f = run("fsil", str(sc), *flags, "--json")["scenarios"][0]["verdict"]
    assert right(off) > right(off_own) + 0.01  # the command line's 170 deg, not the 120
    assert right(g) == pytest.approx(right(off), abs=1e-9)
    assert right(f) == pytest.approx(right(off), abs=1e-9)
    assert off["status"] == g["status"] == f["status"]
    assert off["lock_time"] == pytest.approx(g["lock_time"]) == f["lock_time"]
    for k, v in off["margins"].items():
        assert g["margins"][k] == pytest.approx(v, abs=GRAPH_MARGIN_TOL) == f["margins"][k]
