"""`mars-deploy fsil --offline`: the whole suite through the offline loop, no graph.

Each scenario runs in an offline worker process (``marsdeploy_ros.fsil_executors.offline``) with
the graph's selection, judging, JUnit and report; what the graph gives for the example suite the
offline run gives too (tests/test_fsil.py compares the two). Here: flight software that raises,
ends its process or hangs is its scenario's error and the suite goes on; a worker that dies is
that scenario's ``node_died``; ``-k``, ``--maxfail``, ``--rerun-failed``, ``--repeat`` and
``--report`` work offline; options that only mean something for a graph are refused (exit 2).
No DDS: nothing here starts a node.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import require

require("marsdeploy_ros")

import misbehaving_fsw as fsw  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "examples" / "fsil_suite.yaml"


@pytest.fixture
def work(tmp_path):
    """A working directory with the misbehaving flight software in it."""
    shutil.copy(fsw.__file__, tmp_path / Path(fsw.__file__).name)
    return tmp_path


def fsil(args, cwd, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", "fsil", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def suite(path: Path, *scenarios: str) -> Path:
    path.write_text("scenarios:\n" + "".join(f"  - {s}\n" for s in scenarios))
    return path


def results(out: subprocess.CompletedProcess) -> dict[str, dict]:
    return {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}


def test_flight_software_errors_are_their_scenarios_and_the_suite_goes_on(work):
    """A raise, each way of ending the process, a hang past the scenario's timeout: each its
    own scenario's flight_software error (the exception and the user's line named; the hang
    within its timeout), every scenario after it run by a new worker and met; JUnit <error>s."""
    endings = ["Boom", "Exits", "ExitsHard", "Interrupts", "ClosesGenerator"]
    s = suite(
        work / "s.yaml",
        *[f"{{name: {c}, sequencer: 'misbehaving_fsw:{c}'}}" for c in endings],
        "{name: hang, sequencer: 'misbehaving_fsw:Hang', timeout: 3}",
        "{name: nominal, expect: {status: success}}",
    )
    out = fsil([str(s), "--offline", "--json", "--junit", "r.xml"], work)
    assert out.returncode == 1, out.stdout + out.stderr
    res = results(out)
    needles = {
        "Boom": f"misbehaving_fsw.py:{fsw.line_of('BOOM_LINE')}",
        "Exits": "SystemExit: 0",
        "ExitsHard": "os._exit(0) called",
        "Interrupts": "KeyboardInterrupt",
        "ClosesGenerator": "GeneratorExit",
        "hang": "3 s",
    }
    for name, needle in needles.items():
        r = res[name]
        assert r["outcome"] == "error" and r["executor"] == "offline", r
        assert r["error"]["kind"] in ("flight_software", "no_answer"), r
        assert needle in r["message"], (name, r["message"])
    assert res["hang"]["error"]["kind"] == "no_answer" and res["hang"]["time"] < 10.0
    assert res["nominal"]["outcome"] == "met"
    cases = {c.get("name"): c for c in ET.parse(work / "r.xml").getroot().iter("testcase")}
    assert cases["Boom"].find("error").get("type") == "RuntimeError"
    assert "Traceback" in cases["Boom"].find("error").text
    assert [c.tag for c in cases["nominal"]] == ["properties", "system-out"]


def test_a_worker_that_dies_is_that_scenarios_node_died(work):
    """Flight software that kills its own process takes the worker with it: that scenario is
    node_died, saying the offline worker died and how; the next one runs in a new worker."""
    s = suite(
        work / "s.yaml",
        "{name: killed, sequencer: 'misbehaving_fsw:KillsItsProcess'}",
        "{name: nominal, expect: {status: success}}",
    )
    out = fsil([str(s), "--offline", "--json"], work)
    assert out.returncode == 1, out.stdout + out.stderr
    res = results(out)
    assert res["killed"]["outcome"] == "error"
    assert res["killed"]["error"]["kind"] == "node_died"
    assert "the offline worker died" in res["killed"]["message"]
    assert "SIGKILL" in res["killed"]["message"]
    assert res["nominal"]["outcome"] == "met"


SLOW_FSW = '''
import time
from sim_core.sequencers import FixedDelay


class Slow(FixedDelay):
    """The paper's schedule, 2 s of wall time at its first step: under way for a while."""

    def step(self, frame):
        if frame.t == 0.0:
            time.sleep(2.0)
        return super().step(frame)
'''


def test_k_maxfail_rerun_failed_and_repeat_work_offline(work):
    """-k selects, --maxfail 1 stops at the first miss (the scenario under way and the rest not
    run), --rerun-failed runs those that did not meet, --repeat gives identical verdicts."""
    (work / "slow_fsw.py").write_text(SLOW_FSW)
    s = suite(
        work / "s.yaml",
        "{name: meets, tags: [precheck], expect: {status: success}}",
        "{name: misses, tags: [precheck], expect: {status: danger}}",  # the nominal run succeeds
        "{name: slow, sequencer: 'slow_fsw:Slow', expect: {status: success}}",
        "{name: last, expect: {status: success}}",
    )
    out = fsil([str(s), "--offline", "--json", "-k", "precheck"], work)
    assert out.returncode == 1 and list(results(out)) == ["meets", "misses"], out.stderr
    out = fsil([str(s), "--offline", "--json", "--maxfail", "1"], work)
    res = results(out)
    assert [res[n]["outcome"] for n in res] == ["met", "not met", "not run", "not run"], res
    assert res["last"]["message"] == "not run: --maxfail 1 reached"
    out = fsil([str(s), "--offline", "--json", "--rerun-failed"], work)
    ran = {n: r["outcome"] for n, r in results(out).items()}
    assert ran == {"misses": "not met", "slow": "met", "last": "met"}, out.stderr
    out = fsil([str(s), "--offline", "--json", "-k", "meets", "--repeat", "3"], work)
    assert out.returncode == 0, out.stdout + out.stderr
    res = results(out)
    assert list(res) == ["meets[1]", "meets[2]", "meets[3]"]
    assert len({json.dumps(r["verdict"]["margins"]) for r in res.values()}) == 1


def test_the_report_says_the_suite_ran_offline(work):
    """--report offline: the report's pages, every scenario shown as run offline."""
    s = suite(work / "s.yaml", "{name: nominal, tags: [design], expect: {status: success}}")
    out = fsil([str(s), "--offline", "--report", "rep"], work)
    assert out.returncode == 0, out.stdout + out.stderr
    md = (work / "rep" / "report.md").read_text().splitlines()
    head = next(ln for ln in md if ln.startswith("| scenario"))
    row = next(ln for ln in md if ln.startswith("| [nominal]"))
    cells = dict(zip(head.split(" | "), row.split(" | "), strict=True))
    assert (cells["tags"], cells["ran"], cells["outcome"]) == ("design", "offline", "met")
    page = (work / "rep" / "report.html").read_text()
    assert '<td class="ran">offline</td>' in page


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--sequencer-cmd", "python3 x.py"], "--sequencer-cmd"),
        (["--rtf", "1"], "--rtf"),
    ],
)
def test_graph_only_options_are_refused_offline(args, needle, work):
    s = suite(work / "s.yaml", "{name: nominal}")
    out = fsil([str(s), "--offline", *args], work)
    assert out.returncode == 2 and needle in out.stderr, out.stderr
    assert not (work / ".fsil_cache").exists()  # refused before anything ran
