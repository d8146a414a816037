"""Point numba's on-disk cache at a folder keyed by the hash of sim_core's sources.

numba invalidates a cached function when its own file changes, not when a function it calls in
another module does; keying the whole cache on every source file makes a stale kernel impossible.
Runs when sim_core is imported, before its kernels are declared: numba reads NUMBA_CACHE_DIR
into its config when numba is imported, so when a program imported numba first, its config is set
too. A user-set NUMBA_CACHE_DIR is left alone.
"""

import hashlib
import os
import sys
from pathlib import Path


def cache_dir() -> Path:
    """The folder of these sources' kernels: under the user's cache, keyed by their hash."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(here.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "marsdeploy" / "numba" / digest.hexdigest()[:16]


def configure() -> None:
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before sim_core: its config has read the environment
        numba.core.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
