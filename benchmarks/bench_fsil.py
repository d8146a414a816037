"""Benchmark: the turnaround of a scenario suite through the node graph, medians over repeats.

* a 20-scenario suite (benchmarks/fsil_suite20.yaml), ``mars-deploy fsil SUITE --rtf 0`` from
  process start until it returns (the graph started once, the nodes reset per scenario): one
  graph, two graphs (``--jobs 2``), one graph with ``--record DIR`` (the simulator recording in
  its process), and one graph with rclpy's SingleThreadedExecutor in every node instead of the
  EventsExecutor (MARSDEPLOY_EXECUTOR=single); with ``--baseline DIR`` also that checkout's
  suite with and without ``--record``, taking turns with this code's;
* the node work as a real-time multiple: the simulator's stepping loop (verdict ``wall_time``) over
  the simulated time, per scenario of the suite (full-length runs only) and for one
  ``mars-deploy graph --rtf 0`` with and without ``--record``;
* where the recorded graph's time goes: each node's CPU time (user + system of all its threads,
  read from /proc while it runs) per simulated second, from two recorded graphs that differ only
  in how long they fly after the last release (2 s and 22 s, so start-up and imports cancel), and
  the real-time multiple that the sum of the nodes' CPU allows on this machine's cores (a bound:
  perfect overlap, no waiting); with ``--baseline DIR`` (a checkout of an earlier commit) the same
  for that code, its runs taking turns with this code's, so a drift of the machine's speed falls
  on both (the nodes import sim_core and marsdeploy_ros from DIR through PYTHONPATH);
* what one message costs, the floor under all of that: one process publishing serialized
  odometries (the simulator's bytes) to a raw subscriber in another, on the loopback profile and
  the contract's stream QoS, each side's CPU per message (user + system, its whole process).

    python benchmarks/bench_fsil.py [--repeat 3] [--baseline DIR]

Writes benchmarks/results_fsil.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from marsdeploy_ros.processes import MODULES, NODES, dds_environment
from results_io import ROOT, write_results

SUITE = ROOT / "benchmarks" / "fsil_suite20.yaml"


def suite_run(domain: int, work: Path, extra: list[str], env: dict | None = None) -> tuple:
    """One ``mars-deploy fsil`` as a user types it; (wall s, parsed --json output)."""
    cmd = [sys.executable, "-m", "sim_core.cli", "fsil", str(SUITE), "--rtf", "0", "--json"]
    cmd += ["--domain-id", str(domain), "--logs", str(work / f"logs{domain}"), *extra]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env, cwd=work)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"fsil exited {out.returncode}: {out.stderr[-2000:]}")
    return wall, json.loads(out.stdout)


SHORT_S, LONG_S = 2.0, 22.0  # s flown after the last release by the two CPU-measuring graphs


MESSAGES = 20000  # messages of the per-message cost
MESSAGE_DOMAIN = 150  # its ROS domains, one a repeat (the graphs' start at 160)
MAX_REPEAT = 5  # the graphs' domains then end at 229 (DOMAIN_MAX 231)
# one side of the per-message cost: "pub" publishes MESSAGES serialized odometries (pausing 0.2 ms
# every 10 so the reader keeps up, as a sample's burst does), "sub" takes them raw; each prints
# its CPU seconds per message
_PINGER = """
import sys, time
import rclpy
from nav_msgs.msg import Odometry
from rclpy.experimental import EventsExecutor
from marsdeploy_ros import qos as Q
from sim_core.interface.messages import Sample
from sim_core.interface.streams import StreamEncoder
side, n = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node("bench_" + side)
if side == "sub":
    got = [0]
    node.create_subscription(Odometry, "/bench/odom", lambda m: got.__setitem__(0, got[0] + 1),
                             Q.STREAM, raw=True)
    ex = EventsExecutor()
    ex.add_node(node)
    while got[0] == 0:
        ex.spin_once(timeout_sec=0.1)
    c0 = time.process_time()
    while got[0] < n:
        ex.spin_once(timeout_sec=0.1)
else:
    pub = node.create_publisher(Odometry, "/bench/odom", Q.STREAM)
    while pub.get_subscription_count() < 1:
        time.sleep(0.05)
    time.sleep(0.5)
    s = Sample([(1.0, 2.0, 3.0)] * 3, [(1.0, 0.0, 0.0, 0.0)] * 3, [(0.0, 0.0, 0.0)] * 3,
               [(0.0, 0.0, 0.0)] * 3, [0.0] * 2, [0.0] * 2, [0.0] * 2, [])
    data = StreamEncoder().odometry(s, 0, 0.0)
    c0 = time.process_time()
    for k in range(n):
        pub.publish(data)
        if k % 10 == 9:
            time.sleep(0.0002)
    cpu = time.process_time() - c0
    from rclpy.duration import Duration
    pub.wait_for_all_acked(Duration(seconds=30))  # every message delivered before this exits
    c0 = time.process_time() - cpu
