"""Benchmark: a 200-case matrix suite three ways on this machine, medians over repeats.

* ``mars-deploy fsil SUITE --jobs 2``: two node graphs side by side, local;
* ``mars-deploy fsil SUITE --scheduler ADDRESS``: a local Dask cluster of 2 worker processes
  (one thread each, on loopback, started once before the runs and not timed), each task a node
  graph on its worker (the default task size);
* ``mars-deploy fsil SUITE --offline --jobs 2``: the offline loop, no graph.

Each from process start to exit. The suite is one scenario with a matrix of 10 F by 20 T_SR
values (benchmarks/fsil_matrix200.yaml); every run must give every case a verdict, and the
three ways the same status for each case.

    python benchmarks/bench_fsil_cluster.py [--repeat 3]

Writes benchmarks/results_fsil_cluster.json.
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

from results_io import ROOT, write_results

SUITE = ROOT / "benchmarks" / "fsil_matrix200.yaml"  # 10 F x 20 T_SR cases


def run(work: Path, extra: list[str]) -> tuple[float, dict[str, str]]:
    """One ``mars-deploy fsil`` of the suite: its wall time (s) and each case's status."""
    cmd = [sys.executable, "-m", "sim_core.cli", "fsil", str(SUITE), "--json", *extra]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, cwd=work)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"fsil {extra} exited {out.returncode}: {out.stderr[-2000:]}")
    res = json.loads(out.stdout)
    if res["met"] != len(res["scenarios"]):
        raise RuntimeError(f"fsil {extra}: {res['met']} of {len(res['scenarios'])} met")
    return wall, {r["name"]: r["status"] for r in res["scenarios"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from marsdeploy_ros.fsil_executors.cluster import local_cluster

    rows: dict[str, list[float]] = {"jobs2": [], "cluster": [], "offline": []}
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        cluster = local_cluster(2)
        try:
            ways = {
                "jobs2": ["--jobs", "2"],
                "cluster": ["--scheduler", cluster.scheduler_address],
                "offline": ["--offline", "--jobs", "2"],
            }
            _, statuses = run(work, ways["offline"])  # warm-up: the compiled kernel's cache
            for _ in range(args.repeat):
                for key, extra in ways.items():  # taking turns: a drift falls on all three
                    wall, got = run(work, extra)
                    if got != statuses:
                        diff = [k for k in statuses if got.get(k) != statuses[k]]
                        raise RuntimeError(f"{key}: other statuses than offline for {diff[:5]}")
                    rows[key].append(wall)
        finally:
            cluster.close()
    med = {k: statistics.median(v) for k, v in rows.items()}
    n = len(statuses)
    res = {
        "repeat": args.repeat,
        "scenarios": n,
        "suite": str(SUITE.relative_to(ROOT)),
        "suite_s": med,
        "per_scenario_s": {k: v / n for k, v in med.items()},
        "cluster_over_jobs2": med["cluster"] / med["jobs2"],
        "runs_s": rows,
        "statuses": {
            s: sum(v == s for v in statuses.values()) for s in sorted(set(statuses.values()))
        },
    }
    path = write_results(
        "benchmarks/results_fsil_cluster.json", "benchmarks/bench_fsil_cluster.py", res
    )
    print(json.dumps(res, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
