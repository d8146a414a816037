"""Benchmark: this tree against an earlier revision, in one run (ratios, not absolute times).

The nominal deployment ``simulate(cfg)`` and the same with a design change
``simulate(cfg, F=0.7, T_SR=1.0)`` (each the median of 40 calls in a warm process), and the full
paper grid (2205 + 5 runs, 2 processes, a fresh store, whole command), each measured alternately
for the two trees (A B A B ...) so that the machine's drift hits both; the ratio new / old is the
median of the pairwise ratios. The earlier revision is checked out with ``git worktree`` into a
temporary directory and imported from there. The two trees' grid stores are compared run by run
(status, failure reason, margins, lock times, extrema): the runs whose results differ are counted,
and of those the runs outside the step study's bounds of a run (the same status, margins and lock
times within ``sim_core.robustness.convergence``'s bounds): a difference inside them is one the
step study allows a change of the integration to make.

    python benchmarks/bench_compare.py [--base f69420b] [--repeat 5] [--out FILE]

Writes benchmarks/results_compare.json (against f69420b, the model before the end of stroke was
split in two) or ``--out`` (benchmarks/results_compare_structure.json: against 9100484, the code
before the restructuring into the vocabulary package, the named-step kernel and one event loop;
benchmarks/results_compare_overhead.json: against e985344, the code before the per-run overhead
was taken out of the way).
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import ROOT, write_results

from sim_core.robustness.convergence import run_disagreement

TREES = ("new", "old")

# The calls timed in a warm process: (name, the arguments of simulate after the config).
CALLS = {"nominal": "", "design": "F=0.7, T_SR=1.0"}
WARM_CALLS = """
import statistics, sys, time
import sim_core
from sim_core import load_config, simulate
cfg = load_config(); simulate(cfg{args})
ts = []
for _ in range(40):
    t0 = time.perf_counter(); r = simulate(cfg{args}); ts.append(time.perf_counter() - t0)
print(statistics.median(ts), len(r.t), sim_core.__file__)
"""
# What a stored run holds besides its key and its wall time: the results two trees must agree on.
RESULT_COLUMNS = (
    "status, failure_reason, m_load_factor, m_hinge_moment, m_wing_bending, lock_right, "
    "lock_left, extrema"
)


def _env(tree: Path) -> dict:
    return dict(os.environ, PYTHONPATH=str(tree))  # the tree's sim_core first on the path


def _run(tree: Path, cmd: list[str]) -> subprocess.CompletedProcess:
    """A command of one tree, run in its directory: ``python -c`` and ``python -m`` put the
    working directory ahead of PYTHONPATH, so from another tree's root they would import that
    tree's sim_core."""
    return subprocess.run(cmd, env=_env(tree), cwd=tree, capture_output=True, text=True, check=True)


def warm_call(tree: Path, call: str) -> tuple[float, int]:
    """(median wall time in s, steps) of one of CALLS in a warm process of the tree."""
    args = f", {CALLS[call]}" if CALLS[call] else ""
    out = _run(tree, [sys.executable, "-c", WARM_CALLS.format(args=args)])
    wall, steps, source = out.stdout.split()
    if not Path(source).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"the tree at {tree} imported {source}")
    return float(wall), int(steps)


def stored_results(store_dir: str) -> dict[str, tuple]:
    """Each run's stored results by run key (RESULT_COLUMNS)."""
    db = sqlite3.connect(f"file:{Path(store_dir) / 'results.sqlite'}?mode=ro", uri=True)
    try:
        rows = db.execute(f"SELECT run_key, {RESULT_COLUMNS} FROM runs").fetchall()
    finally:
        db.close()
    return {r[0]: r[1:] for r in rows}


class _Run:
    """The part of a stored run the step study's bounds read (RunRecord's names)."""

    def __init__(self, row: tuple):
        self.status = row[0]
        self.margins = {
            "load_factor": _nan(row[2]),
            "hinge_moment": _nan(row[3]),
            "wing_bending": _nan(row[4]),
        }
        self.lock_time = {"right": row[5], "left": row[6]}


def _nan(x: float | None) -> float:
    return float("nan") if x is None else x


def outside_bounds(a: dict[str, tuple], b: dict[str, tuple]) -> int:
    """Runs of one grid (stored_results) whose results are outside the step study's bounds of the
    other's, a run missing from either counted too."""
    return sum(
        k not in a or k not in b or run_disagreement(_Run(a[k]), _Run(b[k])) is not None
        for k in set(a) | set(b)
    )


def grid(tree: Path) -> tuple[float, dict[str, tuple]]:
    """(wall time in s of the whole command, the stored results) of the paper grid."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        _run(
            tree,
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
        )
        return time.perf_counter() - t0, stored_results(d)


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
            rows: dict[str, list] = {f"{k}_{name}": [] for k in (*CALLS, "grid") for name in TREES}
            for call in CALLS:  # compile (or load) both trees' kernels first
                warm_call(ROOT, call), warm_call(old, call)
            steps = {}
            for _ in range(args.repeat):
                for call in CALLS:
                    for name, tree in (("new", ROOT), ("old", old)):
                        w, n = warm_call(tree, call)
                        rows[f"{call}_{name}"].append(w)
                        steps.setdefault(name, n)  # the nominal run's (the design is the same)
            results = {}
            for _ in range(max(2, args.repeat // 2)):
                for name, tree in (("new", ROOT), ("old", old)):
                    wall, results[name] = grid(tree)
                    rows[f"grid_{name}"].append(wall)
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, capture_output=True
            )
    res = {"base": args.base, "repeat": args.repeat, "steps": steps}
    for k in (*CALLS, "grid"):
        new, oldv = rows[f"{k}_new"], rows[f"{k}_old"]
        res[f"{k}_new_s"] = statistics.median(new)
        res[f"{k}_old_s"] = statistics.median(oldv)
        res[f"{k}_ratio"] = statistics.median([a / b for a, b in zip(new, oldv, strict=True)])
    keys = set(results["new"]) | set(results["old"])
    res["grid_runs"] = len(keys)
    res["grid_runs_differing"] = sum(results["new"].get(k) != results["old"].get(k) for k in keys)
    res["grid_runs_outside_bounds"] = outside_bounds(results["new"], results["old"])
    write_results(args.out, "benchmarks/bench_compare.py", res)
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
