"""The model against the paper's Section 6: the full grid under a few modelling variants, and the
Monte Carlo check of the first-order sigma levels at the design point.

    python tools/paper_comparison.py [--workers N] [--out runs/paper]      (make results)

Each variant runs the 21 x 21 grid (plus the paper's own point) into its own resumable store under
``--out`` and writes its report there; the checks go to docs/results/paper_comparison.json and
the variants' n_min_total maps to docs/figures/. ``tools/docs_results.py --write`` renders the
JSON into the docs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_io import write_results  # noqa: E402

# name -> (label, config overrides); the two assumptions that decide the comparison are varied
VARIANTS = {
    "default": ("defaults (stop k = 22 N m/rad, step 0.1 sigma)", []),
    "step_1sigma": ("step 1 sigma", ["dispersions.drop_speed.step=6.5", "dispersions.gust.step=6.0",
                                     "dispersions.pitch.step=10.0",
                                     "dispersions.height.step=1600.0"]),
    "k10": ("k = 10 N m/rad", ["hinges.stop.stiffness_Nm_per_rad=10"]),
    "k10_step_1sigma": ("k = 10, step 1 sigma", ["hinges.stop.stiffness_Nm_per_rad=10",
                                                 "dispersions.drop_speed.step=6.5",
                                                 "dispersions.gust.step=6.0",
                                                 "dispersions.pitch.step=10.0",
                                                 "dispersions.height.step=1600.0"]),
}  # fmt: skip
FIGURES = {"default": "n_min_total_default.png", "k10": "n_min_total_k10.png"}
MC = {  # name -> (label, overrides, extra arguments)
    "one_at_a_time": ("defaults", [], ["--samples", "250"]),
    "joint": ("defaults", [], ["--samples", "1000", "--joint"]),
    "joint_k10": ("k = 10 N m/rad", ["hinges.stop.stiffness_Nm_per_rad=10"],
                  ["--samples", "1000", "--joint"]),
}  # fmt: skip


def _cli(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sim_core.cli", *args], check=True, text=True,
                          capture_output=True)  # fmt: skip


def _sets(overrides: list[str]) -> list[str]:
    return [a for o in overrides for a in ("--set", o)]


def run_variant(name: str, overrides: list[str], out: Path, workers: int) -> dict:
    from sim_core import load_config
    from sim_core.config import parse_set
    from sim_core.robustness.analysis import analyse_grid, point_sigma
    from sim_core.robustness.report import PAPER_CHOICE, paper_checks, recommend
    from sim_core.robustness.store import Store

    d = out / name
    _cli(["grid", "--workers", str(workers), "--out", str(d), *_sets(overrides)])
    cfg = load_config(overrides=parse_set(overrides))
    store = Store(d, cfg)
    grid = json.loads(store.meta()["grid"])
    records = store.records("sens")
    result = analyse_grid(cfg, records, grid["F"], grid["T_SR"])
    paper = point_sigma(cfg, *PAPER_CHOICE, {r.run_key: r for r in records})
    target = cfg.robustness.sigma_target
    return {"checks": paper_checks(result, target, paper), "recommended": recommend(result, target)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(ROOT / "runs" / "paper"), help="stores and reports")
    args = ap.parse_args()
    out = Path(args.out)
    res: dict = {"variants": {}, "montecarlo": {}}
    for name, (label, overrides) in VARIANTS.items():
        print(f"grid: {label}", flush=True)
        res["variants"][name] = {"label": label, "overrides": overrides,
                                 **run_variant(name, overrides, out, args.workers)}  # fmt: skip
        if name in FIGURES:
            shutil.copyfile(
                out / name / "n_min_total.png", ROOT / "docs" / "figures" / FIGURES[name]
            )
    for name, (label, overrides, extra) in MC.items():
        print(f"montecarlo: {name}", flush=True)
        p = _cli(["montecarlo", "--json", "--workers", str(args.workers), "--out",
                  str(out / f"mc_{name}"), *extra, *_sets(overrides)])  # fmt: skip
        res["montecarlo"][name] = {"label": label, "overrides": overrides, **json.loads(p.stdout)}
    path = write_results("docs/results/paper_comparison.json", "tools/paper_comparison.py", res)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
