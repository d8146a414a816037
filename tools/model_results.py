"""The model's results the docs quote: the design-point verdict, Eq. (1), the trim and a set of
characteristic cases.

    python tools/model_results.py        (make results)

Writes docs/results/model.json; ``tools/docs_results.py --write`` renders it into the docs.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from results_io import write_results

from sim_core import load_config, simulate
from sim_core.cli import _verdict_line
from sim_core.model import T_aero, build_model
from sim_core.trim import trim

# label -> config overrides (everything else at the defaults)
CASES = {
    "nominal (F 0.7, T_SR 1.0)": {},
    "no gust": {"gust.speed_mps": 0.0},
    "T_SR = 0": {"deployment.T_SR": 0.0},
    "T_SR = 0.3": {"deployment.T_SR": 0.3},
    "T_SR = 2.0": {"deployment.T_SR": 2.0},
    "F = 0.3": {"deployment.F": 0.3},
    "F = 1.5": {"deployment.F": 1.5},
    "initial pitch +10 deg": {"initial.pitch_deg": 10.0},
    "initial pitch -10 deg": {"initial.pitch_deg": -10.0},
}


def _case(cfg, over: dict) -> dict:
    r = simulate(cfg.replace(**over) if over else cfg)
    e = r.evaluation
    return {
        "overrides": over,
        "status": e.status,
        "failure_reason": e.failure_reason,
        "margins": e.margins,
        "lock_time": e.lock_time,
        "peak_hinge_moment_Nm": e.extrema["hinge_moment"]["max"],
        "peak_load_factor": e.extrema["load_factor"]["max"],
    }


def main() -> int:
    cfg = load_config()
    nominal = simulate(cfg)
    tr = trim(cfg)
    out = {
        "verdict_line": _verdict_line(nominal),
        "T_aero_Nm": T_aero(cfg),
        "T_deploy_Nm": build_model(cfg).T_deploy,
        "trim": tr.to_dict(),
        "cases": {label: _case(cfg, over) for label, over in CASES.items()},
    }
    path = write_results("docs/results/model.json", "tools/model_results.py", out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
