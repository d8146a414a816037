"""The mutation check's choice of the numba kernels a mutant compiles afresh
(tools/mutation_check.py kernel_dependents): every kernel that can see the mutated text, and no
other, so that a mutant runs the code of its mutated sources and nothing is compiled twice."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import mutation_check as M  # noqa: E402

KERNEL_MODULES = {"aero", "dop853", "dynamics", "environment", "events", "fpmath"}
KERNEL_MODULES |= {"integrator", "refinement_kernels", "simulation", "vec"}


def test_the_modules_with_kernels_are_found():
    found = {p.stem for p in (ROOT / "sim_core").glob("*.py") if M.kernel_reads(p.read_text())[0]}
    assert found == KERNEL_MODULES


def test_each_mutated_file_recompiles_the_kernels_that_see_it():
    dep = lambda path: M.kernel_dependents(ROOT, path)  # noqa: E731
    # read by no kernel: the kernels of the unmutated sources are the mutant's own
    for path in ("sim_core/model.py", "sim_core/sensors.py", "sim_core/data/defaults.yaml"):
        assert dep(path) == set(), path
    # a change in the right-hand side reaches everything that calls it, and nothing else
    assert dep("sim_core/dynamics.py") == {"dynamics", "integrator", "events", "dop853"}
    # the peak refinement's rule reaches its compiled loops; the rest of the evaluation no kernel
    assert dep("sim_core/refinement.py") == {"refinement_kernels"}
    assert dep("sim_core/evaluation.py") == set()
    # the libm: every kernel but the peak refinement's (comparisons only)
    assert dep("sim_core/fpmath.py") == KERNEL_MODULES - {"refinement_kernels"}
    # the state layout's constants are frozen into the kernels that index with them
    assert {"dynamics", "integrator"} <= dep("sim_core/layout.py")
    for m in M.MUTANTS:  # every listed mutant's own kernels are among those recompiled
        if m.path.endswith(".py") and Path(m.path).stem in KERNEL_MODULES:
            assert Path(m.path).stem in dep(m.path), m.name


def test_a_constant_reaches_a_kernel_through_a_plain_module(tmp_path):
    """A kernel that reads a constant of a module without kernels, computed at import from a
    third module, is stale when the third changes; so is one whose module builds a table at
    import with a plain function; a kernel that reads neither is not."""
    pkg = tmp_path / "sim_core"
    pkg.mkdir()
    (pkg / "c.py").write_text("C = 2.0\n")
    (pkg / "b.py").write_text("from .c import C\n\nK = 3.0 * C\n\n\ndef plain():\n    return 1\n")
    (pkg / "a.py").write_text(
        "from numba import njit\nfrom .b import K, plain\n\n\n@njit(cache=True)\n"
        "def kernel(x):\n    return K * x\n\n\ndef python_level():\n    return plain()\n"
    )
    (pkg / "e.py").write_text("E = 1.0\n")
    (pkg / "t.py").write_text(
        "import numpy as np\nfrom numba import njit\nfrom .e import E\n\n\ndef make():\n"
        "    return np.full(3, E)\n\n\nTABLE = make()\n\n\n@njit\ndef kernel(i):\n"
        "    return TABLE[i]\n"
    )
    (pkg / "d.py").write_text(
        "from numba import njit\nfrom .b import plain\n\n\n@njit\ndef kernel(x):\n"
        "    return x\n\n\ndef python_level():\n    return plain()\n"
    )
    dep = lambda name: M.kernel_dependents(tmp_path, f"sim_core/{name}.py")  # noqa: E731
    assert dep("c") == {"a"}
    assert dep("b") == {"a"}
    assert dep("e") == {"t"}
    assert dep("d") == {"d"}
    assert dep("a") == {"a"}


def test_kernels_compiled_in_one_copy_are_loaded_by_another(tmp_path):
    """relocated_kernels: a kernel compiled from a copy of the sources at one path is loaded, not
    compiled again, by the same sources at another path (a slot's), and gives its result."""
    source = "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n"
    first, second = tmp_path / "a" / "project", tmp_path / "b" / "project"
    for project in (first, second):  # a sim_core of one kernel
        (project / "sim_core").mkdir(parents=True)
        (project / "sim_core" / "__init__.py").write_text("")
        (project / "sim_core" / "k.py").write_text(source)

    def run(project, cache):
        env = dict(os.environ, PYTHONPATH=str(project), NUMBA_CACHE_DIR=str(cache))
        env["NUMBA_DEBUG_CACHE"] = "1"
        out = subprocess.run(
            [sys.executable, "-c", "from sim_core.k import twice; print(twice(21.0))"],
            env=env,
            cwd=project,
            capture_output=True,
            text=True,
            check=True,
        )
        return out.stdout

    compiled = run(first, tmp_path / "a" / "kernels")
    assert "data saved" in compiled and compiled.strip().endswith("42.0")
    M.relocated_kernels(tmp_path / "a" / "kernels", first, tmp_path / "b" / "kernels", second)
    loaded = run(second, tmp_path / "b" / "kernels")
    assert "data loaded" in loaded and "data saved" not in loaded, loaded
    assert loaded.strip().endswith("42.0")
    # without the relocation the other copy compiles its own
    shutil.rmtree(tmp_path / "b" / "kernels")
    assert "data saved" in run(second, tmp_path / "b" / "kernels")
