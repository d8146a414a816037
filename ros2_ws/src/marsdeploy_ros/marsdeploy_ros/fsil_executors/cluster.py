"""A suite's scenarios on a Dask cluster (``mars-deploy fsil --scheduler ADDRESS``).

The scheduler is the one ``grid --scheduler`` uses (``sim_core.robustness.runner``). The suite
is cut into tasks of consecutive scenarios (:func:`chunk_size`); each task runs on a worker as
one job of the node graph (``fsil_executors.graph``) on a ROS domain the worker leases on its
own machine, DDS on loopback there, in a scratch folder of its own. A worker needs marsdeploy
installed (and any flight software module the suite names importable, from its working
directory or its path); it is given each scenario's resolved configuration as text, so it
shares no file with the client.

What comes back: while the task runs, each scenario's start and, as soon as it is in, its
verdict and outcome (a ``distributed.Queue`` per task, so the suite's ``--maxfail`` and progress
see them at once); when it ends, the job's errors, each scenario's node logs and its recording
(the task's result). The client writes them where the local graph would have (the entries'
files, ``logs/`` beside each configuration), so the judging, the JUnit and the report are the
suite's own.

A worker that dies (its process killed, its machine gone) takes its task with it: the scenarios
that had given their verdict keep it (their recordings and logs were on the worker: gone), and
the rest go to a new task. The scenario under way runs again first: a worker may die for reasons
of its own, and the last start the client heard of may be a scenario that had ended a moment
before (its verdict still on the way, every POLL_S); a scenario under which a worker dies twice
is that scenario's ``node_died`` error. Dask runs a task again after its worker died; a task
that finds it already ran once (``distributed.Event``) returns at once.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import threading
import time
from pathlib import Path

from sim_core.interface import names as N

from . import Executor, Job, completed, read_json, scenario_logs
from .graph import GraphExecutor

CHUNK_MAX = 25  # scenarios a task at most: a graph's start-up (1-2 s) shared by that many
TASKS_PER_SLOT = 2  # tasks per worker thread at least, so that a slow task does not hold all
POLL_S = 0.05  # s between two looks at a task's messages (on the client and on the worker)
ATTEMPTS_MAX = 3  # tasks of one job whose worker died before any scenario started: then errors
DEATHS_MAX = 2  # workers that died under one scenario before it is their cause (node_died)


def local_cluster(n_workers: int = 2):
    """A Dask cluster on this machine for a suite: ``n_workers`` worker processes of one
    thread each (a graph is four processes of its own), everything on loopback, no dashboard
    (``distributed.LocalCluster``; its ``scheduler_address`` is what ``--scheduler`` takes)."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    )


def chunk_size(n_scenarios: int, slots: int) -> int:
    """Scenarios per task: TASKS_PER_SLOT tasks per worker thread, at most CHUNK_MAX each."""
    return max(1, min(CHUNK_MAX, math.ceil(n_scenarios / (TASKS_PER_SLOT * max(1, slots)))))


