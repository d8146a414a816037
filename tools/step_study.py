"""The step-convergence study: the loosest integration whose verdicts stay within the stated bounds
of a tight reference (docs/model.md, "Integrator: the step study").

    python tools/step_study.py [--workers N] [--out runs/step_study]   (make results)

For each preset (the defaults, the paper preset) the full paper grid (21 x 21 design points, five
runs each, plus the design point) runs under the tight REFERENCE integration and under every
CANDIDATE, each into its own resumable store (``mars-deploy grid --no-report``); then each
candidate's stored runs, design points and paper-check statements are compared with the
reference's against the bounds of :mod:`sim_core.robustness.convergence`, fixed before any
candidate was scored. The rule, fixed with them: the default is the first candidate of CANDIDATES
(ordered loosest first) within bounds on both presets whose paper-check verdicts equal the
reference's; with none, nothing is loosened. Writes docs/results/step_study.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_io import write_results  # noqa: E402

from sim_core.robustness.convergence import (  # noqa: E402
    LOCK_BOUND_S,
    MARGIN_BOUND,
    POINTS_OUT_MAX,
    RUNS_OUT_MAX,
    SIGMA_BOUND,
    SIGMA_CAP,
    compare,
)
from sim_core.robustness.store import Store  # noqa: E402


def _setting(rtol: float, h_max: float, latched: str) -> dict[str, str]:
    return {
        "integrator.rtol": f"{rtol:g}",
        "integrator.atol": f"{rtol:g}",
        "integrator.h_max_s": f"{h_max:g}",
        "integrator.latched_wing": latched,
    }


# Tighter than every candidate by three orders of tolerance and a quarter of the step limit, the
# latch resolved to the end.
REFERENCE = _setting(1e-9, 0.001, "resolved")
# Loosest first: tolerance, then the step limit, then the latched wing (rigid before resolved).
CANDIDATES = {
    "rtol 1e-3, h_max 8 ms, rigid": _setting(1e-3, 0.008, "rigid"),
    "rtol 1e-3, h_max 4 ms, rigid": _setting(1e-3, 0.004, "rigid"),
    "rtol 1e-4, h_max 8 ms, rigid": _setting(1e-4, 0.008, "rigid"),
    "rtol 1e-4, h_max 4 ms, rigid": _setting(1e-4, 0.004, "rigid"),
    "rtol 1e-4, h_max 4 ms, resolved": _setting(1e-4, 0.004, "resolved"),
    "rtol 1e-5, h_max 8 ms, rigid": _setting(1e-5, 0.008, "rigid"),
    "rtol 1e-5, h_max 4 ms, rigid": _setting(1e-5, 0.004, "rigid"),
    "rtol 1e-5, h_max 4 ms, resolved": _setting(1e-5, 0.004, "resolved"),
    "rtol 1e-6, h_max 4 ms, rigid": _setting(1e-6, 0.004, "rigid"),
    "rtol 1e-6, h_max 4 ms, resolved (before)": _setting(1e-6, 0.004, "resolved"),
}
PRESETS = {"defaults": [], "paper": ["--preset", "paper"]}


def _cli(args: list[str]) -> str:
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", *args], check=True, text=True, capture_output=True
    ).stdout


def _grid(out: Path, preset: list[str], setting: dict[str, str], workers: int) -> None:
    """Run (or complete) one grid."""
    sets = [a for k, v in setting.items() for a in ("--set", f"{k}={v}")]
    _cli(["grid", "--no-report", "--workers", str(workers), "--out", str(out), *preset, *sets])


def _verdicts(out: Path) -> dict[str, bool]:
    """The paper-check statements' verdicts of a store: id -> holds."""
    statements = json.loads(_cli(["grid", "paper-check", str(out), "--json"]))
    return {s["id"]: s["passed"] for s in statements}


def _records(out: Path):
    """A store's configuration, grid runs, grid axes and CPU seconds per run (from the stored
    wall times)."""
    store = Store.open_existing(out)
    try:
        meta = json.loads(store.meta()["grid"])
        recs = store.records()
        cpu = sum(r.wall_time for r in recs) / len(recs)
        return store.cfg, [r for r in recs if r.kind == "sens"], meta["F"], meta["T_SR"], cpu
    finally:
        store.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(ROOT / "runs" / "step_study"))
    args = ap.parse_args()
    out = Path(args.out)
    res: dict = {
        "bounds": {
            "margin": MARGIN_BOUND,
            "lock_s": LOCK_BOUND_S,
            "n_min_total": SIGMA_BOUND,
            "n_min_total_cap": SIGMA_CAP,
            "runs_out_max": RUNS_OUT_MAX,
            "points_out_max": POINTS_OUT_MAX,
        },
        "reference": REFERENCE,
        "presets": {},
    }
    for preset, flags in PRESETS.items():
        t0 = time.perf_counter()
        ref_dir = out / preset / "reference"
        print(f"{preset}: reference", flush=True)
        _grid(ref_dir, flags, REFERENCE, args.workers)
        cfg, ref, Fs, Ts, ref_cpu = _records(ref_dir)
        ref_verdicts = _verdicts(ref_dir)
        rows, runs = {}, {}
        for i, (name, setting) in enumerate(CANDIDATES.items()):
            print(f"{preset}: {name}", flush=True)
            d = out / preset / f"candidate_{i}"
            _grid(d, flags, setting, args.workers)
            _, runs[name], _, _, cpu = _records(d)
            verdicts = _verdicts(d)
            cmp = compare(cfg, ref, runs[name], Fs, Ts)
            rows[name] = {
                "setting": setting,
                "cpu_ms_per_run": 1e3 * cpu,
                **cmp.to_dict(),
                "paper_check_changed": sorted(
                    k for k in ref_verdicts if verdicts[k] != ref_verdicts[k]
                ),
            }
        # the latched wing held rigid against the latch resolved, at the same tolerances
        rigid_check = {}
        for name, setting in CANDIDATES.items():
            resolved = {**setting, "integrator.latched_wing": "resolved"}
            other = next((n for n, s in CANDIDATES.items() if s == resolved), None)
            if setting["integrator.latched_wing"] != "rigid" or other is None:
                continue
            rigid_check[name] = {
                "against": other,
                **compare(cfg, runs[other], runs[name], Fs, Ts).to_dict(),
            }
        res["presets"][preset] = {
            "rigid_against_resolved": rigid_check,
            "reference_cpu_ms_per_run": 1e3 * ref_cpu,
            "reference_paper_check": ref_verdicts,
            "candidates": rows,
            "wall_s": time.perf_counter() - t0,
        }
    chosen = next(
        (
            name
            for name in CANDIDATES
            if all(
                p["candidates"][name]["within"] and not p["candidates"][name]["paper_check_changed"]
                for p in res["presets"].values()
            )
        ),
        None,
    )
    res["chosen"] = chosen
    path = write_results("docs/results/step_study.json", "tools/step_study.py", res)
    print(f"chosen: {chosen}\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
