"""Prints, as JSON, a digest of every number a set of runs produces; run as a script in a
process whose CPU dispatch was narrowed (tests/test_determinism.py compares the digests).

The runs: the nominal deployment under ABM, the kinematic lock under ABM and DOP853, every
scenario of the example suite offline (with its sensor stream and the misses of its
expectations), the design point's sigma levels and normal probabilities, the Monte Carlo inputs
of both modes and the trim.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import json
import math
import os
import sys
from pathlib import Path

import llvmlite.binding as llvm
import numba
import numpy as np

from sim_core import load_config, simulate
from sim_core.recording import simulation_messages
from sim_core.robustness.analysis import mc_jobs, point_sigma
from sim_core.robustness.runner import run_job, sensitivity_jobs
from sim_core.robustness.sigma import p_one_sided
from sim_core.scenario import load_suite
from sim_core.trace import trace_from_messages
from sim_core.trim import trim

SUITE = Path(__file__).resolve().parents[1] / "examples" / "fsil_suite.yaml"


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(json.dumps(p, sort_keys=True, default=repr).encode())
    return h.hexdigest()[:20]


def _run_digest(r, misses=None) -> dict:
    n = len(r.t)
    sensors = [repr(f) for f in (r.flight.frames if r.flight is not None else [])]
    return {
        "steps": n,
        "digest": _digest(
            r.t, r.y, r.aux, r.evaluation.to_dict(), [repr(e) for e in r.events], sensors, misses
        ),
    }


def libm_digest() -> str:
    """A digest of the platform's pow, exp, sin and log (Python's math, glibc) at 100 000
    arguments: it changes with the code path libm picks for the CPU (with FMA or without)."""
    x = np.random.default_rng(0).uniform(0.01, 100.0, 100_000)
    vals = [
        f(v) for v in x.tolist() for f in (lambda v: math.pow(v, 2.0), math.exp, math.sin, math.log)
    ]
    return _digest(np.array(vals))


def environment() -> dict:
    """What this process's CPU dispatch picked: numpy's OpenBLAS kernel, numba's target CPU, and
    the digest of libm's code path (:func:`libm_digest`)."""
    core = "unknown"
    libs = glob.glob(
        os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "*openblas*")
    )
    for lib in libs:
        dll = ctypes.CDLL(lib)
        for name in (
            "scipy_openblas_get_corename64_",
            "scipy_openblas_get_corename",
            "openblas_get_corename",
        ):
            if hasattr(dll, name):
                getter = getattr(dll, name)
                getter.restype = ctypes.c_char_p
                core = getter().decode()
                break
    return {
        "openblas_core": core,
        "numba_cpu": numba.config.CPU_NAME or llvm.get_host_cpu_name(),
        "libm": libm_digest(),
    }


def probe() -> dict:
    cfg = load_config()
    kin = cfg.replace(**{"hinges.lock.model": "kinematic"})
    out = {
        "nominal_abm": _run_digest(simulate(cfg)),
        "kinematic_abm": _run_digest(simulate(kin)),
        "kinematic_dop853": _run_digest(simulate(kin.replace(**{"integrator.method": "dop853"}))),
    }
    for sc in load_suite(SUITE):
        c = sc.config(cfg)
        r = simulate(c, record_sensors=True)
        trace = trace_from_messages(simulation_messages(r))
        misses = [m.to_dict() for m in sc.expect.misses(r.evaluation.to_dict(), trace)]
        out[f"suite:{sc.name}"] = _run_digest(r, misses)
    for joint in (True, False):
        jobs = mc_jobs(cfg, 0.7, 1.0, 200, joint, seed=7)
        out[f"mc_inputs:{'joint' if joint else 'single'}"] = _digest([j.inputs for j in jobs])
    by_key = {j.run_key: run_job(cfg, j) for j in sensitivity_jobs(cfg, 0.7, 1.0)}
    ps = point_sigma(cfg, 0.7, 1.0, by_key)
    levels = [v for row in ps.n.values() for v in row.values()]
    out["sigma_levels"] = _digest(ps.n, ps.sigma_e, ps.n_min, [p_one_sided(v) for v in levels])
    out["trim"] = _digest(trim(cfg).to_dict())
    return out


if __name__ == "__main__":
    json.dump(
        {"environment": environment(), "digests": probe()}, sys.stdout, indent=1, sort_keys=True
    )
