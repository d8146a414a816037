"""Monte Carlo at the design point against the first-order sigma levels (the paper's named
alternative to the sensitivity method).

    python tools/montecarlo_check.py [--workers N] [--out runs/montecarlo_check]   (make results)

One dispersion at a time (250 samples each) and all four jointly (1000 samples), seed 1, at
F = 0.7, T_SR = 1.0 s, on each shipped preset (the hardware one is the defaults). Writes
docs/results/montecarlo.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from results_io import write_results  # noqa: E402

PRESETS = ("hardware", "paper")  # the shipped presets (hardware: the defaults)
RUNS = {  # name -> extra arguments of mars-deploy montecarlo
    "one_at_a_time": ["--samples", "250"],
    "joint": ["--samples", "1000", "--joint"],
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--out", default=str(ROOT / "runs" / "montecarlo_check"))
    args = ap.parse_args()
    res = {}
    for preset in PRESETS:
        res[preset] = {}
        for name, extra in RUNS.items():
            p = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "sim_core.cli",
                    "montecarlo",
                    "--json",
                    "--preset",
                    preset,
                    "--workers",
                    str(args.workers),
                    "--out",
                    f"{args.out}/{preset}/{name}",
                    *extra,
                ],
                check=True,
                text=True,
                capture_output=True,
            )
            res[preset][name] = json.loads(p.stdout)
    path = write_results("docs/results/montecarlo.json", "tools/montecarlo_check.py", res)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