print((time.process_time() - c0) / n)
"""


def message_cost(domain: int, work: Path) -> dict[str, float]:
    """CPU seconds per message of the publishing and the receiving side (see _PINGER)."""
    env = dds_environment(domain)
    run = [sys.executable, "-c", _PINGER]
    sub = subprocess.Popen(
        [*run, "sub", str(MESSAGES)], stdout=subprocess.PIPE, text=True, env=env, cwd=work
    )
    try:
        pub = subprocess.run(
            [*run, "pub", str(MESSAGES)],
            capture_output=True,
            text=True,
            env=env,
            cwd=work,
            timeout=300,
        )
        out, _ = sub.communicate(timeout=60)
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"message cost: no end within {exc.timeout} s") from None
    finally:
        if sub.poll() is None:
            sub.kill()
            sub.wait()
    if pub.returncode or sub.returncode:
        raise RuntimeError(f"message cost: {pub.stderr[-1000:]}")
    return {"publish_s": float(pub.stdout), "receive_s": float(out)}


def baseline_env(checkout: Path | None) -> dict | None:
    """The environment that runs an earlier checkout's sim_core and nodes (None: this code);
    the processes run outside the repository (cwd: the work folder), so PYTHONPATH decides."""
    if checkout is None:
        return None
    path = f"{checkout}{os.pathsep}{checkout / 'ros2_ws' / 'src' / 'marsdeploy_ros'}"
    return {**os.environ, "PYTHONPATH": path}


def graph_cmd(domain: int, logs: Path, record: bool, *extra: str) -> list[str]:
    """``mars-deploy graph --rtf 0 --json`` as a user types it, logs in ``logs``, recorded to
    ``logs``.mcap when ``record``."""
    cmd = [sys.executable, "-m", "sim_core.cli", "graph", "--rtf", "0", "--json"]
    cmd += ["--domain-id", str(domain), "--logs", str(logs)]
    return cmd + (["--record", f"{logs}.mcap"] if record else []) + list(extra)


def graph_run(domain: int, work: Path, record: bool) -> dict:
    cmd = graph_cmd(domain, work / f"g{domain}", record)
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True, cwd=work)
    return json.loads(out.stdout)


def graph_cpu(
    domain: int, work: Path, after_s: float, env: dict | None = None
) -> tuple[dict[str, float], float]:
    """One recorded ``mars-deploy graph --rtf 0`` flying ``after_s`` after the last release:
    each node's CPU seconds (its last /proc reading, polled every 20 ms) and the simulated time."""
    logs = work / f"cpu{domain}"
    cmd = graph_cmd(
        domain, logs, True, "--set", f"simulation.duration_after_last_release_s={after_s}"
    )
    tick = os.sysconf("SC_CLK_TCK")
    seen: dict[str, float] = {}
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env, cwd=work
    )
    while proc.poll() is None:
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                line = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                if str(logs) not in line:
                    continue
                node = next((n for n, m in MODULES.items() if f"-m {m} " in line), None)
                if node is None:
                    continue
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                seen[node] = (int(fields[11]) + int(fields[12])) / tick
            except (OSError, IndexError, ValueError):
                continue
        time.sleep(0.02)
    out = json.loads(proc.stdout.read())
    if proc.returncode != 0:
        raise RuntimeError(f"graph exited {proc.returncode}")
    return seen, out["t_end"]


def cpu_per_sim_s(domain: int, work: Path, repeat: int, baseline: Path | None = None) -> dict:
    """Each node's CPU seconds per simulated second of a recorded graph (median over repeats);
    with ``baseline``, also that checkout's, the two taking turns."""
    codes = {"current": None} if baseline is None else {"current": None, "baseline": baseline}
    per = {c: {n: [] for n in NODES} for c in codes}
    for k in range(repeat):
        for j, (code, checkout) in enumerate(codes.items()):
            env = baseline_env(checkout)
            d = domain + 4 * k + 2 * j
            short, t_short = graph_cpu(d, work, SHORT_S, env)
            long, t_long = graph_cpu(d + 1, work, LONG_S, env)
            for n in NODES:
                per[code][n].append((long.get(n, 0.0) - short.get(n, 0.0)) / (t_long - t_short))
    out = {}
    for code, values in per.items():
        med = {n: statistics.median(v) for n, v in values.items()}
        total = sum(med.values())
        cores = os.cpu_count() or 1
        out[code] = {
            "cpu_s_per_sim_s": med,
            "total_cpu_s_per_sim_s": total,
            "cores": cores,
            "rtf_bound": cores / total if total > 0 else None,
            "simulator_rtf_bound": 1.0 / med["simulator"] if med["simulator"] > 0 else None,
        }
    return out