class ClusterExecutor(Executor):
    """The suite's scenarios as tasks of the Dask scheduler ``client`` is connected to, each
    task a node graph on its worker (``rtf``, ``sequencer_cmd``, ``dds_profile``, ``extra``: as
    for ``GraphExecutor``). ``chunk``: scenarios per task (None: :func:`chunk_size`)."""

    kind = "cluster"
    # each task is a node graph: its check that every node ran the scenario's configuration
    not_its_config = GraphExecutor.not_its_config
    config_error = GraphExecutor.config_error

    def __init__(
        self,
        client,
        *,
        chunk: int | None = None,
        rtf: float = 0.0,
        sequencer_cmd: list[str] | None = None,
        dds_profile: str | None = None,
        extra: dict | None = None,
    ):
        self.client, self.chunk = client, chunk
        self.options = {
            "rtf": rtf,
            "sequencer_cmd": sequencer_cmd,
            "dds_profile": dds_profile,
            "extra": extra,
        }

    def plan(self, entries: list[dict], work: Path) -> list[Job]:
        from ..processes import new_run_id

        slots = sum(self.client.nthreads().values())
        size = self.chunk or chunk_size(len(entries), slots)
        return [
            Job(k, entries[i : i + size], work / f"task{k}", None, new_run_id())
            for k, i in enumerate(range(0, len(entries), size))
        ]

    def close(self) -> None:
        self.client.close()

    def run_job(self, job: Job, stop: threading.Event) -> None:
        """Submit the job's scenarios as a task; after a worker's death, the rest as another."""
        from distributed import Event, Queue

        job.work.mkdir(parents=True, exist_ok=True)
        remaining = list(job.entries)
        deaths_before_start = 0
        deaths_under: dict[str, int] = {}  # scenario id -> workers that died while it ran
        while remaining and not stop.is_set():
            token = f"marsdeploy-fsil-{job.run_id}-{job.restarts}"
            payload = [{**e, "config_text": Path(e["config_file"]).read_text()} for e in remaining]
            queue = Queue(token, client=self.client)
            fut = self.client.submit(
                run_task, payload, token, job.run_id, self.options, key=token, pure=False
            )
            by_id = {e["id"]: e for e in remaining}
            started: list[str] = []
            try:
                while not fut.done():
                    self._drain(queue, job, by_id, started)
                    if stop.is_set():
                        Event(f"{token}-stop", client=self.client).set()
                        break
                    time.sleep(POLL_S)
                if stop.is_set():
                    _wait_quietly(fut, 30.0)  # the task stops its graph, then returns
                    self._drain(queue, job, by_id, started)
                    return
                error = fut.exception()
                result = None if error is not None else fut.result()
                self._drain(queue, job, by_id, started)
            finally:
                fut.release()
            if result is not None and not result.get("rerun"):
                self._take(job, result, by_id)
                return
            # the worker died during the task (or Dask reran it after the death)
            job.restarts += 1
            pending = [e for e in remaining if read_json(e["outcome_file"]) is None]
            current = next((e for e in pending if e["id"] in started), None)
            if current is None:
                deaths_before_start += 1
                if deaths_before_start < ATTEMPTS_MAX:
                    remaining = pending
                    continue
                current = pending[0]
            else:
                deaths_under[current["id"]] = deaths_under.get(current["id"], 0) + 1
                if deaths_under[current["id"]] < DEATHS_MAX:
                    remaining = pending  # the one under way again, then the rest
                    continue
            why = f" ({type(error).__name__}: {error})" if error is not None else ""
            job.reports[current["id"]] = {
                "error": N.run_error(
                    N.NODE_DIED, f"the Dask worker running the scenario died{why}"
                ),
                "time": 0.0,
                "logs": {},
            }
            remaining = pending[pending.index(current) + 1 :]

    def _drain(self, queue, job: Job, by_id: dict, started: list[str]) -> None:
        """Write each verdict and outcome the task has sent (an error's as the job's report,
        until the task's own comes with its logs); note each scenario's start."""
        n = queue.qsize()
        for msg in queue.get(batch=n) if n else []:
            e = by_id.get(msg.get("id"))
            if e is None:
                continue
            if msg["kind"] == "started":
                started.append(e["id"])
            elif msg["kind"] == "done":
                if msg.get("verdict") is not None:
                    Path(e["verdict_file"]).write_text(msg["verdict"])
                Path(e["outcome_file"]).write_text(msg["outcome"])
                outcome = json.loads(msg["outcome"])
                if outcome.get("error") is not None:
                    took = (outcome.get("ended_wall") or 0) - (outcome.get("started_wall") or 0)
                    job.reports[e["id"]] = {
                        "error": outcome["error"],
                        "time": max(0.0, took),
                        "logs": {},
                    }

    def _take(self, job: Job, result: dict, by_id: dict) -> None:
        """The task's result where the local graph leaves it (the verdicts and outcomes came
        through the queue): recordings, logs, errors."""
        job.domain = result["domain"]
        job.startup += result["startup"]
        job.restarts += result["restarts"]
        for name, text in result["job_logs"].items():
            (job.work / name).write_text(text)
        for sid, files in result["scenarios"].items():
            e = by_id[sid]
            if files.get("recording") is not None and e["record"]:
                Path(e["record"]).write_bytes(files["recording"])
            logs = scenario_logs(e)
            logs.mkdir(parents=True, exist_ok=True)
            for node, text in files["logs"].items():
                (logs / f"{node}.log").write_text(text)
        for sid, report in result["reports"].items():
            local = {n: str(job.work / Path(p).name) for n, p in report["logs"].items()}
            job.reports[sid] = {**report, "logs": local}

    def finish(self, job: Job) -> None:
        """Nothing to split: each scenario's logs came split from its worker."""
        return None


