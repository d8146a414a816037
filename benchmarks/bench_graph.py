"""Benchmark: the ROS 2 graph (loopback DDS) as a user waits for it, medians over repeats.

* a whole scenario: ``mars-deploy graph --rtf 0`` from process start until it returns (every node
  stopped, the verdict printed), with and without ``--record`` (the simulator recording in its
  process; then until the MCAP is closed);
* the node work alone: the simulator's stepping loop (its wall time from t = 0 to the end, in the
  verdict), as a real-time multiple of the 3 s simulated;
* real-time factor 1: the achieved /clock rate and its period jitter (|period - 5 ms|, p50 / p99)
  from a recorder node's receive times (``recorder_node``: what another process sees);
* the recordings' MCAP writer alone (serialized Odometry messages, offline).

    python benchmarks/bench_graph.py [--repeat 5]

Writes benchmarks/results_graph.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_io import write_results

from sim_core.interface.contract import CLOCK

SIM_TIME_S = 3.0  # T_SR + 2 s at the design point


def scenario(domain: int, work: Path, record: bool) -> tuple[float, dict]:
    """One ``mars-deploy graph`` as a user types it; (wall s from start to exit, verdict)."""
    cmd = [
        sys.executable,
        "-m",
        "sim_core.cli",
        "graph",
        "--rtf",
        "0",
        "--json",
        "--domain-id",
        str(domain),
        "--logs",
        str(work / f"logs{domain}"),
    ]
    if record:
        cmd += ["--record", str(work / f"run{domain}.mcap")]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True)
    return time.perf_counter() - t0, json.loads(out.stdout)


def clock_periods(path: Path) -> np.ndarray:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        t = [m.log_time for _, ch, m in make_reader(fh).iter_messages(topics=[CLOCK])]
    return np.diff(np.array(t, dtype=np.int64)) * 1e-9


def mcap_throughput(n: int = 20000) -> tuple[float, float]:
    from marsdeploy_ros.qos import STREAM
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from sim_core.interface.mcap_writer import McapRos2Writer

    data = serialize_message(Odometry())
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "t.mcap"
        t0 = time.perf_counter()
        with McapRos2Writer(path) as w:
            w.add_topic("/odom", "nav_msgs/msg/Odometry", [STREAM])
            for k in range(n):
                w.write("/odom", data, log_time_ns=k)
        dt = time.perf_counter() - t0
        return n / dt, n * len(data) / dt / 1e6


def main() -> int:
    from marsdeploy_ros.graph import run_graph

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    res: dict = {"repeat": args.repeat, "sim_time_s": SIM_TIME_S}
    dom = 150
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        scenario(dom, work, record=False)  # warm-up: caches, first DDS start
        rows: dict[str, list] = {
            "scenario_s": [],
            "scenario_recorded_s": [],
            "node_work_s": [],
            "node_work_recorded_s": [],
        }
        for _ in range(args.repeat):
            dom += 2
            wall, v = scenario(dom, work, record=False)
            rows["scenario_s"].append(wall)
            rows["node_work_s"].append(v["wall_time"])
            wall, v = scenario(dom + 1, work, record=True)
            rows["scenario_recorded_s"].append(wall)
            rows["node_work_recorded_s"].append(v["wall_time"])
        med = {k: statistics.median(v) for k, v in rows.items()}
        res.update(med)
        res["node_work_rtf"] = SIM_TIME_S / med["node_work_s"]
        res["node_work_recorded_rtf"] = SIM_TIME_S / med["node_work_recorded_s"]
        res["scenario_rtf"] = SIM_TIME_S / med["scenario_s"]
        res["scenario_recorded_rtf"] = SIM_TIME_S / med["scenario_recorded_s"]
        v = run_graph(
            rtf=1.0,
            domain_id=dom + 10,
            record=str(work / "rt.mcap"),
            log_dir=str(work / "rt"),
            recorder_node=True,  # log times: when another process received each /clock
        )
        p = clock_periods(work / "rt.mcap")
        dev = np.abs(p - 0.005) * 1e3
        res["rtf1"] = {
            "clock_messages": int(len(p) + 1),
            "rate_hz": float(1.0 / np.median(p)),
            "mean_rate_hz": float(len(p) / (p.sum())),
            "jitter_p50_ms": float(np.percentile(dev, 50)),
            "jitter_p99_ms": float(np.percentile(dev, 99)),
        }
    mps, mbps = mcap_throughput()
    res["mcap_write_msgs_per_s"], res["mcap_write_MB_per_s"] = mps, mbps
    path = write_results("benchmarks/results_graph.json", "benchmarks/bench_graph.py", res)
    print(json.dumps(res, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
