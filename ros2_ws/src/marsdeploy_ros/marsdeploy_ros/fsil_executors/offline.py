"""The offline loop as a suite's executor (``mars-deploy fsil --offline``).

Each job is one worker process (``python -m marsdeploy_ros.fsil_executors.offline SUITE.json RUN_ID``)
that runs its scenarios one after another through ``sim_core.simulation.simulate``, the loop of
``simulate --scenario``: the same configuration, sequencer, sensors, faults and evaluation as the
graph, without DDS, so a suite is checked in seconds. For each scenario the worker writes the
verdict (the evaluation with the keys of the monitor's verdict: ``status``, ``margins``,
``lock_time``, ``release_time``, ``t_end``, ...; ``config.hash`` the configuration it ran), the
outcome and, when the scenario is recorded, the MCAP ``simulate --mcap`` writes (the messages a
graph run publishes, ``sim_core.recording.simulation_messages``), from which the events and
signals are read as from a graph's recording. A flight software that raised or gave no answer
ends its scenario as that error (exit code 3) and a new worker takes the rest; a worker that
died is its scenario's ``node_died``.

``--jobs N`` runs N workers side by side, the scenarios dealt out round-robin. No ROS domain is
used; a flight software in its own process (``--sequencer-cmd``) needs the graph.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from pathlib import Path

from ..processes import SCENARIO_ERROR_EXIT, Graph, new_run_id
from . import Executor, Job, dealt, supervise

WORKER = "offline"  # the worker's name: its log (offline.log) and its errors' "node"
MODULE = "marsdeploy_ros.fsil_executors.offline"


class OfflineExecutor(Executor):
    """``jobs`` offline worker processes side by side."""

    kind = "offline"
    not_its_config = "the offline worker did not run"

    def __init__(self, jobs: int = 1):
        self.jobs = jobs

    def plan(self, entries: list[dict], work: Path) -> list[Job]:
        return [
            Job(j, mine, work / f"job{j}", None, new_run_id())
            for j, mine in enumerate(dealt(entries, self.jobs))
        ]

    def run_job(self, job: Job, stop: threading.Event) -> None:
        def start(remaining: list[dict], suite_file: Path, attempt: int):
            return _Worker(job, suite_file, attempt)

        supervise(job, start, stop, lead=WORKER, normal_exit=SCENARIO_ERROR_EXIT)

    def trace(self, entry: dict):
        """The Trace the worker saved (it writes no recording unless one was asked for)."""
        from sim_core.trace import load_trace

        if Path(entry["trace_file"]).exists():
            return load_trace(entry["trace_file"]), None
        return None, "the offline worker left no trace of the run"


class _Worker(Graph):
    """The worker process, supervised as a one-node graph (its log, its death, its stop)."""

    def __init__(self, job: Job, suite_file: Path, attempt: int):
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        cmd = [sys.executable, "-m", MODULE, str(suite_file), job.run_id]
        suffix = f".{attempt}" if attempt else ""
        super().__init__({}, suite_file, env, job.work, (WORKER,), {WORKER: cmd}, suffix)

    def died_text(self, name: str, what: str) -> str:
        return f"the offline worker died ({what})"


# ---- the worker process ------------------------------------------------------------------------
def verdict_of(result, name: str, run_id: str, config_hash: str) -> dict:
    """A run's verdict with the keys of the monitor's (``marsdeploy_ros.monitor_node``): the
    evaluation, the end time (s), each wing's release time (s; None: never), the number of
    samples the evaluation read, the scenario, the run id and the configuration it ran."""
    from sim_core.interface import contract as C

    d = result.evaluation.to_dict()
    d.update(
        {
            "t_end": result.t_end,
            "samples": len(result.t),
            "release_time": result.release_times(),
            "F": result.config.deployment.F,
            "wall_time": result.wall_time,
            "config": {"hash": config_hash},
            "scenario": name,
            C.RUN_KEY: run_id,
        }
    )
    return d


def run_scenario(entry: dict, run_id: str) -> dict | None:
    """Run one entry offline: its verdict (and recording) written, its outcome written; the
    error it ended as (None: it gave its verdict)."""
    from sim_core.config import config_hash, load_config
    from sim_core.fileio import atomic_write_text
    from sim_core.sequencers import SequencerError, answer_limit
    from sim_core.simulation import simulate

    started = time.time()
    error = None
    result = None
    keep = bool(entry["record"]) and entry["keep_recording"]
    try:
        cfg = load_config(entry["config_file"])
        with answer_limit(float(entry["timeout"])):  # as simulate --scenario
            result = simulate(cfg, record_sensors=keep or entry["needs_trace"])
    except SequencerError as exc:
        error = exc.to_dict()
    if result is not None:
        if keep:
            from sim_core.recording import write_mcap

            write_mcap(result, entry["record"])
        if entry["needs_trace"]:  # the trace itself, not a recording to read it back from
            from sim_core.recording import simulation_messages
            from sim_core.trace import save_trace, trace_from_messages

            save_trace(trace_from_messages(simulation_messages(result)), entry["trace_file"])
        verdict = verdict_of(result, entry["id"], run_id, config_hash(cfg))
        atomic_write_text(entry["verdict_file"], json.dumps(verdict) + "\n")  # as the monitor
    outcome = {
        "scenario": entry["id"],
        "started_wall": started,
        "ended_wall": time.time(),
        "t_end": None if result is None else result.t_end,
        "error": error,
    }
    atomic_write_text(entry["outcome_file"], json.dumps(outcome) + "\n")
    return error


def main(argv: list[str] | None = None) -> int:
    """``SUITE.json RUN_ID``: run the scenarios of a suite file (``{"scenarios": [entry, ...]}``)
    in order, each verdict with the job's run id; exit 0
    when all gave a verdict, 3 at the first that ended as an error, 128 + N on signal N."""
    from sim_core.interface.names import SCENARIO_LOG_MARK
    from sim_core.interrupts import Interrupted, exit_code_of, interrupt_on_signals

    args = sys.argv[1:] if argv is None else argv
    scenarios = json.loads(Path(args[0]).read_text())["scenarios"]
    run_id = args[1] if len(args) > 1 else new_run_id()
    try:
        with interrupt_on_signals():
            for entry in scenarios:
                print(f"{SCENARIO_LOG_MARK}{entry['id']}", flush=True)
                error = run_scenario(entry, run_id)
                if error is not None:
                    print(f"scenario {entry['id']}: {error.get('text')}", flush=True)
                    return SCENARIO_ERROR_EXIT
                print(f"scenario {entry['id']}: verdict written", flush=True)
    except Interrupted as exc:
        return exit_code_of(exc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