def baseline_commit(checkout: Path) -> str:
    out = subprocess.run(
        ["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() or "unknown"


def stepping_rtf(res: dict) -> list[float]:
    """Simulated time / stepping wall time of each full-length scenario (not a contact at 0.02 s)."""
    out = []
    for r in res["scenarios"]:
        v = r["verdict"]
        if v.get("t_end", 0) >= 2.9 and v.get("wall_time"):
            out.append(v["t_end"] / v["wall_time"])
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--baseline", type=Path, help="a checkout of an earlier commit to measure beside this one"
    )
    args = ap.parse_args()
    if not 1 <= args.repeat <= MAX_REPEAT:
        ap.error(f"--repeat {args.repeat}: from 1 to {MAX_REPEAT} (the ROS domains it takes)")
    if args.baseline is not None and not (args.baseline / "sim_core").is_dir():
        ap.error(f"--baseline {args.baseline}: not a checkout of this project (no sim_core/)")
    n = SUITE.read_text().count("- name:")
    res: dict = {"repeat": args.repeat, "scenarios": n, "suite": str(SUITE.relative_to(ROOT))}
    dom = 160
    single_env = {**os.environ, "MARSDEPLOY_EXECUTOR": "single"}
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        suite_run(dom, work, [])  # warm-up: caches, first DDS start
        rows: dict[str, list] = {k: [] for k in ("one", "jobs2", "record", "single_executor")}
        before: dict[str, list] = {"one": [], "record": []}  # the baseline checkout's suite
        base_env = baseline_env(args.baseline)
        rtf_suite: list[float] = []
        rtf_single: list[float] = []
        for _ in range(args.repeat):
            dom += 4
            wall, out = suite_run(dom, work, [])
            rows["one"].append(wall)
            rtf_suite += stepping_rtf(out)
            rows["jobs2"].append(suite_run(dom + 1, work, ["--jobs", "2"])[0])
            rows["record"].append(suite_run(dom + 3, work, ["--record", str(work / "rec")])[0])
            wall, out = suite_run(dom, work, [], single_env)
            rows["single_executor"].append(wall)
            rtf_single += stepping_rtf(out)
            if base_env is not None:
                before["one"].append(suite_run(dom + 2, work, [], base_env)[0])
                rec = ["--record", str(work / "rec-before")]
                before["record"].append(suite_run(dom + 2, work, rec, base_env)[0])
        med = {k: statistics.median(v) for k, v in rows.items()}
        res["suite_s"] = med
        res["per_scenario_s"] = {k: v / n for k, v in med.items()}
        res["record_over_one"] = med["record"] / med["one"]
        if base_env is not None:
            b = {k: statistics.median(v) for k, v in before.items()}
            res["suite_s_baseline"] = {
                "commit": baseline_commit(args.baseline),
                **b,
                "record_over_one": b["record"] / b["one"],
            }
        res["suite_stepping_rtf"] = statistics.median(rtf_suite)
        res["suite_stepping_rtf_single_executor"] = statistics.median(rtf_single)
        graph: dict[str, list] = {"plain": [], "recorded": []}
        for _ in range(args.repeat):
            dom += 4
            for key, rec in (("plain", False), ("recorded", True)):
                v = graph_run(dom + rec, work, rec)
                graph[key].append(v["t_end"] / v["wall_time"])
        res["graph_rtf"] = {k: statistics.median(v) for k, v in graph.items()}
        costs = [message_cost(MESSAGE_DOMAIN + k, work) for k in range(args.repeat)]
        res["message_cost_s"] = {
            k: statistics.median(c[k] for c in costs) for k in ("publish_s", "receive_s")
        }
        cpu = cpu_per_sim_s(dom + 10, work, args.repeat, args.baseline)
        res["recorded_graph_cpu"] = cpu["current"]
        if args.baseline is not None:
            res["recorded_graph_cpu_baseline"] = {
                "commit": baseline_commit(args.baseline),
                **cpu["baseline"],
            }
    path = write_results("benchmarks/results_fsil.json", "benchmarks/bench_fsil.py", res)
    print(json.dumps(res, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
