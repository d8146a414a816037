"""Benchmark: the full 2205-run paper grid and Monte Carlo throughput (wall times, medians).

    python benchmarks/bench_grid.py [--repeat 3] [--workers N]

Each repeat runs ``mars-deploy grid`` (21 x 21 design points, 5 runs each) into a fresh store in a
new process, including process start-up and the report's figures, and a 400-sample joint Monte
Carlo. Writes benchmarks/results_grid.json (tools/docs_results.py renders it into the docs).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile

from results_io import timed, write_results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    args = ap.parse_args()
    exe = [sys.executable, "-m", "sim_core.cli"]
    w = ["--workers", str(args.workers)]
    grid, grid_no_report, mc = [], [], []
    with tempfile.TemporaryDirectory() as d:
        timed([*exe, "simulate"])  # make sure the compiled kernels are cached
        for k in range(args.repeat):
            grid.append(timed([*exe, "grid", *w, "--out", f"{d}/g{k}"]))
            grid_no_report.append(timed([*exe, "grid", *w, "--no-report", "--out", f"{d}/n{k}"]))
            mc.append(
                timed([*exe, "montecarlo", "--samples", "400", "--joint", *w, "--out", f"{d}/m{k}"])
            )
    g, gn, m = statistics.median(grid), statistics.median(grid_no_report), statistics.median(mc)
    out = {
        "grid_runs": 2205 + 5,
        "grid_wall_s_with_report": g,
        "grid_wall_s": gn,
        "grid_runs_per_s": 2210 / gn,
        "montecarlo_samples": 405,
        "montecarlo_wall_s": m,
        "montecarlo_runs_per_s": 405 / m,
        "workers": args.workers,
        "repeat": args.repeat,
    }
    write_results("benchmarks/results_grid.json", "benchmarks/bench_grid.py", out)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
