"""Benchmark: the ROS 2 graph (loopback DDS), medians over repeats.

* real-time factor 1: achieved /clock rate and its period jitter (p50 / p99 of |period - 5 ms|),
  from the recorder's receive times in the MCAP file;
* real-time factor 0: the real-time multiple (3 s of sim time / simulator wall time) with the
  release sequencer in the loop: simulator + sequencer; + monitor; + monitor and recorder;
* MCAP write throughput of the recorder's writer (serialized Odometry messages, offline).

    python benchmarks/bench_graph.py [--repeat 3]

Prints Markdown and writes benchmarks/results_graph.json.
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


def sim_and_sequencer(domain: int, log_dir: Path) -> float:
    """Simulator + sequencer only, real-time factor 0; returns the simulator's wall time (s)."""
    from marsdeploy_ros.graph import dds_environment

    env = dds_environment(domain)
    seq = subprocess.Popen([sys.executable, "-m", "marsdeploy_ros.sequencer_node"], env=env,
                           stdout=open(log_dir / "seq.log", "w"), stderr=subprocess.STDOUT)  # fmt: skip
    try:
        out = subprocess.run(
            [sys.executable, "-m", "marsdeploy_ros.simulator_node", "--ros-args", "-p",
             "real_time_factor:=0.0", "-p", "wait_for:=['release_sequencer']"],
            env=env, capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
    finally:
        seq.terminate()
        seq.wait(10)
    line = next(x for x in (out.stdout + out.stderr).splitlines() if "finished at" in x)
    return float(line.split(" in ")[1].split(" s wall")[0])


def clock_periods(path: Path) -> np.ndarray:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        t = [m.log_time for _, ch, m in make_reader(fh).iter_messages(topics=["/clock"])]
    return np.diff(np.array(t, dtype=np.int64)) * 1e-9


def mcap_throughput(n: int = 20000) -> tuple[float, float]:
    from marsdeploy_ros.contract import STREAM
    from marsdeploy_ros.mcap_recording import McapRos2Writer
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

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
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    res: dict = {"repeat": args.repeat}
    dom = 150
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        walls = {"sim+sequencer": [], "+monitor": [], "+monitor+recorder": []}
        for k in range(args.repeat):
            dom += 3
            walls["sim+sequencer"].append(sim_and_sequencer(dom, d))
            walls["+monitor"].append(
                run_graph(rtf=0.0, domain_id=dom + 1, log_dir=str(d / f"a{k}"))["wall_time"]
            )
            walls["+monitor+recorder"].append(run_graph(rtf=0.0, domain_id=dom + 2, record=str(d / f"r{k}.mcap"),
                                                        log_dir=str(d / f"b{k}"))["wall_time"])  # fmt: skip
        res["rtf0_wall_s"] = {k: statistics.median(v) for k, v in walls.items()}
        res["rtf0_multiple"] = {k: 3.0 / v for k, v in res["rtf0_wall_s"].items()}
        v = run_graph(rtf=1.0, domain_id=dom + 10, record=str(d / "rt.mcap"), log_dir=str(d / "rt"))
        p = clock_periods(d / "rt.mcap")
        dev = np.abs(p - 0.005) * 1e3
        res["rtf1"] = {"clock_messages": int(len(p) + 1), "rate_hz": float(1.0 / np.median(p)),
                       "mean_rate_hz": float(len(p) / (p.sum())),
                       "jitter_p50_ms": float(np.percentile(dev, 50)),
                       "jitter_p99_ms": float(np.percentile(dev, 99)),
                       "sim_wall_s": v["wall_time"]}  # fmt: skip
    mps, mbps = mcap_throughput()
    res["mcap_write_msgs_per_s"], res["mcap_write_MB_per_s"] = mps, mbps
    Path(__file__).with_name("results_graph.json").write_text(json.dumps(res, indent=2) + "\n")
    print("| quantity | value |\n|---|---|")
    for k in walls:
        print(f"| real-time factor 0, {k} | {res['rtf0_wall_s'][k]:.2f} s wall for 3 s, "
              f"{res['rtf0_multiple'][k]:.1f}x real time |")  # fmt: skip
    r = res["rtf1"]
    print(
        f"| real-time factor 1, /clock rate (median period; mean) | {r['rate_hz']:.1f} Hz; "
        f"{r['mean_rate_hz']:.1f} Hz |"
    )
    print(
        f"| real-time factor 1, period jitter p50 / p99 | {r['jitter_p50_ms']:.3f} / "
        f"{r['jitter_p99_ms']:.3f} ms |"
    )
    print(f"| MCAP write (serialized Odometry) | {mps:,.0f} msg/s, {mbps:.1f} MB/s |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
