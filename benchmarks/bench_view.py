"""Benchmark: logging to Rerun .rrd files (medians).

* a 3 s deployment (601 samples, follow frame) from a finished simulation, logging only;
* a whole 441-point grid store: the three maps plus every design point's nominal deployment
  angles (each point simulated again).

    python benchmarks/bench_view.py [--repeat 5]

Writes benchmarks/results_view.json (tools/docs_results.py renders it into the docs).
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

from results_io import write_results


def main() -> int:
    import rerun as rr
    from marsdeploy_tools.viewer import blueprint, from_simulation, log_deployment

    from sim_core import load_config

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    dep = from_simulation(load_config())
    times = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(args.repeat):
            rr.init("bench", spawn=False)
            rr.save(Path(d) / f"d{k}.rrd", default_blueprint=blueprint())
            t0 = time.perf_counter()
            log_deployment(dep, "follow")
            rr.disconnect()
            times.append(time.perf_counter() - t0)
        size = (Path(d) / "d0.rrd").stat().st_size
        store = Path(d) / "grid"
        subprocess.run(
            [sys.executable, "-m", "sim_core.cli", "grid", "--no-report", "--out", str(store)],
            check=True,
            capture_output=True,
        )
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "sim_core.cli",
                "view",
                "--grid",
                str(store),
                "--save",
                str(Path(d) / "g.rrd"),
            ],
            check=True,
            capture_output=True,
        )
        grid_s = time.perf_counter() - t0
        grid_size = (Path(d) / "g.rrd").stat().st_size
    res = {
        "deployment_log_s": statistics.median(times),
        "deployment_rrd_bytes": size,
        "grid_441_s": grid_s,
        "grid_rrd_bytes": grid_size,
    }
    write_results("benchmarks/results_view.json", "benchmarks/bench_view.py", res)
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
