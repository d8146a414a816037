"""Reliability of the graph commands (`mars-deploy graph`, `mars-deploy fsil`): flight software
that raises, hangs or commands the impossible is an error of its scenario, never a verdict, and
the suite goes on; the first use of a sequencer is done before its scenario's clock starts; an
external flight software that reads one sensor gets it; runs on one machine keep to their own
ROS domains and their verdicts are their own; every ending stops every process and writes what
it has; bad input is refused before anything starts.

Each test runs its commands in a temporary working directory holding tests/misbehaving_fsw.py
(a user's sequencer module is imported from the working directory) and lets every graph take a
free domain of its own unless it tests the domain rules.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import fresh_domain, require

require("rclpy")
require("marsdeploy_ros")

import misbehaving_fsw as fsw  # noqa: E402
import netcheck as nc  # noqa: E402

from sim_core import load_config, simulate  # noqa: E402
from sim_core.interface import names as N  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FSW_FILE = Path(fsw.__file__)


@pytest.fixture
def work(tmp_path):
    """A working directory with the misbehaving flight software in it."""
    shutil.copy(FSW_FILE, tmp_path / FSW_FILE.name)
    return tmp_path


def _env(extra: dict | None) -> dict:
    """This process's environment without a ROS_DOMAIN_ID (each run draws a free domain), plus
    ``extra``."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    return {**env, **(extra or {})}


