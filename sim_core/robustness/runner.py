"""Jobs (one simulation each), their execution on local processes or a Dask cluster, progress.

A job is a run key plus the config overrides of that run. Jobs go to workers in batches, so the
per-task overhead stays small next to a simulation of a few milliseconds; each batch comes back as
finished :class:`~sim_core.robustness.store.RunRecord` rows that the caller commits at once. A
worker builds the base configuration once; each run's configuration is derived from it
(``Config.replace`` rebuilds only the sections the run's keys are in) and its model shares the
base's bodies, geometry, hinges and tail (``build_model``), so a run packs only what it changes.

Every ending of an execution commits what has finished and stops the local worker processes: the
normal end, Ctrl-C (and SIGTERM or SIGHUP, which the command line turns into the same
interruption), an exception. A worker also dies with its parent when the parent is killed outright
(Linux: ``PR_SET_PDEATHSIG``). A run whose flight software fails (a
:class:`~sim_core.sequencers.SequencerError`) is not a physical outcome: it stops the execution
with a :class:`FlightSoftwareError` and is not stored.
"""

from __future__ import annotations

import ctypes
import math
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config, ConfigError, from_dict
from ..interface.names import FAILURE, MARGIN_NAMES, NUMERICAL
from ..sequencers import SequencerError
from .store import RunRecord, Store

# The size of a grid: its jobs (one per run, about 0.5 kB each, 5 runs per design point with
# forward differences, 9 with central) are all held in memory while it runs.
# One axis of 1000 values steps F by 1.5e-3 or T_SR by 2 ms over the default ranges, far finer
# than the sigma levels change; the whole grid is at most about 23 times the paper's 21 x 21.
MAX_AXIS_VALUES = 1000
MAX_GRID_POINTS = 10_000
# Workers are local processes, each a Python interpreter with the model (tens of MB); more than
# this is a slip (the machine's cores are the useful number).
MAX_WORKERS = 256


class FlightSoftwareError(RuntimeError):
    """A run's flight software failed (a :class:`~sim_core.sequencers.SequencerError`, in this
    process, a worker process or on a Dask worker): its text (the sequencer, the method, the
    exception's type and message, the file and line) and ``to_dict()`` carried back as plain
    data, since a SequencerError itself does not survive pickling. The command stops with it
    (exit 1); nothing of that run is stored."""

    def __init__(self, text: str, details: dict):
        super().__init__(text, details)
        self.details = details

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Job:
    run_key: str
    kind: str  # "sens" or "mc"
    F: float
    T_SR: float
    dispersion: str  # "nominal", a dispersion name, or "joint"
    side: int
    seed: int | None
    inputs: dict[str, float]  # config key -> value


def fmt(x: float) -> str:
    """Stable text of a design variable for run keys."""
    return f"{float(x):.10g}"


def parse_range(text: str, name: str) -> np.ndarray:
    """'start:stop:count' (inclusive, like the paper's 21 x 21 grid) or a comma list, of at most
    MAX_AXIS_VALUES values (a ConfigError naming ``name`` past that, before anything is made)."""
    bad = ConfigError(f"{name} must be start:stop:count or a comma list, got '{text}'")
    parts = text.split(":") if ":" in text else text.split(",")
    if ":" in text:
        try:
            a, b, n = parts
            start, stop, count = float(a), float(b), int(n)
        except ValueError:
            raise bad from None
        if count < 1:
            raise bad
        _check_axis(count, name)
        vals = np.linspace(start, stop, count)
    else:
        _check_axis(len(parts), name)
        try:
            vals = np.array([float(v) for v in parts])
        except ValueError:
            raise bad from None
    if not np.all(np.isfinite(vals)) or np.any(vals < 0):
        raise ConfigError(f"{name} values must be finite and >= 0, got '{text}'")
    return vals


def _check_axis(count: int, name: str) -> None:
    if count > MAX_AXIS_VALUES:
        raise ConfigError(
            f"{name}: {count} values, more than the {MAX_AXIS_VALUES} a grid axis takes "
            "(finer than the sigma levels change; every run is held in memory)"
        )


def check_grid_size(n_F: int, n_T_SR: int) -> None:
    """ConfigError naming --F and --t-sr when the grid has more than MAX_GRID_POINTS points."""
    if n_F * n_T_SR > MAX_GRID_POINTS:
        raise ConfigError(
            f"--F x --t-sr: {n_F} x {n_T_SR} = {n_F * n_T_SR} design points, more than the "
            f"{MAX_GRID_POINTS} a grid takes (every run is held in memory; the paper's grid is "
            "21 x 21)"
        )


def check_workers(workers: int | None) -> None:
    """ConfigError naming --workers unless it is None (all cores) or 1 to MAX_WORKERS."""
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise ConfigError(
            f"--workers must lie in [1, {MAX_WORKERS}] (local processes), got {workers}"
        )


