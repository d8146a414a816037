"""Benchmark: where a nominal run's time goes, against the floor of its evaluations.

The nominal deployment (the defaults: F = 0.7, T_SR = 1.0 s) in one process, numba warm, run
``--repeat`` times. Each run is split into

* the compiled ABM loop (the time inside ``integrator.run``), with its right-hand side
  evaluations (``integrator.I_NEVAL``) and accepted steps;
* the event location (``DeploymentRun._locate_event``: Brent on the last step's interpolant);
* the rest of ``simulate``: the Python event loop and restarts, the flight software's loop, the
  evaluation, the model build.

One evaluation is timed in a compiled loop over the run's own accepted states and hinge modes (its
cost inside the kernel, no Python dispatch): with the loads (``dynamics.rhs``, the accepted points)
and without (``dynamics.derivative``, the predictor and the RK4 stages); the load recovery is their
difference. The floor of a run is its evaluations times their cost: no stepping can do them for
less. The ratio of the compiled loop to the floor is what the step control (the Adams sums, the
error norm, the history, the event check, the sample buffers) adds; the ratio of the whole run to
the floor is what everything adds. Medians over the runs; writes benchmarks/results_kernel.json.

    python benchmarks/bench_kernel.py [--repeat 200]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit
from results_io import write_results

from sim_core import integrator as I
from sim_core import layout as L
from sim_core import load_config, simulate
from sim_core.deployment import DeploymentRun
from sim_core.dynamics import WORK_SIZE, derivative, rhs
from sim_core.model import build_model


@njit(cache=False)
def _evaluate_each(ys, modes, P, plates, table, reps, with_loads):
    """Every state of ys in its modes, reps times over, with the loads (rhs) or without."""
    ydot = np.empty(ys.shape[1])
    aux = np.empty(L.N_AUX)
    work = np.empty(WORK_SIZE)
    for _ in range(reps):
        for i in range(ys.shape[0]):
            if with_loads:
                rhs(ys[i], modes[i], P, plates, table, ydot, aux, work)
            else:
                derivative(ys[i], modes[i], P, plates, table, ydot, work)


class Split:
    """The time of one run inside the compiled loop and inside the event location, and the
    loop's evaluations and accepted steps (integrator.run and DeploymentRun._locate_event
    wrapped while a run is timed)."""

    def __init__(self) -> None:
        self.kernel_s = self.events_s = 0.0
        self.evaluations = self.steps = self.located = 0

    def __enter__(self) -> Split:
        self._run, self._locate = I.run, DeploymentRun._locate_event

        def run(st, ist, *args):
            e0, b0 = int(ist[I.I_NEVAL]), int(ist[I.I_NBUF])
            t0 = time.perf_counter()
            code = self._run(st, ist, *args)
            self.kernel_s += time.perf_counter() - t0
            self.evaluations += int(ist[I.I_NEVAL]) - e0
            self.steps += int(ist[I.I_NBUF]) - b0
            return code

        def locate(dep):
            t0 = time.perf_counter()
            out = self._locate(dep)
            self.events_s += time.perf_counter() - t0
            self.located += 1
            return out

        I.run, DeploymentRun._locate_event = run, locate
        return self

    def __exit__(self, *exc) -> None:
        I.run, DeploymentRun._locate_event = self._run, self._locate


def per_evaluation_s(model, ys, modes, with_loads: bool, batches: int = 7) -> float:
    """Median cost of one evaluation over the run's states, s."""
    reps = max(1, int(20000 / len(ys)))
    _evaluate_each(ys, modes, model.P, model.plates, model.table, 1, with_loads)  # compile
    costs = []
    for _ in range(batches):
        t0 = time.perf_counter()
        _evaluate_each(ys, modes, model.P, model.plates, model.table, reps, with_loads)
        costs.append((time.perf_counter() - t0) / (reps * len(ys)))
    return statistics.median(costs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=200, help="nominal runs timed")
    args = ap.parse_args()

    cfg = load_config()
    res = simulate(cfg)  # warm: compiled or loaded from the cache
    walls, kernels, events, splits = [], [], [], []
    for _ in range(args.repeat):
        with Split() as s:
            t0 = time.perf_counter()
            simulate(cfg)
            walls.append(time.perf_counter() - t0)
        kernels.append(s.kernel_s)
        events.append(s.events_s)
        splits.append(s)
    s = splits[-1]  # every run takes the same steps: the counts of any
    model = build_model(cfg)
    ys = np.ascontiguousarray(res.y)
    modes = np.ascontiguousarray(res.mode[: len(res.t)])
    with_loads = per_evaluation_s(model, ys, modes, True)
    alone = per_evaluation_s(model, ys, modes, False)
    # the accepted points' evaluations carry the loads, the others (predictor, RK4 stages) not
    floor = s.steps * with_loads + (s.evaluations - s.steps) * alone
    wall, kernel, located = (statistics.median(x) for x in (walls, kernels, events))
    data = {
        "case": "nominal run on the defaults (F 0.7, T_SR 1.0 s)",
        "repeat": args.repeat,
        "steps": s.steps,
        "evaluations": s.evaluations,
        "evaluations_per_step": s.evaluations / s.steps,
        "events_located": s.located,
        "wall_ms": wall * 1e3,
        "kernel_ms": kernel * 1e3,
        "event_location_ms": located * 1e3,
        "rest_ms": (wall - kernel - located) * 1e3,
        "rhs_us": with_loads * 1e6,
        "derivative_us": alone * 1e6,
        "load_recovery_us": (with_loads - alone) * 1e6,
        "floor_ms": floor * 1e3,
        "step_control_ms": (kernel - floor) * 1e3,
        "kernel_over_floor": kernel / floor,
        "wall_over_floor": wall / floor,
        "us_per_step": wall / s.steps * 1e6,
    }
    path = write_results("benchmarks/results_kernel.json", "benchmarks/bench_kernel.py", data)
    for k, v in data.items():
        print(f"{k:22s} {v:.4g}" if isinstance(v, float) else f"{k:22s} {v}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
