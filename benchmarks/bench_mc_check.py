"""Benchmark: `mars-deploy grid mc-check` over the whole paper grid (wall time of the command).

    python benchmarks/bench_mc_check.py [--samples 50] [--workers N] [--repeat 1]

A full default grid (21 x 21 points) is run once into a fresh store; then each repeat copies that
store and times `grid mc-check STORE --samples N --joint-samples 0` as a whole command (441
points x 4 dispersions x N samples, process start-up and the outputs included), then the same
store extended by N joint samples at every point (only those run). Target: 441 x 4 x 50 on 2
cores in at most 10 minutes. Writes benchmarks/results_mc_check.json, with the check's summary
on the shipped defaults (over-confident points per mode, the largest gaps, the failures per cause
there).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

from results_io import timed, write_results

TARGET_S = 240.0  # the aim: 441 points x 4 dispersions x 50 samples within 4 minutes


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=50)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    exe = [sys.executable, "-m", "sim_core.cli"]
    w = ["--workers", str(args.workers)]
    n = str(args.samples)
    one, joint = [], []
    with tempfile.TemporaryDirectory() as d:
        grid = Path(d) / "grid"
        timed([*exe, "grid", *w, "--no-report", "--out", str(grid)])
        for k in range(args.repeat):
            a = shutil.copytree(grid, Path(d) / f"a{k}")
            one.append(timed([*exe, "grid", "mc-check", str(a), "--samples", n,
                              "--joint-samples", "0", *w]))  # fmt: skip
            # the joint samples on top: only they run (the store has the others)
            joint.append(timed([*exe, "grid", "mc-check", str(a), "--samples", n, *w]))
        check = json.loads((a / "mc_check" / "mc_check.json").read_text())
    runs_one = 441 * 4 * args.samples
    runs_joint = 441 * args.samples
    t1, tj = statistics.median(one), statistics.median(joint)
    out = {
        "points": 441,
        "samples": args.samples,
        "runs_one_at_a_time": runs_one,
        "wall_s_one_at_a_time": t1,
        "runs_per_s_one_at_a_time": runs_one / t1,
        "runs_joint": runs_joint,
        "wall_s_joint": tj,
        "runs_per_s_joint": runs_joint / tj,
        "target_s": TARGET_S,
        "meets_target": t1 <= TARGET_S,
        "workers": args.workers,
        "repeat": args.repeat,
        # what the check found on the shipped defaults (the last repeat's store)
        "summary": check["summary"],
        "design_point": check["design_point"],  # the paper's point: its Monte Carlo and bands
    }
    write_results("benchmarks/results_mc_check.json", "benchmarks/bench_mc_check.py", out)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
