"""Shared fixtures and the rule that independent checks never skip silently.

``make test`` (and so CI) sets ``MARSDEPLOY_REQUIRE_ALL=1``: a test module that needs an optional
engine or tool imports it with :func:`require`, which then raises instead of skipping, and any
skip at all fails the session. Without the variable (a quick local run) a missing engine skips
the module, and ``-rs`` lists why.
"""

import contextlib
import importlib
import os
import warnings

import numpy as np
import pytest

from sim_core import layout as L
from sim_core import load_config
from sim_core.dynamics import body_states

REQUIRE_ALL = os.environ.get("MARSDEPLOY_REQUIRE_ALL") == "1"

# ---- tests run on several processes at once (pytest-xdist, `make test`: -n 2 --dist loadfile) --
# Each worker is one test file at a time; what two workers could share is made theirs alone.
WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
# the explicit --domain-id values of the tests: above the range a run draws a free domain from
# (so a test's run that draws one never takes a domain another test asked for), each worker its
# own block, handed out in turn (a block is long enough that a domain comes round again only
# long after the run that had it ended)
TEST_DOMAINS = range(102, 233)  # sim_core.interface.dds: RANDOM_DOMAINS ends at 101, 232 the last
_BLOCK = len(TEST_DOMAINS) // max(WORKERS, 1)
_next_domain = [TEST_DOMAINS.start + WORKER * _BLOCK]


def fresh_domain(n: int = 1) -> int:
    """The first of ``n`` consecutive ROS domain IDs (``--jobs n`` takes n) that no other test of
    this session uses now."""
    start = TEST_DOMAINS.start + WORKER * _BLOCK
    if _next_domain[0] + n > start + _BLOCK:
        _next_domain[0] = start
    d = _next_domain[0]
    _next_domain[0] += n
    return d


def pytest_configure(config):
    """Under xdist, each worker its own temporary directory (its runs' scratch folders, and the
    tests that look for leftovers there, never see another worker's)."""
    if "PYTEST_XDIST_WORKER" in os.environ:
        import tempfile
        from pathlib import Path

        run = os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getppid()))
        base = Path(tempfile.gettempdir()) / f"marsdeploy-tests-{run[:12]}-gw{WORKER}"
        base.mkdir(parents=True, exist_ok=True)
        os.environ["TMPDIR"] = str(base)
        tempfile.tempdir = None  # re-read TMPDIR
        config._worker_tmp = base


def pytest_unconfigure(config):
    base = getattr(config, "_worker_tmp", None)
    if base is not None:
        import shutil

        shutil.rmtree(base, ignore_errors=True)


# |graph - simulate| for a margin (N m for the moments): the graph's simulator steps the same run
# and its loads' peak hold carries the refined extremes of every integrator step, float64 on the
# wire, so its monitor evaluates the same numbers; only float rounding is left (the offline
# replica of the nodes, tests/test_sampling.py, shows why and measures it: 0 to 4e-15).
GRAPH_MARGIN_TOL = 1e-12


def require(module: str):
    """Import an independent check's engine; skip without it, unless REQUIRE_ALL (then fail)."""
    if REQUIRE_ALL:
        return importlib.import_module(module)
    return pytest.importorskip(module)


@contextlib.contextmanager
def loopback_dask_scheduler():
    """The address of an in-process Dask cluster on loopback (one worker, one thread), closed
    on leaving; skips (fails under REQUIRE_ALL) without dask.distributed."""
    distributed = require("dask.distributed")
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp://",
        host="127.0.0.1",
        dashboard_address=None,
    )
    try:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        yield cluster.scheduler_address
    finally:
        cluster.close()


def pytest_sessionfinish(session, exitstatus):
    if not REQUIRE_ALL:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter else []
    if skipped:
        reporter.write_line(
            f"MARSDEPLOY_REQUIRE_ALL=1 and {len(skipped)} test(s) skipped: every "
            "independent check must run here",
            red=True,
        )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture(scope="session")
def cfg():
    return load_config()


def momenta(model, y):
    """Total linear momentum (N frame) and angular momentum about the system CG (N frame)."""
    bs = np.empty((3, 13))
    body_states(y, model.P, bs)
    m = model.masses
    p = bs[:, 0:3]
    v = bs[:, 3:6]
    cg = (m[:, None] * p).sum(0) / m.sum()
    lin = (m[:, None] * v).sum(0)
    ang = np.zeros(3)
    for i in range(3):
        q = bs[i, 6:10]
        w, x, yq, z = q
        R = np.array(
            [
                [1 - 2 * (yq * yq + z * z), 2 * (x * yq - w * z), 2 * (x * z + w * yq)],
                [2 * (x * yq + w * z), 1 - 2 * (x * x + z * z), 2 * (yq * z - w * x)],
                [2 * (x * z - w * yq), 2 * (yq * z + w * x), 1 - 2 * (x * x + yq * yq)],
            ]
        )
        ang += m[i] * np.cross(p[i] - cg, v[i]) + R @ (model.inertia(i) @ bs[i, 10:13])
    return lin, ang


# Conservation runs: no air, no gravity, no contact, tight tolerances.
VACUUM = {
    "aero.enabled": False,
    "gravity.enabled": False,
    "simulation.contact_enabled": False,
    "integrator.rtol": 1e-10,
    "integrator.atol": 1e-10,
}


def kinetic_energy(model, y):
    bs = np.empty((3, 13))
    body_states(y, model.P, bs)
    m = model.masses
    ke = 0.0
    for i in range(3):
        w = bs[i, 10:13]
        ke += 0.5 * m[i] * bs[i, 3:6] @ bs[i, 3:6] + 0.5 * w @ model.inertia(i) @ w
    return ke


__all__ = [
    "GRAPH_MARGIN_TOL",
    "VACUUM",
    "L",
    "fresh_domain",
    "kinetic_energy",
    "momenta",
    "require",
]


def require_browser() -> str:
    """The Chromium executable for a test in a real browser; without one, a loud warning and a
    skip (a failure under REQUIRE_ALL, as in CI)."""
    from marsdeploy_tools.webshot import browser

    exe = browser()
    if exe is None:
        msg = "NO BROWSER: chromium is not installed (apt-get install chromium); not checked"
        warnings.warn(msg, stacklevel=2)
        if REQUIRE_ALL:
            pytest.fail(msg)
        pytest.skip(msg)
    return exe
