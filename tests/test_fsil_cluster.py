"""`mars-deploy fsil --scheduler ADDRESS`: a suite on a Dask cluster, each task a node graph on
a domain its worker leases (``marsdeploy_ros.fsil_executors.cluster``).

A local cluster of two worker processes (one thread each, on loopback) runs part of the example
suite and gives the verdicts, margins and misses the local graph gives, one JUnit and every
recording; a worker killed during a scenario makes that scenario ``node_died`` and the rest
still run; bad scheduler options are exit 2.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import GRAPH_MARGIN_TOL, require

require("rclpy")
require("marsdeploy_ros")
require("distributed")

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "examples" / "fsil_suite.yaml"
# a part of the example suite: the corners, a limit, a fault, the closed loop with its events,
# two matrix cases (each kind of expectation once)
SELECT = "t_sr or hinge or fault_never or closed_loop_encoder_dropout or gust_sweep"
MARGINS = ("load_factor", "hinge_moment", "wing_bending")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two local worker processes on loopback, started in a folder holding the flight software
    module of the death test (a worker imports a user's module from its working directory)."""
    import contextlib

    from marsdeploy_ros.fsil_executors.cluster import local_cluster

    d = tmp_path_factory.mktemp("cluster")
    (d / "kills_worker.py").write_text(KILLS_WORKER)
    with contextlib.chdir(d):
        lc = local_cluster(2)
    try:
        yield lc.scheduler_address, d
    finally:
        lc.close()


def fsil(args, cwd, timeout=600) -> subprocess.CompletedProcess:
    """``mars-deploy fsil ARGS``, its graphs on free domains (no ROS_DOMAIN_ID passed on)."""
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", "fsil", *args],
        env={k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"},
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_the_cluster_gives_the_local_graphs_verdicts_and_every_recording(cluster, tmp_path):
    address, _ = cluster
    common = [str(SUITE), "-k", SELECT, "--json", "--record"]
    local = fsil([*common, str(tmp_path / "rec_local"), "--jobs", "2"], tmp_path)
    on = fsil(
        [
            *common,
            str(tmp_path / "rec"),
            "--scheduler",
            address,
            "--junit",
            "c.xml",
            "--chunk",
            "3",
        ],
        tmp_path,
    )
    assert local.returncode == 0, local.stdout[-2000:] + local.stderr[-2000:]
    assert on.returncode == 0, on.stdout[-2000:] + on.stderr[-2000:]
    loc = {r["name"]: r for r in json.loads(local.stdout)["scenarios"]}
    res = json.loads(on.stdout)
    far = {r["name"]: r for r in res["scenarios"]}
    assert list(far) == list(loc) and len(far) >= 8
    for name, r in far.items():
        g = loc[name]
        assert r["executor"] == "cluster" and r["outcome"] == g["outcome"] == "met", name
        assert r["verdict"]["status"] == g["verdict"]["status"], name
        assert r["misses"] == g["misses"], name
        for k in MARGINS:
            assert r["verdict"]["margins"][k] == pytest.approx(
                g["verdict"]["margins"][k], abs=GRAPH_MARGIN_TOL
            ), (name, k)
        assert r["verdict"]["lock_time"] == pytest.approx(g["verdict"]["lock_time"], abs=1e-9)
        # each scenario's recording came back with as many messages of each topic
        assert Path(r["recording"]).parent == tmp_path / "rec"
        assert _counts(r["recording"]) == _counts(g["recording"]), name
    # several tasks, each on a domain of its worker's; one JUnit for all
    assert len(res["jobs"]) == -(-len(far) // 3)
    assert all(j["domain_id"] is not None for j in res["jobs"])
    cases = ET.parse(tmp_path / "c.xml").getroot().findall(".//testcase")
    assert [c.get("name") for c in cases] == list(loc)
    for c in cases:
        props = {p.get("name"): p.get("value") for p in c.find("properties")}
        assert props["executor"] == "cluster"


def _counts(path: str) -> dict[str, int]:
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with open(path, "rb") as fh:
        for _, channel, _ in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


KILLS_WORKER = '''
import os
import signal

from sim_core.interface.sensors import ReleaseCommand
from sim_core.sequencers import Sequencer


class KillsItsWorker(Sequencer):
    """Releases the left wing, then at 0.5 s kills the process that started its node: on a
    cluster, the Dask worker running the scenario."""

    needs_sensors = False

    def reset(self, cfg):
        super().reset(cfg)
        self.left = False

    def step(self, frame):
        if frame.t >= 0.5:
            os.kill(os.getppid(), signal.SIGKILL)
        if not self.left:
            self.left = True
            return [ReleaseCommand("left", frame.t)]
        return []
'''


def test_a_worker_that_dies_is_that_scenarios_node_died_and_the_rest_go_on(cluster, tmp_path):
    address, _ = cluster
    (tmp_path / "kills_worker.py").write_text(KILLS_WORKER)  # checked here, run there
    suite = tmp_path / "s.yaml"
    suite.write_text(
        "scenarios:\n"
        "  - {name: before, expect: {status: success}}\n"
        "  - {name: killed, sequencer: 'kills_worker:KillsItsWorker', timeout: 60}\n"
        "  - {name: after, expect: {status: success}}\n"
        "  - {name: last, config: {deployment.T_SR: 2.0, deployment.F: 0.3}, "
        "expect: {status: failure}}\n"
    )
    out = fsil([str(suite), "--scheduler", address, "--chunk", "4", "--json"], tmp_path)
    assert out.returncode == 1, out.stdout[-2000:] + out.stderr[-2000:]
    res = {r["name"]: r for r in json.loads(out.stdout)["scenarios"]}
    assert res["killed"]["outcome"] == "error"
    assert res["killed"]["error"]["kind"] == "node_died"
    assert "the Dask worker running the scenario died" in res["killed"]["message"]
    assert [res[n]["outcome"] for n in ("before", "after", "last")] == ["met"] * 3


def test_a_signal_stops_every_graph_on_the_workers_and_writes_the_junit(cluster, tmp_path):
    """SIGINT to fsil mid-suite: each task is told to stop, its worker's graph stops (no
    process left below the workers), exit 130, the JUnit written with what did not run as
    skipped."""
    import signal
    import time

    import netcheck as nc
    from distributed import Client

    address, _ = cluster
    with Client(address) as client:
        workers = set(client.run(os.getpid).values())
    argv = ["fsil", str(SUITE), "--scheduler", address, "--junit", "r.xml"]
    p = subprocess.Popen(
        [sys.executable, "-m", "sim_core.cli", *argv],
        cwd=tmp_path,
        env={k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(set(nc.descendants(w)) - {w} for w in workers):
        time.sleep(0.2)  # until a graph runs on a worker
    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    root = ET.parse(tmp_path / "r.xml").getroot()
    assert int(root.find("testsuite").get("skipped")) > 0
    deadline = time.monotonic() + 20
    left = {w: set(nc.descendants(w)) - {w} for w in workers}
    while time.monotonic() < deadline and any(left.values()):
        time.sleep(0.2)
        left = {w: set(nc.descendants(w)) - {w} for w in workers}
    assert not any(left.values()), left


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--scheduler", "bogus"], "--scheduler"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--offline"], "--offline and --scheduler"),
        (["--chunk", "3"], "--chunk needs --scheduler"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--jobs", "2"], "--jobs with --scheduler"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--domain-id", "5"], "--domain-id with"),
    ],
)
def test_bad_scheduler_options_are_exit_2(args, needle, tmp_path):
    out = fsil([str(SUITE), *args], tmp_path, timeout=60)
    assert out.returncode == 2 and needle in out.stderr, out.stderr
