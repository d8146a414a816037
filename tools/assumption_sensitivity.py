"""Which unpublished assumption decides which verdict: the full grid and the paper check under
each modelling option, changed one at a time from the defaults (docs/calibration_plan.md).

    python tools/assumption_sensitivity.py [--workers N] [--out runs/sensitivity]   (make results)

Each variant runs the 21 x 21 grid (plus the design point) into its own resumable store, then
`grid paper-check`; the evaluation-only options re-score the defaults' store without new runs.
Also the model as it was before the end of stroke was split in two ("previous model"). Writes
docs/results/assumption_sensitivity.json and the defaults' n_min_total map to docs/figures/.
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

# name -> (label, overrides of simulation inputs)
FIRST_STUDY = [  # the first study's defaults (docs/calibration.md, part 1), on today's model
    "gust.model=one_minus_cos",
    "hinges.absorber.stroke_deg=118.3",
    "hinges.absorber.c_max_Nms_per_rad=4.424",
    "hinges.absorber.exponent=1.505",
    "hinges.latch.stiffness_Nm_per_rad=1259",
    "robustness.step_sigma=0.168",
]
SECOND_STUDY = [  # the second study's defaults (docs/calibration.md, part 2), on today's model
    "hinges.lock.model=latch",
    "hinges.absorber.law=progressive_damper",
    "hinges.absorber.stroke_deg=35.98",
    "hinges.absorber.c_max_Nms_per_rad=2.263",
    "hinges.absorber.exponent=1.296",
    "hinges.latch.stiffness_Nm_per_rad=3685",
]
PRESET = "preset:"  # an entry of a variant's list that names a shipped preset (--preset NAME)
VARIANTS = {
    "defaults": ("the calibrated defaults (study 3: the hardware preset)", []),
    "paper_preset": (
        "the paper preset (study 3: a compliant stop, k 8.26 N m/rad, zeta 0.037)",
        [f"{PRESET}paper"],
    ),
    "second_study": ("the second study's defaults (absorber 36 deg, latch 3685)", SECOND_STUDY),
    "first_study": ("the first study's defaults (1-cos gust H 80.6 m, long absorber)", FIRST_STUDY),
    "gust_one_minus_cos": (
        "gust.model one_minus_cos (H 80.6 m, drifting with the air)",
        ["gust.model=one_minus_cos"],
    ),
    "gust_one_minus_cos_H20": (
        "gust.model one_minus_cos, gust.gradient_m 20",
        ["gust.model=one_minus_cos", "gust.gradient_m=20"],
    ),
    "gust_ramp_hold": ("gust.model ramp_hold (H 80.6 m)", ["gust.model=ramp_hold"]),
    "gust_body": ("gust.axis body", ["gust.axis=body"]),
    "table_sharp": ("sharp-stall table", ["aero.table_file=flat_plate_360.csv"]),
    "sideslip_isotropic": ("aero.sideslip isotropic", ["aero.sideslip=isotropic"]),
    "lock_kinematic": ("hinges.lock.model kinematic", ["hinges.lock.model=kinematic"]),
    "lock_linear_stop": (
        "hinges.lock.model linear_stop (k 22, no absorber)",
        ["hinges.lock.model=linear_stop"],
    ),
    "absorber_none": ("hinges.absorber.law none (latch only)", ["hinges.absorber.law=none"]),
    "step_0.1": ("robustness.step_sigma 0.1", ["robustness.step_sigma=0.1"]),
    "step_1": ("robustness.step_sigma 1.0", ["robustness.step_sigma=1.0"]),
    "previous_model": (
        "the previous model (linear stop k 22, steady gust, sharp table, step 0.1, accelerometer)",
        [
            "hinges.lock.model=linear_stop",
            "gust.model=steady",
            "aero.table_file=flat_plate_360.csv",
            "robustness.step_sigma=0.1",
            "evaluation.load_factor=accelerometer",
        ],
    ),
}
RESCORED = {  # name -> (label, evaluation-only overrides of the defaults' store)
    "lf_aero_lift": ("evaluation.load_factor aero_lift", ["evaluation.load_factor=aero_lift"]),
    "lf_accelerometer": (
        "evaluation.load_factor accelerometer",
        ["evaluation.load_factor=accelerometer"],
    ),
}


def _cli(args: list[str]) -> str:
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", *args], check=True, text=True, capture_output=True
    ).stdout


def _sets(overrides: list[str]) -> list[str]:
    """The command line of a variant: --preset NAME for a preset entry, --set for the others."""
    out = []
    for o in overrides:
        out += ["--preset", o.removeprefix(PRESET)] if o.startswith(PRESET) else ["--set", o]
    return out


def _summary(statements: list[dict]) -> dict:
    st = {s["id"]: s for s in statements}
    return {
        "n_min_total_design": st["S01"]["measured"],
        "design_status": st["S16"]["measured"],
        "passed": [s["id"] for s in statements if s["passed"]],
        "count": sum(s["passed"] for s in statements),
        "statements": statements,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(ROOT / "runs" / "sensitivity"))
    ap.add_argument("--only", nargs="+", help="variants to run (default: all)")
    args = ap.parse_args()
    out = Path(args.out)
    res: dict = {"variants": {}}
    for name, (label, overrides) in VARIANTS.items():
        if args.only and name not in args.only:
            continue
        print(f"grid: {label}", flush=True)
        d = out / name
        _cli(["grid", "--workers", str(args.workers), "--out", str(d), *_sets(overrides)])
        st = json.loads(_cli(["grid", "paper-check", str(d), "--json"]))
        res["variants"][name] = {"label": label, "overrides": overrides, **_summary(st)}
        if name in ("defaults", "paper_preset"):
            tag = "default" if name == "defaults" else "paper"
            for fig in ("failure_cause", "lock_slack", "n_min_total"):
                shutil.copyfile(d / f"{fig}.png", ROOT / "docs" / "figures" / f"{fig}_{tag}.png")
        if name == "defaults":
            shutil.copyfile(d / "paper_check.png", ROOT / "docs" / "figures" / "paper_check.png")
    for name, (label, overrides) in RESCORED.items():
        if args.only and name not in args.only:
            continue
        st = json.loads(
            _cli(["grid", "paper-check", str(out / "defaults"), "--json", *_sets(overrides)])
        )
        res["variants"][name] = {
            "label": label,
            "overrides": overrides,
            "rescored": True,
            **_summary(st),
        }
    path = write_results(
        "docs/results/assumption_sensitivity.json", "tools/assumption_sensitivity.py", res
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
