"""Benchmark: the compiled kernel on the nominal deployment, in one process, numba warm.

Prints the median wall time of the nominal simulation (F = 0.7, T_SR = 1.0 s, 3 s simulated) over
``--repeat`` runs and the median time of one ``rhs`` call at the nominal initial state, so two
versions of the kernel can be compared by running this script against each (for example with
``/usr/bin/time -v`` for the whole process, or its own medians).

    python benchmarks/bench_kernel.py [--repeat 300] [--calls 20000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=300, help="nominal simulations timed")
    ap.add_argument("--calls", type=int, default=20000, help="rhs calls per timed batch")
    args = ap.parse_args()

    from sim_core import layout as L
    from sim_core import load_config, simulate
    from sim_core.dynamics import WORK_SIZE, rhs
    from sim_core.model import build_model, initial_state

    cfg = load_config()
    simulate(cfg)  # warm: compiled or loaded from the cache
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        simulate(cfg)
        times.append(time.perf_counter() - t0)

    model = build_model(cfg)
    y = initial_state(model)
    mode = np.array([L.MODE_FREE, L.MODE_FREE], dtype=np.int64)
    ydot, aux, work = np.empty(L.N_STATE), np.empty(L.N_AUX), np.empty(WORK_SIZE)
    batches = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(args.calls):
            rhs(y, mode, model.P, model.plates, model.table, ydot, aux, work)
        batches.append((time.perf_counter() - t0) / args.calls)
    out = {
        "simulate_median_ms": statistics.median(times) * 1e3,
        "rhs_median_us": statistics.median(batches) * 1e6,
        "repeat": args.repeat,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
