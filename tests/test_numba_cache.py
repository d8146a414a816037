"""The compiled kernels' cache is keyed by every source of sim_core, whatever was imported first.

numba invalidates a cached function when its own file changes, not when a function it calls in
another module does; a program that imported numba before sim_core would otherwise read numba's
default cache beside the sources and could run a kernel compiled against older callees.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import sys
{first}
import sim_core
from sim_core import _numba_cache, integrator, load_config, simulate
simulate(load_config())
print(integrator.run._cache._cache_path)
print(_numba_cache.cache_dir())
"""


def _probe(first: str, env: dict) -> tuple[Path, Path]:
    """(where the nominal run's kernel is cached, sim_core's keyed folder) in a new process that
    runs ``first`` before importing sim_core."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(first=first)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return Path(out[0]), Path(out[1])


@pytest.mark.parametrize("first", ["", "import numba", "from numba import njit"])
def test_kernels_cache_under_the_sources_key(first):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    path, keyed = _probe(first, env)
    assert path.is_relative_to(keyed), (path, keyed)


def test_a_set_numba_cache_dir_is_left_alone(tmp_path):
    path, _ = _probe("import numba", dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    assert path.is_relative_to(tmp_path)
