"""The calibration of docs/calibration_plan.md, exactly as written there.

128 scrambled Sobol candidates over six parameters; each is scored on the two fitted statements
only (S01: the design point's n_min_total above 5; S08: the smallest F deploying under the pitch
dispersion in 0.35-0.65), from the design point's sensitivity runs and, at every grid point, the
nominal and the pitch-perturbed run. Lexicographic score: statements held, then n_min_total
capped at 10, then -|F_min - 0.5|; ties to the earlier candidate. 30 minutes of wall time at
most. Each candidate's runs go to its own resumable store; the scores to
docs/results/calibration.json (written after every candidate, so an interrupted search resumes).

    python tools/calibrate.py [--workers N] [--out runs/calibration] [--budget-min 30]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_io import write_results  # noqa: E402

RESULTS = "docs/results/calibration.json"
SEED = 20261213
N_CANDIDATES = 128
A_PRIORI = {  # fixed, not searched (docs/calibration_plan.md)
    "gust.model": "one_minus_cos",
    "gust.axis": "inertial",
    "aero.table_file": "flat_plate_360_gentle.csv",
    "aero.sideslip": "crossflow",
    "hinges.lock.model": "latch",
    "hinges.absorber.law": "progressive_damper",
    "hinges.latch.damping_ratio": 0.1,
    "evaluation.load_factor": "aero_normal",
    "robustness.difference": "forward",
}
PARAMETERS = [  # (key, low, high, log-uniform)
    ("hinges.absorber.c_max_Nms_per_rad", 0.5, 5.0, True),
    ("hinges.absorber.stroke_deg", 45.0, 120.0, False),
    ("hinges.absorber.exponent", 0.5, 3.0, False),
    ("hinges.latch.stiffness_Nm_per_rad", 1000.0, 5000.0, True),
    ("gust.gradient_m", 15.0, 90.0, False),
    ("robustness.step_sigma", 0.1, 1.0, False),
]
DESIGN = (0.7, 1.0)


def candidates() -> list[dict]:
    from scipy.stats import qmc

    u = qmc.Sobol(d=len(PARAMETERS), scramble=True, seed=SEED).random(N_CANDIDATES)
    out = []
    for row in u:
        c = {}
        for x, (key, lo, hi, log) in zip(row, PARAMETERS, strict=True):
            c[key] = float(
                math.exp(math.log(lo) + x * math.log(hi / lo)) if log else lo + x * (hi - lo)
            )
        out.append(c)
    return out


def score(cfg, store) -> dict:
    """S01 and S08 from the candidate's runs, and the lexicographic score."""
    from sim_core.robustness.analysis import outcome, point_sigma
    from sim_core.robustness.paper_check import lowest_deploying_F, s01_holds, s08_holds
    from sim_core.robustness.runner import grid_jobs, parse_range
    from sim_core.robustness.sigma import worst

    by_key = {r.run_key: r for r in store.records("sens")}
    design = point_sigma(cfg, *DESIGN, by_key)

    def pitch_status(f: float, t: float) -> str:
        jobs = [j for j in grid_jobs(cfg, [f], [t]) if j.dispersion in ("nominal", "pitch")]
        return worst(*(outcome(by_key[j.run_key], cfg).status for j in jobs))

    f_min = lowest_deploying_F(
        parse_range("0:1.5:21", "--F"), parse_range("0:2:21", "--t-sr"), pitch_status
    )
    n = design.n_min_total
    s01, s08 = s01_holds(n), s08_holds(f_min)
    return {
        "n_min_total_design": n,
        "F_min": f_min,
        "S01": s01,
        "S08": s08,
        "score": [
            int(s01) + int(s08),
            min(n, 10.0) if not math.isnan(n) else -math.inf,
            -abs(f_min - 0.5) if f_min is not None else -math.inf,
        ],
    }


def jobs_for(cfg) -> list:
    from sim_core.robustness.runner import grid_jobs, parse_range, sensitivity_jobs, unique

    grid = [
        j
        for j in grid_jobs(cfg, parse_range("0:1.5:21", "--F"), parse_range("0:2:21", "--t-sr"))
        if j.dispersion in ("nominal", "pitch")
    ]
    return unique(sensitivity_jobs(cfg, *DESIGN) + grid)


def main() -> int:
    from sim_core import load_config
    from sim_core.robustness.runner import execute
    from sim_core.robustness.store import Store

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(ROOT / "runs" / "calibration"))
    ap.add_argument("--budget-min", type=float, default=30.0)
    args = ap.parse_args()
    path = ROOT / RESULTS
    done: dict = {}
    if path.exists():
        prev = json.loads(path.read_text())
        done = {c["index"]: c for c in prev.get("candidates", [])}
    t0 = time.monotonic()
    cands = candidates()
    results = []
    for i, c in enumerate(cands):
        if i in done:
            results.append(done[i])
            continue
        if time.monotonic() - t0 > args.budget_min * 60:
            print(f"budget of {args.budget_min:g} min reached after {i} candidates", flush=True)
            break
        cfg = load_config(overrides={**A_PRIORI, **c})
        store = Store(Path(args.out) / f"cand_{i:03d}", cfg)
        execute(cfg, jobs_for(cfg), store, args.workers, None, label=f"candidate {i}")
        r = {"index": i, "parameters": c, **score(cfg, store)}
        store.db.close()
        results.append(r)
        print(
            f"candidate {i}: S01 {r['S01']} (n {r['n_min_total_design']:.2f}), S08 {r['S08']} "
            f"(F_min {r['F_min']}), {time.monotonic() - t0:.0f} s",
            flush=True,
        )
        _write(path, results, None, time.monotonic() - t0)
    best = max(results, key=lambda r: (*r["score"], -r["index"]))
    _write(path, results, best, time.monotonic() - t0)
    print(f"winner: candidate {best['index']}: {json.dumps(best['parameters'])}")
    return 0


def _write(path: Path, results: list, best: dict | None, wall: float) -> None:
    write_results(
        RESULTS,
        "tools/calibrate.py",
        {
            "plan": "docs/calibration_plan.md",
            "seed": SEED,
            "a_priori": A_PRIORI,
            "parameters": [
                {"key": k, "low": lo, "high": hi, "log": lg} for k, lo, hi, lg in PARAMETERS
            ],
            "wall_s": wall,
            "candidates": results,
            "winner": best,
        },
    )


if __name__ == "__main__":
    raise SystemExit(main())
