"""Benchmark: this tree against an earlier revision, in one run (ratios, not absolute times).

The nominal deployment (median of 40 calls in a warm process) and the full paper grid (2205 + 5
runs, 2 processes, a fresh store, whole command), each measured alternately for the two trees
(A B A B ...) so that the machine's drift hits both; the ratio new / old is the median of the
pairwise ratios. The earlier revision is checked out with ``git worktree`` into a temporary
directory and imported from there.

    python benchmarks/bench_compare.py [--base f69420b] [--repeat 5] [--out FILE]

Writes benchmarks/results_compare.json (against f69420b, the model before the end of stroke was
split in two) or ``--out`` (benchmarks/results_compare_structure.json: against 9100484, the code
before the restructuring into the vocabulary package, the named-step kernel and one event loop).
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

from results_io import ROOT, write_results

NOMINAL = """
import statistics, sys, time
from sim_core import load_config, simulate
cfg = load_config(); simulate(cfg)
ts = []
for _ in range(40):
    t0 = time.perf_counter(); r = simulate(cfg); ts.append(time.perf_counter() - t0)
print(statistics.median(ts), len(r.t))
"""


def _env(tree: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(tree))  # the tree's sim_core first on the path


def nominal(tree: Path) -> tuple[float, int]:
    out = subprocess.run(
        [sys.executable, "-c", NOMINAL], env=_env(tree), capture_output=True, text=True, check=True
    )
    wall, steps = out.stdout.split()
    return float(wall), int(steps)


def grid(tree: Path) -> float:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "sim_core.cli",
                "grid",
                "--no-report",
                "--workers",
                "2",
                "--out",
                d,
            ],
            env=_env(tree),
            capture_output=True,
            check=True,
        )
        return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="f69420b", help="the earlier revision (git)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/results_compare.json", help="results file")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        old = Path(d) / "old"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(old), args.base],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        try:
            rows: dict[str, list] = {
                "nominal_new": [],
                "nominal_old": [],
                "grid_new": [],
                "grid_old": [],
            }
            nominal(ROOT), nominal(old)  # compile both trees' kernels first
            steps = {}
            for _ in range(args.repeat):
                for name, tree in (("new", ROOT), ("old", old)):
                    w, steps[name] = nominal(tree)
                    rows[f"nominal_{name}"].append(w)
            for _ in range(max(2, args.repeat // 2)):
                for name, tree in (("new", ROOT), ("old", old)):
                    rows[f"grid_{name}"].append(grid(tree))
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, capture_output=True
            )
    res = {"base": args.base, "repeat": args.repeat, "steps": steps}
    for k in ("nominal", "grid"):
        new, oldv = rows[f"{k}_new"], rows[f"{k}_old"]
        res[f"{k}_new_s"] = statistics.median(new)
        res[f"{k}_old_s"] = statistics.median(oldv)
        res[f"{k}_ratio"] = statistics.median([a / b for a, b in zip(new, oldv, strict=True)])
    write_results(args.out, "benchmarks/bench_compare.py", res)
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