def mars_deploy(args, cwd, timeout=300, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", *args],
        cwd=cwd,
        env=_env(env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start(args, cwd, env=None) -> subprocess.Popen:
    env = _env(env)
    return subprocess.Popen(
        [sys.executable, "-m", "sim_core.cli", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def descendants(pid: int) -> set[int]:
    """Every process below ``pid``, at this moment."""
    return set(nc.descendants(pid)) - {pid}


def gone_within(pids: set[int], seconds: float = 10.0) -> set[int]:
    """Wait up to ``seconds`` for every process of ``pids`` to end; those still alive."""
    deadline = time.monotonic() + seconds
    while alive(pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    return alive(pids)


def alive(pids: set[int]) -> set[int]:
    live = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            live.add(p)
    return live


def suite(path: Path, *scenarios: str) -> Path:
    path.write_text("scenarios:\n" + "".join(f"  - {s}\n" for s in scenarios))
    return path


def junit_cases(path: Path) -> dict[str, ET.Element]:
    return {c.get("name"): c for c in ET.parse(path).getroot().iter("testcase")}


# ---- flight software that misbehaves ------------------------------------------------------------
def test_a_raising_sequencer_is_an_error_and_the_suite_goes_on(work):
    """Scenario 1's exception is its own error (JUnit <error> with the exception, its message and
    the user's file:line); the scenarios after it run in a restarted graph as if nothing had
    happened, each with its own time."""
    s = suite(
        work / "s.yaml",
        "{name: boom, sequencer: 'misbehaving_fsw:Boom'}",
        "{name: nominal, expect: {status: success}}",
        "{name: late, config: {deployment.T_SR: 2.0, deployment.F: 0.3}, expect: {status: failure}}",
    )
    out = mars_deploy(["fsil", str(s), "--junit", "r.xml", "--logs", "logs"], work)
    assert out.returncode == 1, out.stdout + out.stderr
    cases = junit_cases(work / "r.xml")
    err = cases["boom"].find("error")
    assert err is not None and cases["boom"].find("failure") is None
    assert err.get("type") == "RuntimeError"
    where = f"misbehaving_fsw.py:{fsw.line_of('BOOM_LINE')}"
    assert "boom" in err.get("message") and where in err.get("message")
    assert "Traceback" in err.text and 'raise RuntimeError("boom")' in err.text
    for name in ("nominal", "late"):
        tags = [child.tag for child in cases[name]]
        assert tags == ["properties", "system-out"], name  # passed: no failure, no error
        assert float(cases[name].get("time")) > 0.2, name  # a real run, not scenario 1's echo
    # the console shows the whole message, the exception first, then its traceback
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("ERROR") and "boom" in ln)
    assert "RuntimeError: boom" in line and where in line
    assert 'raise RuntimeError("boom")' in out.stdout
    # the report's times: each case its own scenario's, the suite their sum, when and where
    root = ET.parse(work / "r.xml").getroot()
    ts = root.find("testsuite")
    assert float(ts.get("time")) == pytest.approx(
        sum(float(c.get("time")) for c in cases.values()), abs=2e-3
    )
    assert float(root.get("time")) > float(ts.get("time"))  # the graphs' start-ups besides
    assert ts.get("timestamp") and ts.get("hostname")
    assert ts.get("errors") == "1" and ts.get("failures") == "0"


# every way the user's code can try to end the process or the loop, and what its error says
ENDINGS = [
    ("Exits", "SystemExit: 0"),
    ("ExitsHard", "os._exit(0) called"),
    ("Interrupts", "KeyboardInterrupt"),
    ("ClosesGenerator", "GeneratorExit"),
]


def test_flight_software_that_ends_the_process_is_an_error_offline(work):
    """simulate --scenario with an expectation that cannot hold: the flight software's exit,
    os._exit, KeyboardInterrupt or GeneratorExit is its error (exit 1, the exception named; with
    --json the error as JSON), never an exit 0 with nothing printed."""
    for cls, needle in ENDINGS:
        sc = work / f"{cls}.yaml"
        sc.write_text(
            f"name: {cls}\nsequencer: 'misbehaving_fsw:{cls}'\nexpect: {{status: success, "
            "margins: {hinge_moment: {min: 1000}}}\n"
        )
        off = mars_deploy(["simulate", "--scenario", str(sc), "--json"], work, timeout=120)
        assert off.returncode == 1, (cls, off.stdout, off.stderr)
        assert needle in off.stderr and f"misbehaving_fsw:{cls}" in off.stderr, cls
        d = json.loads(off.stdout)
        assert d["error"]["kind"] == "flight_software" and needle in d["error"]["text"], cls
        assert d["scenario"] == {"name": cls, "met": False, "error": d["error"]["text"]}
    where = f"misbehaving_fsw.py:{fsw.line_of('EXIT_LINE')}"
    assert where in mars_deploy(["simulate", "--sequencer", "misbehaving_fsw:Exits"], work).stderr


def test_flight_software_that_ends_the_process_is_an_error_at_once_in_the_graph(work):
    """The same four through the graph: each its scenario's flight_software error at once (well
    within its timeout of 100 s), the suite going on to a scenario that meets."""
    s = suite(
        work / "s.yaml",
        *[f"{{name: {c}, sequencer: 'misbehaving_fsw:{c}', timeout: 100}}" for c, _ in ENDINGS],
        "{name: nominal, expect: {status: success}}",
    )
    out = mars_deploy(["fsil", str(s), "--json"], work, timeout=400)
    assert out.returncode == 1, out.stdout + out.stderr
    res = {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}
    for cls, needle in ENDINGS:
        r = res[cls]
        assert r["outcome"] == "error" and r["error"]["kind"] == "flight_software", r
        assert needle in r["message"] and r["time"] < 20.0, r
    assert res["nominal"]["outcome"] == "met"


def test_an_external_flight_software_that_exits_is_node_died_at_once(work):
    """--sequencer-cmd of a program that exits (``true``): each scenario a node_died error at
    once, naming the external program, never a timeout naming healthy nodes."""
    s = suite(work / "s.yaml", "{name: a, timeout: 100}", "{name: b, timeout: 100}")
    out = mars_deploy(["fsil", str(s), "--sequencer-cmd", "true", "--json"], work, timeout=300)
    assert out.returncode == 1, out.stdout + out.stderr
    for r in json.loads(out.stdout)["scenarios"]:
        assert r["outcome"] == "error" and r["error"]["kind"] == N.NODE_DIED, r
        assert "release_sequencer" in r["message"] and "(true)" in r["message"], r
        assert "monitor" not in r["message"] and "recorder" not in r["message"], r
        assert r["time"] < 30.0, r


def test_an_external_flight_software_that_never_answers_is_named_alone(work):
    """--sequencer-cmd 'sleep 1000' (alive, never ready): the scenario's timeout error names the
    release_sequencer alone, the other nodes having answered."""
    s = suite(work / "s.yaml", "{name: a, timeout: 8}")
    out = mars_deploy(["fsil", str(s), "--sequencer-cmd", "sleep 1000", "--json"], work)
    assert out.returncode == 1, out.stdout + out.stderr
    (r,) = json.loads(out.stdout)["scenarios"]
    assert r["outcome"] == "error" and "no ready from release_sequencer (" in r["message"], r
    assert "monitor" not in r["message"] and "never subscribed" in r["message"], r
    assert r["time"] < 8.0 + 5.0


def test_a_hanging_sequencer_is_an_error_within_its_timeout(work):
    """No answer to a /clock is an error of its scenario ("no answer"), reached within the
    scenario's own timeout, start-up included; the next scenario runs normally."""
    s = suite(
        work / "s.yaml",
        "{name: hang, sequencer: 'misbehaving_fsw:Hang', timeout: 8}",
        "{name: nominal, expect: {status: success}}",
    )
    t0 = time.monotonic()
    out = mars_deploy(["fsil", str(s), "--junit", "r.xml", "--json"], work)
    wall = time.monotonic() - t0
    assert out.returncode == 1, out.stdout + out.stderr
    res = {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}
    assert res["hang"]["outcome"] == "error"
    assert res["hang"]["error"]["kind"] == N.NO_ANSWER
    assert "no answer" in res["hang"]["message"]
    assert 5.0 < res["hang"]["time"] < 9.0  # bounded by its timeout
    assert res["nominal"]["outcome"] == "met"
    assert wall < 8.0 + 60.0
    err = junit_cases(work / "r.xml")["hang"].find("error")
    assert err.get("type") == N.NO_ANSWER
    # where it hung, in the error: the sequencer's stack at the timeout (every thread's), and
    # the user's frame in the message
    where = f"misbehaving_fsw.py:{fsw.line_of('HANG_LINE')} in bad"
    assert where in res["hang"]["message"], res["hang"]["message"]
    assert "most recent call first" in err.text
    assert f'misbehaving_fsw.py", line {fsw.line_of("HANG_LINE")} in bad' in err.text
    # its offline rerun honours the scenario's timeout: an error naming the frame, not a hang
    off = mars_deploy(shlex.split(res["hang"]["repro"]["offline"])[1:], work, timeout=120)
    assert off.returncode == 1 and "no answer within 8 s" in off.stderr, off.stderr
    assert where in off.stderr


@pytest.mark.parametrize(
    ("cls", "needle"),
    [
        ("Boom", "RuntimeError: boom"),
        ("FarFuture", "after flight_software.max_time_s"),
        ("NotATime", "not a finite time"),
    ],
)
def test_graph_and_simulate_report_a_flight_software_error(cls, needle, work):
    """The same error offline and in the graph: exit 1, the sequencer named, the reason, and
    for an exception the user's file:line; the graph keeps its logs and says where."""
    spec = f"misbehaving_fsw:{cls}"
    off = mars_deploy(["simulate", "--sequencer", spec], work, timeout=120)
    assert off.returncode == 1, off.stdout + off.stderr
    assert needle in off.stderr and spec in off.stderr
    g = mars_deploy(
        ["graph", "--set", f"flight_software.sequencer={spec}", "--timeout", "60"], work
    )
    assert g.returncode == 1, g.stdout + g.stderr
    assert needle in g.stderr and spec in g.stderr
    if cls == "Boom":
        where = f"misbehaving_fsw.py:{fsw.line_of('BOOM_LINE')}"
        assert where in off.stderr and where in g.stderr
    logs = g.stderr.split("(logs: ")[1].split(")")[0]
    assert Path(logs, "simulator.log").exists()  # kept after a run that went wrong
    shutil.rmtree(logs)


def test_a_hanging_graph_run_is_an_error_not_a_verdict(work):
    t0 = time.monotonic()
    g = mars_deploy(
        ["graph", "--set", "flight_software.sequencer=misbehaving_fsw:Hang", "--timeout", "8"],
        work,
    )
    assert g.returncode == 1, g.stdout + g.stderr
    assert "no answer" in g.stderr and "monitor verdict" not in g.stdout
    assert time.monotonic() - t0 < 8.0 + 30.0


def test_the_first_use_of_a_sequencer_is_done_before_its_clock(work, monkeypatch):
    """A sequencer whose first step takes 8 s (code compiled on first use, imports) in a suite
    that, like the example suite, switches sequencers and records: the release sequencer loads
    and runs each one before any clock starts, so no lockstep answer is late (here bounded at
    5 s per /clock, the old lapse) and each verdict is the offline one."""
    from marsdeploy_ros.fsil import run_suite

    from sim_core.scenario import load_suite

    monkeypatch.chdir(work)
    s = suite(
        work / "s.yaml",
        "{name: nominal}",
        "{name: slow, sequencer: 'misbehaving_fsw:SlowFirstUse'}",
        "{name: closed_loop, sequencer: closed_loop}",
    )
    scenarios = load_suite(s)
    rep = run_suite(
        scenarios,
        load_config(),
        record_dir=str(work / "rec"),
        log_dir=str(work / "logs"),
        extra={"simulator": {"lockstep_timeout": 5.0}},
    )
    by = {r["name"]: r for r in rep.results}
    for sc in scenarios:
        r = by[sc.name]
        assert r["outcome"] == "met", (sc.name, r["message"])
        ref = simulate(sc.config(load_config())).evaluation
        assert r["verdict"]["status"] == ref.status
        assert r["verdict"]["lock_time"] == pytest.approx(ref.lock_time, abs=1e-9)
    assert by["slow"]["time"] < fsw.SLOW_FIRST_STEP_S  # its first step was not in its run
    sim_log = (work / "logs" / "job0" / "simulator.log").read_text()
    assert "no answer" not in sim_log and "lockstep off" not in sim_log


def test_an_external_flight_software_reading_one_sensor(work):
    """Under --sequencer-cmd every sensor is published from t = 0 whoever subscribes, and DDS
    gives no order across topics (an encoder sample may come after the /clock of its time): a
    node built on the client (marsdeploy_fsw) that reads only the encoders releases the right wing
    at the sample the same logic picks offline, in each of five repeats; and the suite starts as
    soon as it is ready."""
    ext = work / "encoder_fsw.py"
    ext.write_text(ENCODER_FSW)
    s = suite(work / "s.yaml", "{name: b, config: {gust.speed_mps: 36.0}, sequencer: closed_loop}")
    cmd = f"{sys.executable} {ext}"
    args = ["fsil", str(s), "--sequencer-cmd", cmd, "--json", "--junit", "r.xml", "--logs", "logs"]
    out = mars_deploy([*args, "--repeat", "5"], work)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "the sequencer of b is not used" in out.stderr  # said, not silently ignored
    res = json.loads(out.stdout)["scenarios"]
    from sim_core.scenario import load_suite

    (sc,) = load_suite(s)
    cfg = sc.config(load_config()).replace(**{"flight_software.sequencer": "fixed"})
    ref = simulate(cfg, sequencer=EncoderTrigger()).flight
    t_right = next(a["t"] for a in ref.actuations if a["wing"] == "right")
    assert 0.1 < t_right < 0.9  # the trigger decides, not a schedule
    assert [r["name"] for r in res] == [f"b[{k}]" for k in range(1, 6)]
    for r in res:
        assert r["outcome"] == "met", r
        assert r["verdict"]["release_time"]["right"] == pytest.approx(t_right, abs=1e-9), r["name"]
    assert float(junit_cases(work / "r.xml")["b[1]"].get("time")) < 20.0


TRIGGER_RAD = 2.6  # rad: the left encoder reading that releases the right wing (about 149 deg)

ENCODER_FSW = f'''
"""An external flight software that reads only /aircraft/encoders, on the client."""
from marsdeploy_fsw import FlightSoftware, run


class Trigger(FlightSoftware):
    sensors = ("encoders",)

    def step(self, t, samples):
        out = [] if "left" in self.released else ["left"]
        if "right" not in self.released and samples["encoders"].position[1] >= {TRIGGER_RAD}:
            out.append("right")
        return out


run(Trigger())
'''


class EncoderTrigger(fsw.Sequencer):
    """The external node's logic as a Sequencer (offline reference)."""

    def reset(self, cfg):
        super().reset(cfg)
        self.sent = set()

    def step(self, frame):
        out = []
        if "left" not in self.sent:
            self.sent.add("left")
            out.append(fsw.ReleaseCommand("left", frame.t))
        if "right" not in self.sent and frame.encoder_angle[1] >= TRIGGER_RAD:
            self.sent.add("right")
            out.append(fsw.ReleaseCommand("right", frame.t))
        return out


# ---- runs side by side ---------------------------------------------------------------------------
def _graph_json(proc: subprocess.Popen, timeout: float = 300) -> tuple[int, dict, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, (json.loads(out) if out.strip().startswith("{") else {}), err


def _alone(F: float) -> dict:
    """What the run of ``F`` gives offline: its status and lock times."""
    cfg = load_config().replace(**{"deployment.F": F})
    r = simulate(cfg)
    return {"status": r.evaluation.status, "lock_time": r.evaluation.lock_time}


@pytest.mark.parametrize("delay", [0.0, 0.4, 1.5])
def test_a_requested_domain_in_use_is_refused(delay, work):
    """`graph --domain-id D` started twice, the second ``delay`` s after the first, with another
    configuration, and a third asking for D through an exported ROS_DOMAIN_ID: one of them takes
    the domain and gives its own configuration's verdict, the others are refused before they
    start anything (exit 2, the domain named)."""
    d = fresh_domain()  # above the range a run draws from: no other test's
    # in real time, each run holds the domain for its start-up and 3 s of flight at least, so the
    # three overlap however slowly a loaded machine starts them (as fast as possible, the first
    # could end before the last asks, and both would rightly win)
    rt = ["--rtf", "1", "--json"]
    runs = {0.7: start(["graph", "--domain-id", str(d), *rt], work)}
    time.sleep(delay)
    runs[0.5] = start(["graph", "--domain-id", str(d), "--F", "0.5", *rt], work)
    runs[0.6] = start(["graph", "--F", "0.6", *rt], work, env={"ROS_DOMAIN_ID": str(d)})
    done = {F: _graph_json(p) for F, p in runs.items()}
    winners = [F for F, (code, _, _) in done.items() if code == 0]
    assert len(winners) == 1, {F: (c, e[-300:]) for F, (c, _, e) in done.items()}
    for F, (code, v, err) in done.items():
        if F in winners:
            ref = _alone(F)
            assert v["status"] == ref["status"], F
            assert v["lock_time"] == pytest.approx(ref["lock_time"], abs=1e-9), F
            assert v["graph"]["domain_id"] == d
        else:
            assert code == 2 and f"ROS domain {d} is in use" in err, (F, err)


def test_runs_started_together_keep_to_their_own_domains(work):
    """Two graphs started at once with different configurations, neither asking for a domain:
    each takes a free one and each verdict is its own configuration's, sample for sample."""
    a = start(["graph", "--json"], work)
    b = start(["graph", "--F", "0.5", "--json"], work)
    (ca, va, ea), (cb, vb, eb) = _graph_json(a), _graph_json(b)
    assert ca == 0 and cb == 0, ea + eb
    assert va["graph"]["domain_id"] != vb["graph"]["domain_id"]
    for v, F in ((va, 0.7), (vb, 0.5)):
        ref = _alone(F)
        assert v["status"] == ref["status"], F
        assert v["lock_time"] == pytest.approx(ref["lock_time"], abs=1e-9), F
        assert v["samples"] == v["published"]["/truth/loads"], F


def test_runs_sharing_a_domain_never_take_each_others_verdict(work):
    """With --share-domain two runs on one domain: each gives its own configuration's verdict or
    ends as an error naming the other run (interference), never the other's numbers."""
    d = fresh_domain()
    a = start(["graph", "--domain-id", str(d), "--share-domain", "--json"], work)
    time.sleep(0.4)
    b = start(["graph", "--domain-id", str(d), "--share-domain", "--F", "0.5", "--json"], work)
    for (code, v, err), F in ((_graph_json(a), 0.7), (_graph_json(b), 0.5)):
        if code == 0:
            ref = _alone(F)
            assert v["status"] == ref["status"], (F, err)
            assert v["lock_time"] == pytest.approx(ref["lock_time"], abs=1e-9), F
        else:
            assert code == 1 and "another run" in err, err


# ---- every ending stops everything ---------------------------------------------------------------
LONG_SUITE = [f"{{name: s{i}, config: {{deployment.T_SR: {0.5 + 0.1 * i:.1f}}}}}" for i in range(8)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_stops_every_process_and_writes_the_junit(sig, work):
    s = suite(work / "s.yaml", *LONG_SUITE)
    p = start(["fsil", str(s), "--junit", "r.xml", "--logs", "logs"], work)
    deadline = time.monotonic() + 240
    while not list((work / "logs" / "scenarios").glob("*/verdict.json")):
        assert time.monotonic() < deadline and p.poll() is None, p.communicate()
        time.sleep(0.2)
    tree = descendants(p.pid)
    assert tree  # the nodes
    p.send_signal(sig)
    p.communicate(timeout=60)
    assert p.returncode == 128 + sig
    assert not gone_within(tree, 1.0), "left running after fsil exited"
    cases = junit_cases(work / "r.xml")
    assert len(cases) == len(LONG_SUITE)
    skipped = [n for n, c in cases.items() if c.find("skipped") is not None]
    assert skipped and "interrupted" in cases[skipped[0]].find("skipped").get("message")
    assert any(c.find("skipped") is None and c.find("error") is None for c in cases.values())


def tagged(tag: str) -> set[int]:
    """Every live process whose environment carries ``MARSDEPLOY_RUN_TAG=tag``: whatever started
    it and whoever its parent is now (an orphan too)."""
    mark = f"MARSDEPLOY_RUN_TAG={tag}".encode()
    found = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if mark in (d / "environ").read_bytes():
                    found.add(int(d.name))
            except OSError:
                pass
    return alive(found)


SIGNAL_RUNS = 32  # fsil runs, two at a time
# the signal comes within this much of the start: start-up to closing, with room for a slow
# machine (a run that ends first is not signalled: it has been waited for, not slept through)
SIGNAL_WINDOW_S = 9.0


def test_every_node_dies_with_fsil_whatever_the_signal_and_the_moment(work):
    """A stop signal (SIGINT, SIGTERM or SIGHUP, at random) at a random moment of a suite whose
    second scenario ends in an error (so the moments include the start-up, a scenario, the
    restart after the error, the scenarios after it and the closing): fsil exits with 128 + the
    signal (or, if it had finished first, its own code), and no process of the run is left, its
    parent alive or not (each run's processes are found by a tag in their environment)."""
    s = suite(
        work / "s.yaml",
        "{name: a, config: {deployment.T_SR: 0.5}}",
        "{name: boom, sequencer: 'misbehaving_fsw:Boom'}",
        "{name: b}",
    )
    rng = random.Random(20261223)
    plans = [
        (
            rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGHUP]),
            rng.uniform(0, SIGNAL_WINDOW_S),
        )
        for _ in range(SIGNAL_RUNS)
    ]
    problems: list[str] = []

    def one(k: int, sig: int, delay: float) -> None:
        tag = uuid.uuid4().hex
        p = start(["fsil", str(s), "--jobs", str(1 + k % 2)], work, env={"MARSDEPLOY_RUN_TAG": tag})
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=delay)  # a run that ends first is one that finished (exit 1)
        if p.returncode is None:
            p.send_signal(sig)
        p.communicate(timeout=120)
        left = tagged(tag)
        # 128 + sig; 1: it had finished (the error scenario); -sig: it had not yet set up its
        # handlers (Python's start-up), and so had started nothing
        if left or p.returncode not in (128 + sig, 1, -sig):
            what = f"run {k}: {signal.Signals(sig).name} at {delay:.2f} s: exit {p.returncode}"
            problems.append(what + (f", left running: {sorted(left)}" if left else ""))
            for pid in left:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)

    for k in range(0, SIGNAL_RUNS, 2):
        pair = [threading.Thread(target=one, args=(i, *plans[i])) for i in (k, k + 1)]
        for t in pair:
            t.start()
        for t in pair:
            t.join()
    assert not problems, problems


STUCK_NODE = """
from rclpy.node import Node
from marsdeploy_ros.common import run_node

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck")
        print("ready", flush=True)

    def close(self):
        print("closing", flush=True)
        while True:  # a closing that spins (a DDS shutdown that never ends, say)
            pass

raise SystemExit(run_node(Stuck))
"""


def test_a_node_stuck_in_its_closing_ends_itself(work):
    """A node ignores stop signals while it closes (so that a second one cannot cut its files
    short), but a closing that hangs ends the process after CLOSE_LIMIT_S: a node whose parent
    died meanwhile, and so will never get the parent's SIGKILL, cannot live on."""
    from marsdeploy_ros.common import CLOSE_LIMIT_S, EXIT_CLOSE_STUCK

    script = work / "stuck_node.py"
    script.write_text(STUCK_NODE)
    p = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    assert p.stdout.readline().strip() == "closing"
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):  # ignored while it closes
        p.send_signal(sig)
    out, _ = p.communicate(timeout=CLOSE_LIMIT_S + 20)
    assert p.returncode == EXIT_CLOSE_STUCK, out
    assert CLOSE_LIMIT_S - 1.0 < time.monotonic() - t0 < CLOSE_LIMIT_S + 10.0
    assert "closing took over" in out


LEFT_BEHIND = """
import os, sys
from pathlib import Path
from marsdeploy_ros.processes import Graph

deaf = [sys.executable, "-c", "import signal, time; signal.signal(signal.SIGTERM, "
        "signal.SIG_IGN); print('up', flush=True); time.sleep(1000)"]
g = Graph({}, Path("unused.yaml"), dict(os.environ), Path(sys.argv[1]), ("release_sequencer",),
          {"release_sequencer": deaf})
print(g.procs["release_sequencer"].pid, flush=True)
# ends without stopping its graph (as an exception between two graphs would)
"""


def test_a_node_left_running_is_killed_when_its_parent_exits(work):
    """A node process that its graph never stopped (here one that even ignores the SIGTERM it
    gets when its parent dies) is killed as the process that started it exits."""
    script = work / "left_behind.py"
    script.write_text(LEFT_BEHIND)
    out = subprocess.run(
        [sys.executable, str(script), str(work)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    pid = int(out.stdout.split()[0])
    assert not gone_within({pid}, 2.0), "left running after its parent exited"


def test_a_killed_graph_leaves_no_node(work):
    """SIGTERM to `graph` stops its nodes; SIGKILL too (each node dies with it)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        p = start(["graph", "--rtf", "1", "--logs", f"logs{sig}"], work)
        deadline = time.monotonic() + 120
        while "F=" not in _read(work / f"logs{sig}" / "simulator.log"):
            assert time.monotonic() < deadline and p.poll() is None, p.communicate()
            time.sleep(0.2)
        tree = descendants(p.pid)
        p.send_signal(sig)
        p.communicate(timeout=60)
        # SIGTERM: stopped before graph exits; SIGKILL: each node gets SIGTERM as its parent dies
        assert not gone_within(tree, 1.0 if sig == signal.SIGTERM else 10.0), sig


def _read(p: Path) -> str:
    try:
        return p.read_text()
    except OSError:
        return ""


def test_a_node_killed_mid_suite_is_that_scenarios_error(work):
    s = suite(work / "s.yaml", *LONG_SUITE[:4])
    p = start(["fsil", str(s), "--rtf", "1", "--json", "--logs", "logs"], work)
    deadline = time.monotonic() + 240
    while not list((work / "logs" / "scenarios").glob("*/verdict.json")):
        assert time.monotonic() < deadline and p.poll() is None, p.communicate()
        time.sleep(0.2)
    time.sleep(0.5)
    monitor = next(
        pid for pid in descendants(p.pid) if "monitor_node" in _read(Path(f"/proc/{pid}/cmdline"))
    )
    os.kill(monitor, signal.SIGKILL)
    out, err = p.communicate(timeout=400)
    res = json.loads(out)["scenarios"]
    killed = [r for r in res if r["outcome"] == "error"]
    assert len(killed) == 1 and killed[0]["error"]["kind"] == N.NODE_DIED, err
    assert "monitor" in killed[0]["message"]
    assert [r["outcome"] for r in res].count("met") == len(res) - 1


def test_no_leftovers(work, tmp_path_factory):
    """A run without --logs leaves no directory behind when it gave its verdict; a missing
    external program is refused before anything starts."""
    import tempfile

    before = set(Path(tempfile.gettempdir()).glob("marsdeploy-*"))
    g = mars_deploy(["graph"], work)
    assert g.returncode == 0, g.stderr
    assert "not kept" in g.stdout
    s = suite(work / "s.yaml", "{name: a}")
    f = mars_deploy(["fsil", str(s)], work)
    assert f.returncode == 0, f.stderr
    assert set(Path(tempfile.gettempdir()).glob("marsdeploy-*")) == before
    t0 = time.monotonic()
    x = mars_deploy(["fsil", str(s), "--sequencer-cmd", "/nonexistent/bin"], work, timeout=60)
    assert x.returncode == 2 and "/nonexistent/bin" in x.stderr
    assert time.monotonic() - t0 < 20.0


def test_every_output_is_where_it_was_asked_and_points_nowhere_else(work):
    """--junit into a missing directory is made (as pytest does) with the umask's mode; a report
    without --logs keeps its logs inside it, so its links still resolve once the folder is moved
    (they once pointed at ../../../marsdeploy-fsil-...); graph --scenario shows no recording
    that is deleted when it exits; a graph stopped by a signal names the logs it keeps."""
    import re
    from urllib.parse import unquote

    s = suite(work / "s.yaml", "{name: a, expect: {status: success}}")
    old = os.umask(0o022)
    try:
        f = mars_deploy(["fsil", str(s), "--junit", "out/x/r.xml", "--report", "rep"], work)
    finally:
        os.umask(old)
    assert f.returncode == 0, f.stderr
    assert (work / "out" / "x" / "r.xml").stat().st_mode & 0o777 == 0o644
    shutil.move(work / "rep", work / "moved")
    links = re.findall(r'href="([^"#]+)"', (work / "moved" / "report.html").read_text())
    assert links and all((work / "moved" / unquote(h)).exists() for h in links), links
    assert all(not h.startswith("..") for h in links), links

    g = mars_deploy(["graph", "--scenario", f"{s}::a", "--json"], work)
    assert g.returncode == 0, g.stderr
    assert json.loads(g.stdout)["graph"]["recording"] is None

    p = subprocess.Popen(
        [sys.executable, "-m", "sim_core.cli", "graph", "--rtf", "0.1"],
        cwd=work, env=_env(None), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(8.0)  # the nodes are up, the run 30 s long at a tenth of real time
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    m = re.search(r"the run's logs are kept in (\S+)", err)
    assert m and Path(m.group(1)).is_dir(), err
    assert list(Path(m.group(1)).glob("*.log")), m.group(1)
    shutil.rmtree(m.group(1))


# ---- bad input, refused before anything starts ---------------------------------------------------
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["graph", "--rtf", "nan"], "--rtf"),
        (["graph", "--rtf", "inf"], "--rtf"),
        (["graph", "--timeout", "-1"], "--timeout"),
        (["graph", "--timeout", "0"], "--timeout"),
        (["graph", "--timeout", "nan"], "--timeout"),
        (["graph", "--record", "/tmp"], "--record"),
        (["graph", "--record", "/proc/x.mcap"], "--record"),
        (["graph", "--logs", "/proc/x"], "--logs"),
        (["graph", "--set", "flight_software.sequencer=nomodule:X"], "nomodule"),
        (["graph", "--domain-id", "232"], "--domain-id"),
        (["graph", "--dds-profile", "/nonexistent.xml"], "--dds-profile"),
        (["fsil", "SUITE", "--sequencer", "misbehaving_fsw:Nope"], "has no 'Nope'"),
        (["fsil", "SUITE", "--sequencer", "nomodule:X"], "no module named 'nomodule'"),
        (["fsil", "SUITE", "--junit", "/proc/x.xml"], "--junit"),
        (["fsil", "SUITE", "--jobs", "0"], "--jobs"),
        (["fsil", "SUITE", "--timeout", "0"], "--timeout"),
    ],
)
def test_bad_input_is_refused_before_anything_starts(args, needle, work):
    s = suite(work / "s.yaml", "{name: a}")
    args = [str(s) if a == "SUITE" else a for a in args]
    t0 = time.monotonic()
    out = mars_deploy(args, work, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert needle in out.stderr
    assert "internal error" not in out.stderr
    assert time.monotonic() - t0 < 20.0  # no graph was started


def test_every_node_refuses_a_parameter_it_does_not_declare(tmp_path):
    """rclpy drops an undeclared parameter silently; the nodes refuse it (exit 2 naming it), and
    the shipped parameters file holds only parameters its nodes declare."""
    import yaml
    from marsdeploy_ros.processes import MODULES, data_file, dds_environment

    shipped = yaml.safe_load(data_file("deployment.yaml").read_text())
    for node, module in MODULES.items():
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                module,
                "--ros-args",
                "--params-file",
                str(data_file("deployment.yaml")),
                "-p",
                "no_such_parameter:=1.0",
                "-p",
                f"output:={tmp_path / 'x.mcap'}",
            ],
            env=dds_environment(),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == 2, (node, out.stderr)
        assert "no_such_parameter" in out.stderr, node
        declared = out.stderr.split("(its parameters: ")[1].split(")")[0].split(", ")
        for key in shipped.get(node, {}).get("ros__parameters", {}):
            assert key in declared, (node, key)
