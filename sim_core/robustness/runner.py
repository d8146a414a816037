"""Jobs (one simulation each), their execution on local processes or a Dask cluster, progress.

A job is a run key plus the config overrides of that run. Jobs go to workers in batches, so the
per-task overhead stays small next to a ~10 ms simulation; each batch comes back as finished
:class:`~sim_core.robustness.store.RunRecord` rows that the caller commits at once.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config, ConfigError, from_dict
from ..interface.names import FAILURE, MARGIN_NAMES
from .store import RunRecord, Store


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
    """'start:stop:count' (inclusive, like the paper's 21 x 21 grid) or a comma list."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            n_i = int(n)
            if n_i < 1:
                raise ValueError
            vals = np.linspace(float(a), float(b), n_i)
        else:
            vals = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ConfigError(
            f"{name} must be start:stop:count or a comma list, got '{text}'"
        ) from None
    if not np.all(np.isfinite(vals)) or np.any(vals < 0):
        raise ConfigError(f"{name} values must be finite and >= 0, got '{text}'")
    return vals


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
    """One simulation; an exception inside is recorded as a failure, never raised."""
    from ..simulation import simulate

    t0 = time.perf_counter()
    try:
        c = cfg.replace(**{"deployment.F": job.F, "deployment.T_SR": job.T_SR, **job.inputs})
        ev = simulate(c).evaluation
        status, reason, margins = ev.status, ev.failure_reason, ev.margins
        lock, extrema = ev.lock_time, ev.extrema
    except Exception as exc:  # a crash is a failed run with its reason; the grid goes on
        status, reason = FAILURE, f"simulation error: {type(exc).__name__}: {exc}"
        margins = dict.fromkeys(MARGIN_NAMES, math.nan)
        lock, extrema = {"right": None, "left": None}, {}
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
    )


def run_batch(cfg_tree: dict, source_dir: str, jobs: list[Job]) -> list[RunRecord]:
    """Worker entry point (processes and Dask): build the config once, run the batch."""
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


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which commits what has finished and stops."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local(cfg: Config, batches, workers: int) -> Iterator[list[RunRecord]]:
    tree, src = cfg.to_dict(), cfg.source_dir
    if workers <= 1:
        for b in batches:
            yield run_batch(tree, src, b)
        return
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    try:
        pending = {pool.submit(run_batch, tree, src, b) for b in batches}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _dask(cfg: Config, batches, scheduler: str) -> Iterator[list[RunRecord]]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is a declared dependency
        raise ConfigError(
            "--scheduler needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--scheduler: cannot reach '{scheduler}': {exc}") from None
    tree, src = cfg.to_dict(), cfg.source_dir
    try:
        futures = [client.submit(run_batch, tree, src, b, pure=False) for b in batches]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()


def execute(
    cfg: Config,
    jobs: list[Job],
    store: Store,
    workers: int | None = None,
    scheduler: str | None = None,
    label: str = "runs",
    batch_size: int | None = None,
    on_batch: Callable[[list[RunRecord]], None] | None = None,
    stream=None,
) -> tuple[int, int]:
    """Run the jobs not yet in the store; commit each batch as it finishes.

    Returns (computed, already stored). Ctrl-C stops after committing what has finished.
    """
    done = store.done_keys()
    missing = [j for j in jobs if j.run_key not in done]
    already = len(jobs) - len(missing)
    stream = stream or sys.stderr
    workers = workers or os.cpu_count() or 1
    if not missing:
        print(f"{label}: all {len(jobs)} runs already in {store.path}", file=stream)
        return 0, already
    where = f"Dask scheduler {scheduler}" if scheduler else f"{workers} local process(es)"
    print(
        f"{label}: computing {len(missing)} of {len(jobs)} runs ({already} already in "
        f"{store.path}) on {where}",
        file=stream,
    )
    batches = _batches(missing, workers, batch_size)
    prog = Progress(len(missing), label, stream)
    source = _dask(cfg, batches, scheduler) if scheduler else _local(cfg, batches, workers)
    computed = 0
    try:
        for records in source:
            store.add(records)
            computed += len(records)
            prog.update(len(records))
            if on_batch:
                on_batch(records)
    except KeyboardInterrupt:
        print(
            f"\n{label}: interrupted; {already + computed} of {len(jobs)} runs are stored in "
            f"{store.path}; run the same command again to resume",
            file=stream,
        )
        raise
    return computed, already
