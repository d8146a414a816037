"""The same numbers on every x86-64 CPU: every digest of tests/determinism_probe.py (the nominal
run, the kinematic lock under both steppers, the example suite offline with its sensor streams
and misses, the design point's sigma levels, the Monte Carlo inputs, the trim) is the same in
processes whose CPU dispatch was narrowed three ways:

* OpenBLAS forced to its Prescott kernel, and to its Haswell kernel (the kernels add in other
  orders: a DOP853 run took 12 steps more or fewer between them, when its sums went through BLAS);
* numba compiling for a generic x86-64 CPU with glibc's FMA and AVX code paths masked (the
  elementary functions of a CPU without FMA round differently in the last bit now and then) and
  numpy's AVX2 and AVX-512 loops disabled.

Each process is checked to have really taken its path (the BLAS kernel's name, numba's target,
a digest of libm's results that changes with its path), so that a probe which silently ran the
host's code cannot pass for a narrowed one.
"""

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

PROBE = Path(__file__).with_name("determinism_probe.py")
ROOT = PROBE.parents[1]

# glibc's tunables: the hardware capabilities that select libm's FMA variants (glibc >= 2.33
# names; older ones ignore the unknown names, and the libm digest then shows it)
NO_FMA = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-FMA4,-AVX512F"
ENVIRONMENTS = {
    "openblas_prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "openblas_haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "generic_cpu": {
        "OPENBLAS_CORETYPE": "Prescott",
        "NUMBA_CPU_NAME": "generic",
        "GLIBC_TUNABLES": NO_FMA,
        "NPY_DISABLE_CPU_FEATURES": "AVX2 FMA3 AVX512F AVX512_SKX",
    },
}


def _host_has_fma() -> bool:
    flags = Path("/proc/cpuinfo").read_text().split()
    return "fma" in flags and "avx2" in flags


def _probe(extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ENVIRONMENTS["generic_cpu"]}
    env.update(extra)
    out = subprocess.run(
        [sys.executable, str(PROBE)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def test_every_number_is_the_same_whatever_the_cpu_dispatch():
    with ThreadPoolExecutor(max_workers=2) as pool:
        got = dict(zip(ENVIRONMENTS, pool.map(_probe, ENVIRONMENTS.values()), strict=True))
    envs = {name: r["environment"] for name, r in got.items()}
    # each process took the path it was asked to take
    assert envs["openblas_prescott"]["openblas_core"] != envs["openblas_haswell"]["openblas_core"]
    assert envs["generic_cpu"]["numba_cpu"] == "generic"
    assert envs["openblas_prescott"]["numba_cpu"] != "generic"
    if _host_has_fma():
        assert envs["generic_cpu"]["libm"] != envs["openblas_prescott"]["libm"], (
            "GLIBC_TUNABLES did not move libm off its FMA path: the test would compare the "
            "host's path with itself"
        )
    reference = got["openblas_prescott"]["digests"]
    assert len(reference) > 20  # the runs, the suite's scenarios, sigma levels, inputs, trim
    for name, r in got.items():
        differing = sorted(k for k in reference if r["digests"].get(k) != reference[k])
        assert not differing, f"{name} differs from openblas_prescott in {differing}"


# What would make a result depend on the CPU again, found in sim_core's source by its syntax:
# the platform's elementary functions (Python's math, numpy's ufuncs: glibc or numpy's SIMD
# loops), BLAS (np.dot, @, np.linalg), a power of floats (Python's ** is the platform's pow) and
# numpy's normal draws (the ziggurat's tails call the platform's exp and log1p).
PLATFORM_MATH = {
    "sin", "cos", "tan", "exp", "expm1", "log", "log1p", "log2", "log10", "atan", "atan2",
    "asin", "acos", "pow", "hypot", "sinh", "cosh", "tanh", "erf", "erfc", "cbrt", "exp2",
}  # fmt: skip
NUMPY_CPU = PLATFORM_MATH | {
    "arctan", "arctan2", "arcsin", "arccos", "power", "float_power", "dot", "matmul", "einsum",
    "inner", "outer", "vdot", "tensordot", "linalg",
}  # fmt: skip
GENERATOR_DISPATCH = {"standard_normal", "normal", "exponential", "gamma", "lognormal"}
# where they may stay, and why
EXEMPT = {
    "sim_core/flat_plate.py": "the generator of the shipped table, run once by hand",
    "sim_core/fpmath.py": "the platform's sin and cos beyond the exact reduction (1.6e6 rad)",
    "sim_core/config.py": "the inertia check's eigenvalues refuse a tensor; they are no result",
}


def test_no_cpu_dispatched_arithmetic_in_sim_core():
    import ast

    found = []
    for path in sorted((ROOT / "sim_core").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in EXEMPT:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            where = f"{rel}:{getattr(node, 'lineno', '?')}"
            if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Pow, ast.MatMult)):
                if not (
                    isinstance(node.left, ast.Constant) and isinstance(node.right, ast.Constant)
                ):
                    found.append(f"{where}: {ast.unparse(node)}")
            elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
                mod, name = node.value.id, node.attr
                if (mod == "math" and name in PLATFORM_MATH) or (mod == "np" and name in NUMPY_CPU):
                    found.append(f"{where}: {mod}.{name}")
            if isinstance(node, ast.Attribute) and node.attr in GENERATOR_DISPATCH:
                ours = isinstance(node.value, ast.Name) and node.value.id == "fpmath"
                if not ours:
                    found.append(f"{where}: .{node.attr} (sim_core.fpmath.standard_normal)")
    assert not found, "CPU-dependent arithmetic (use sim_core.fpmath): " + "; ".join(found)