def _wait_quietly(fut, timeout: float) -> None:
    try:
        fut.result(timeout=timeout)
    except Exception:  # stopped, cancelled or lost: what it sent is what there is
        pass


# ---- on the worker ---------------------------------------------------------------------------
def run_task(payload: list[dict], token: str, run_id: str, options: dict) -> dict:
    """Run ``payload``'s scenarios as one graph job on this worker (a domain of its own, a
    scratch folder removed after); ``{"rerun": True}`` when this task already ran once (its
    worker died: the client decides what comes next)."""
    from distributed import Event, Queue

    from sim_core.interface.dds import lease_domain

    attempted = Event(f"{token}-attempted")
    if attempted.is_set():
        return {"rerun": True}
    attempted.set()
    queue, stop_event = Queue(token), Event(f"{token}-stop")
    scratch = Path(tempfile.mkdtemp(prefix="marsdeploy-fsil-task-"))
    try:
        entries = _local_entries(payload, scratch)
        lease = lease_domain(None, False)  # a free one: not the worker's ROS_DOMAIN_ID, if any
        job = Job(0, entries, scratch / "job", lease.domain, run_id)
        stop, done = threading.Event(), threading.Event()
        watcher = threading.Thread(
            target=_report_progress, args=(job, queue, stop_event, stop, done), daemon=True
        )
        watcher.start()
        executor = GraphExecutor(1, **options)
        try:
            executor.run_job(job, stop)
        finally:
            done.set()
            watcher.join()
            lease.release()
        executor.finish(job)
        return {
            "domain": job.domain,
            "startup": job.startup,
            "restarts": job.restarts,
            "reports": job.reports,
            "job_logs": {p.name: p.read_text(errors="replace") for p in job.work.glob("*.log")},
            "scenarios": {e["id"]: _files(e) for e in entries},
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _local_entries(payload: list[dict], scratch: Path) -> list[dict]:
    """The entries with every file in ``scratch`` (each configuration written from its text)."""
    out = []
    for i, e in enumerate(payload):
        d = scratch / "scenarios" / f"{i:03d}"
        d.mkdir(parents=True)
        (d / "config.yaml").write_text(e["config_text"])
        local = {k: v for k, v in e.items() if k != "config_text"}
        local.update(
            config_file=str(d / "config.yaml"),
            record=str(d / "recording.mcap") if e["record"] else "",
            verdict_file=str(d / "verdict.json"),
            outcome_file=str(d / "outcome.json"),
            trace_file=str(d / "trace.npz"),
        )
        out.append(local)
    return out


def _files(e: dict) -> dict:
    """What a scenario left on the worker besides its verdict and outcome (sent as they came,
    :func:`_report_progress`): its recording (bytes) and node logs."""
    rec = Path(e["record"]) if e["record"] else None
    logs = scenario_logs(e)
    return {
        "recording": rec.read_bytes() if rec is not None and rec.exists() else None,
        "logs": {p.stem: p.read_text(errors="replace") for p in logs.glob("*.log")},
    }


def _text(path: str) -> str | None:
    p = Path(path)
    return p.read_text() if p.exists() else None


def _report_progress(job: Job, queue, stop_event, stop: threading.Event, done) -> None:
    """Until ``done``: send each scenario's start and, once it is in, its verdict and outcome
    (a scenario the job ended as an error: that error as its outcome), and pass the client's
    stop (``stop_event``) on to the job (``stop``)."""
    sent_start, sent_done = set(), set()
    while True:
        finished = done.is_set()
        if stop_event.is_set():
            stop.set()
        for e in job.entries:
            sid = e["id"]
            if sid in sent_done:
                continue
            report = job.reports.get(sid)
            if report is None:
                outcome = read_json(e["outcome_file"])
            else:
                outcome = {
                    "error": report["error"],
                    "started_wall": 0.0,
                    "ended_wall": report["time"],
                }
            if sid not in sent_start:
                queue.put({"kind": "started", "id": sid})
                sent_start.add(sid)
            if outcome is None or (outcome.get("error") is None and not completed(e)):
                break  # under way (or its verdict being written): those after it have not started
            verdict = _text(e["verdict_file"]) if report is None else None
            queue.put(
                {"kind": "done", "id": sid, "verdict": verdict, "outcome": json.dumps(outcome)}
            )
            sent_done.add(sid)
        if finished:
            return
        time.sleep(POLL_S)