def check_scheduler(address: str) -> None:
    """ConfigError naming --scheduler unless ``address`` is a Dask scheduler address
    (``tcp://host:port``, or another scheme Dask knows); whether anybody listens there is known
    only on connecting (:func:`connect_scheduler`)."""
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
        from distributed.comm.registry import get_backend
    except ImportError:  # pragma: no cover - dask is a declared dependency
        raise ConfigError(
            "--scheduler needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme != "inproc":
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise ConfigError(
            f"--scheduler: '{address}' is not a scheduler address (e.g. tcp://host:8786): {exc}"
        ) from None


def connect_scheduler(address: str, timeout_s: float = 10.0):
    """A Dask client of the scheduler at ``address`` (checked by :func:`check_scheduler`);
    ConfigError naming --scheduler when it cannot be reached within ``timeout_s``."""
    check_scheduler(address)
    from dask.distributed import Client

    try:
        return Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(
            f"--scheduler: cannot reach a scheduler at '{address}' within {timeout_s:g} s: {exc}"
        ) from None


def nominal_inputs(cfg: Config) -> dict[str, float]:
    """Every dispersion at its mean."""
    return {d.key: d.mean for _, d in cfg.dispersions.items()}


def sensitivity_jobs(cfg: Config, F: float, T_SR: float) -> list[Job]:
    """The runs of Eqs. (4)-(6) at one design point: nominal plus one (two) per dispersion."""
    base = nominal_inputs(cfg)
    sides = (1,) if cfg.robustness.difference == "forward" else (1, -1)
    pre = f"sens|F={fmt(F)}|T_SR={fmt(T_SR)}"
    jobs = [Job(f"{pre}|nominal|0", "sens", F, T_SR, "nominal", 0, None, dict(base))]
    for name, d in cfg.dispersions.items():
        for s in sides:
            inputs = dict(base)
            inputs[d.key] = d.mean + s * cfg.step(name)
            jobs.append(Job(f"{pre}|{name}|{s:+d}", "sens", F, T_SR, name, s, None, inputs))
    return jobs


def grid_jobs(cfg: Config, Fs: Iterable[float], T_SRs: Iterable[float]) -> list[Job]:
    return [j for F in Fs for T in T_SRs for j in sensitivity_jobs(cfg, F, T)]


def unique(jobs: list[Job]) -> list[Job]:
    """Jobs with duplicate run keys removed, order kept."""
    seen: set[str] = set()
    out = []
    for j in jobs:
        if j.run_key not in seen:
            seen.add(j.run_key)
            out.append(j)
    return out


# ---- worker side ---------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _worker_config(cfg_tree: dict, source_dir: str) -> Config:
    key = repr(sorted(cfg_tree.items())) + source_dir
    if _WORKER.get("key") != key:
        _WORKER["key"] = key
        _WORKER["cfg"] = from_dict(cfg_tree, source_dir)
    return _WORKER["cfg"]


def run_job(cfg: Config, job: Job) -> RunRecord:
    """One simulation; an exception of the model inside is recorded as a failure, never raised.
    A failure of the flight software is not the aircraft's: it raises FlightSoftwareError."""
    from ..simulation import simulate

    t0 = time.perf_counter()
    try:
        c = cfg.replace(**{"deployment.F": job.F, "deployment.T_SR": job.T_SR, **job.inputs})
        ev = simulate(c).evaluation
        status, reason, margins = ev.status, ev.failure_reason, ev.margins
        lock, extrema = ev.lock_time, ev.extrema
        cause, slack, wing_end = ev.failure_cause, ev.lock_slack_s, ev.wing_end
    except SequencerError as exc:
        raise FlightSoftwareError(f"{exc} (run {job.run_key})", exc.to_dict()) from None
    except Exception as exc:  # a crash is a failed run with its reason; the grid goes on
        status, reason = FAILURE, f"simulation error: {type(exc).__name__}: {exc}"
        margins = dict.fromkeys(MARGIN_NAMES, math.nan)
        lock, extrema = {"right": None, "left": None}, {}
        cause, slack, wing_end = NUMERICAL, None, {}  # the computation failed, not the aircraft
    return RunRecord(
        job.run_key,
        job.kind,
        job.F,
        job.T_SR,
        job.dispersion,
        job.side,
        job.seed,
        job.inputs,
        status,
        reason,
        margins,
        lock,
        extrema,
        time.perf_counter() - t0,
        failure_cause=cause,
        lock_slack_s=slack,
        wing_end=wing_end,
    )


def run_batch(cfg_tree: dict, source_dir: str, jobs: list[Job]) -> list[RunRecord]:
    """Worker entry point (processes and Dask): build the config once (per worker: the same
    tree is not built again), run the batch."""
    cfg = _worker_config(cfg_tree, source_dir)
    return [run_job(cfg, j) for j in jobs]


# ---- progress ------------------------------------------------------------------------------------
class Progress:
    """A one-line progress report on stderr: done/total, rate, ETA."""

    def __init__(self, total: int, label: str, stream=None, min_interval: float = 0.5):
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.interval = min_interval if self.tty else 5.0
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = 0.0

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self._last >= self.interval or self.done >= self.total:
            self._last = now
            self._print(now)

    def _print(self, now: float) -> None:
        el = max(now - self.t0, 1e-9)
        rate = self.done / el
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        line = (
            f"{self.label}: {self.done}/{self.total} runs ({pct:.0f} %), {rate:.1f} runs/s, "
            f"elapsed {el:.0f} s, ETA {eta:.0f} s"
        )
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(line, end=end, file=self.stream, flush=True)


def _batches(jobs: list[Job], workers: int, size: int | None) -> list[list[Job]]:
    if size is None:
        size = max(1, min(40, math.ceil(len(jobs) / (8 * max(1, workers)))))
    return [jobs[i : i + size] for i in range(0, len(jobs), size)]


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>: the signal a process gets when its parent dies


def _worker_init(parent_pid: int) -> None:
    """Each local worker process, at its start: Ctrl-C is left to the parent (which commits what
    has finished and stops the workers); SIGTERM and SIGHUP end it (not the parent's handlers,
    inherited by the fork); and it gets SIGTERM when its parent dies, even SIGKILLed (Linux)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - every Linux libc has prctl
            pass
    if os.getppid() != parent_pid:  # the parent died before the line above took effect
        os._exit(1)


def _pool_context():
    """Workers are forked from the main thread on Linux, so that their parent is this process
    (its death signals them) and the thread that made them lives as long as it does."""
    if sys.platform.startswith("linux"):
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context()


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the worker processes now (their running batches are
    lost; every finished one is already committed)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(5.0)
        if p.is_alive():
            p.kill()
            p.join(5.0)


def _finished(fut: Future) -> bool:
    return fut.done() and not fut.cancelled() and fut.exception() is None


def _local(cfg: Config, batches, workers: int, commit: Callable[[list[RunRecord]], None]) -> None:
    tree, src = cfg.to_dict(), cfg.source_dir
    if workers <= 1:
        for b in batches:
            commit(run_batch(tree, src, b))
        return
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_pool_context(),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    uncommitted: set[Future] = set()
    ended = False
    try:
        uncommitted = {pool.submit(run_batch, tree, src, b) for b in batches}
        pending = set(uncommitted)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                commit(fut.result())
                uncommitted.discard(fut)
        ended = True
    except KeyboardInterrupt:  # batches that finished as it came are kept too
        for fut in list(uncommitted):
            if _finished(fut):
                commit(fut.result())
        raise
    finally:
        if ended:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _dask(cfg: Config, batches, client, commit: Callable[[list[RunRecord]], None]) -> None:
    from dask.distributed import as_completed

    tree, src = cfg.to_dict(), cfg.source_dir
    futures = []
    try:
        futures = [client.submit(run_batch, tree, src, b, pure=False) for b in batches]
        for fut in as_completed(futures):
            commit(fut.result())
    finally:
        client.cancel([f for f in futures if not f.done()])
        client.close()


def execute(
    cfg: Config,
    jobs: list[Job],
    store: Store,
    workers: int | None = None,
    scheduler: Any = None,
    label: str = "runs",
    batch_size: int | None = None,
    on_batch: Callable[[list[RunRecord]], None] | None = None,
    stream=None,
) -> tuple[int, int]:
    """Run the jobs not yet in the store; commit each batch as it finishes.

    ``scheduler``: None (local processes), a Dask scheduler address or a connected
    ``dask.distributed.Client`` (:func:`connect_scheduler`; it is closed at the end).
    Returns (computed, already stored). Ctrl-C stops after committing what has finished; a
    FlightSoftwareError stops the execution and is raised.
    """
    done = store.done_keys()
    missing = [j for j in jobs if j.run_key not in done]
    already = len(jobs) - len(missing)
    stream = stream or sys.stderr
    workers = workers or os.cpu_count() or 1
    client = connect_scheduler(scheduler) if isinstance(scheduler, str) else scheduler
    if not missing:
        print(f"{label}: all {len(jobs)} runs already in {store.path}", file=stream)
        if client is not None:
            client.close()
        return 0, already
    where = (
        f"Dask scheduler {client.scheduler.address}"
        if client is not None
        else f"{workers} local process(es)"
    )
    print(
        f"{label}: computing {len(missing)} of {len(jobs)} runs ({already} already in "
        f"{store.path}) on {where}",
        file=stream,
    )
    batches = _batches(missing, workers, batch_size)
    prog = Progress(len(missing), label, stream)
    computed = 0

    def commit(records: list[RunRecord]) -> None:
        nonlocal computed
        store.add(records)
        computed += len(records)
        prog.update(len(records))
        if on_batch:
            on_batch(records)

    try:
        if client is not None:
            _dask(cfg, batches, client, commit)
        else:
            _local(cfg, batches, workers, commit)
    except KeyboardInterrupt:
        print(
            f"\n{label}: interrupted; {already + computed} of {len(jobs)} runs are stored in "
            f"{store.path}; run the same command again to resume",
            file=stream,
        )
        raise
    return computed, already
