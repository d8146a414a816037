"""Benchmark: wall time of the nominal deployment (F = 0.7, T_SR = 1.0 s, 3 s simulated).

Reports medians over repeated runs, the one-off compile and cache-load costs, the speed ratio
against the DOP853 stepper (``integrator.method: dop853``) at equal accuracy of the margins, and the step-refinement error
of the margins. Writes benchmarks/results.json (tools/docs_results.py renders it into the docs).

    python benchmarks/bench_simulate.py [--repeat 30]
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

from results_io import write_results

MARGINS = ("load_factor", "hinge_moment", "wing_bending")

_FIRST_CALL = """
import time
t0 = time.perf_counter()
from sim_core import load_config, simulate
t1 = time.perf_counter()
simulate(load_config())
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def median_wall(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def max_margin_error(ev, ref) -> float:
    return max(abs(ev.margins[k] - ref.margins[k]) for k in MARGINS)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        import_s, compile_s = first_call(d)  # empty cache: compiles
        _, load_s = first_call(d)  # warm cache: loads

    from sim_core import load_config, simulate

    def dop853(tol):
        return cfg.replace(
            **{"integrator.method": "dop853", "integrator.rtol": tol, "integrator.atol": tol}
        )

    cfg = load_config()
    simulate(cfg)  # warm
    wall = median_wall(lambda: simulate(cfg), args.repeat)
    res = simulate(cfg)
    steps = len(res.t)

    # reference margins: DOP853 at a very tight tolerance
    ref = simulate(dop853(1e-11)).evaluation
    err_abm = max_margin_error(res.evaluation, ref)
    refinement = {}
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        ev = simulate(cfg.replace(**{"integrator.rtol": tol, "integrator.atol": tol})).evaluation
        refinement[f"{tol:.0e}"] = {k: ev.margins[k] - ref.margins[k] for k in MARGINS}

    # DOP853 at equal (or better) accuracy of the margins
    dop = None
    for tol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        ev = simulate(dop853(tol)).evaluation
        if max_margin_error(ev, ref) <= err_abm:
            dop = (tol, max_margin_error(ev, ref))
            break
    dop_tol = dop[0] if dop else 1e-10
    dop_wall = median_wall(lambda: simulate(dop853(dop_tol)), max(3, args.repeat // 6))
    out = {
        "median_wall_ms": wall * 1e3,
        "runs_per_s_one_core": 1.0 / wall,
        "grid_2205_runs_estimate_s_one_core": 2205 * wall,
        "steps": steps,
        "import_s": import_s,
        "first_call_compile_s": compile_s,
        "first_call_cached_s": load_s,
        "abm_margin_error": err_abm,
        "dop853_rtol_equal_accuracy": dop_tol,
        "dop853_margin_error": dop[1] if dop else None,
        "dop853_median_wall_ms": dop_wall * 1e3,
        "speed_ratio_dop853_over_abm": dop_wall / wall,
        "margin_error_vs_tolerance": refinement,
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
    }
    write_results("benchmarks/results.json", "benchmarks/bench_simulate.py", out)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
