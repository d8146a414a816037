"""The ways a suite's scenarios run: one interface, one module per way.

``mars-deploy fsil`` resolves, selects and judges a suite the same whatever runs it
(``marsdeploy_ros.fsil``); an :class:`Executor` only runs the scenarios. It is given the
suite's *entries* (one dict per scenario: ``id``, ``config_file`` (the resolved configuration),
``record`` (the MCAP to write, '' none), ``keep_recording`` (False: ``record`` is only there to
check the expectations on events and signals, which ``needs_trace`` says the scenario has; an
executor may instead leave the run's Trace in ``trace_file``), ``verdict_file``,
``outcome_file``, ``timeout`` (s), ``seed``, ``sequencer``) and leaves, for each scenario that ran, its verdict in
``verdict_file`` (JSON: the monitor's verdict, or the offline evaluation with the same keys) and
its outcome in ``outcome_file`` (JSON: ``started_wall`` and ``ended_wall``, epoch s, and the
``error`` a scenario that gave no verdict ended with); a scenario whose runner died, hung or
overran has its error in ``Job.reports`` instead. Each scenario's node logs go to ``logs/``
beside its ``config_file``.

The executors:

* :mod:`.graph`: the ROS 2 node graph, one graph per job on a domain of its own (the default);
* :mod:`.offline`: the offline loop of ``simulate --scenario`` (``fsil --offline``), one worker
  process per job.

A fourth (a hardware link, say) is one module more: a subclass of :class:`Executor` that deals
the entries into jobs (:meth:`Executor.plan`) and runs a job (:meth:`Executor.run_job`), most
simply by starting its runner in :func:`supervise`, which restarts it after a scenario that
ended as an error and names a death, a hang or an overrun.
"""

from __future__ import annotations

import abc
import dataclasses
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Protocol

from sim_core.interface import names as N

if TYPE_CHECKING:
    from sim_core.trace import Trace

__all__ = [
    "WATCHDOG_GRACE_S",
    "Executor",
    "Job",
    "completed",
    "dealt",
    "read_json",
    "scenario_logs",
    "split_logs",
    "supervise",
]

WATCHDOG_GRACE_S = 15.0  # s past a scenario's timeout before its whole runner is stopped


def dealt(entries: list[dict], jobs: int) -> list[list[dict]]:
    """``entries`` dealt round-robin to ``jobs`` jobs side by side (fewer when there are fewer
    entries; at least one)."""
    n = max(1, min(jobs, len(entries)))
    return [entries[j::n] for j in range(n)]


def read_json(path: str | Path) -> dict | None:
    """The JSON object in ``path``; None when there is no such file."""
    p = Path(path)
    return json.loads(p.read_text()) if p.exists() else None


@dataclasses.dataclass
class Job:
    """One runner's share of a suite: its scenarios (entries), its work folder, its ROS domain
    (None: it uses none) and run id."""

    index: int
    entries: list[dict]
    work: Path
    domain: int | None
    run_id: str
    reports: dict = dataclasses.field(default_factory=dict)  # entry id -> {"error", "time", "logs"}
    startup: float = 0.0  # s of wall time the runners took to start (each restart counted)
    restarts: int = 0


class Executor(abc.ABC):
    """A way to run a suite's scenarios (module docstring: what it is given and leaves)."""

    kind: ClassVar[str]  # how the scenarios ran: each result's and JUnit testcase's "executor"
    # the start of the message for a scenario run on another configuration ("... scenario 'x''s
    # configuration HASH (detail)")
    not_its_config: ClassVar[str] = "the runner did not run"

    @abc.abstractmethod
    def plan(self, entries: list[dict], work: Path) -> list[Job]:
        """Deal ``entries`` (suite order) into jobs that run side by side, each in a folder of
        its own under ``work``; what this takes (domains) :meth:`close` gives back."""

    @abc.abstractmethod
    def run_job(self, job: Job, stop: threading.Event) -> None:
        """Run a job's scenarios in order, until done or ``stop`` is set (then at once)."""

    def finish(self, job: Job) -> None:
        """After every job ended: each scenario's part of the job's logs in its own folder."""
        split_logs(job)

    def close(self) -> None:
        """Give back what :meth:`plan` took (called once, whatever happened)."""
        return None

    def trace(self, entry: dict) -> tuple[Trace | None, str | None]:
        """(the run's Trace, None) for an expectation on events and signals, or (None, why
        there is none): by default read from the scenario's recording."""
        from sim_core.trace import recording_trace

        path = entry["record"]
        return recording_trace(path) if path else (None, "the scenario was not recorded")

    def config_error(self, verdict: dict, expected_hash: str) -> str | None:
        """What shows that a scenario did not run its configuration ``expected_hash`` (None:
        it did); each executor reads the proof its runner writes into the verdict."""
        ran = (verdict.get("config") or {}).get("hash")
        return None if ran == expected_hash else f"the run's configuration is {ran}"


# ---- one runner after another, each restarted after a scenario that ended as an error ---------
class Runner(Protocol):
    """What :func:`supervise` needs of a started runner (``processes.Graph`` is one): its
    processes (``procs``, the one named ``lead`` ends the job), their start (monotonic s),
    the death of one, the tail of a log, every process stopped."""

    procs: dict
    started: float
    died: dict | None
    logs: dict

    def failed(self) -> dict[str, int]: ...
    def death(self, name: str) -> dict: ...
    def tail(self, name: str, n: int) -> str: ...
    def stop_all(self) -> None: ...


def supervise(
    job: Job,
    start: Callable[[list[dict], Path, int], Runner],
    stop: threading.Event,
    *,
    lead: str,
    normal_exit: int,
    stacks_of: Callable[[Runner], str] | None = None,
) -> None:
    """Run a job's scenarios: ``start(remaining, suite_file, attempt)`` starts a runner on the
    entries written to ``suite_file``; its process ``lead`` ends when they are done or one ended
    as an error (exit code ``normal_exit`` then, its outcome file saying why). The scenario under
    way when the runner ended, died or overran its timeout by WATCHDOG_GRACE_S gets that error
    in ``job.reports`` (a flight software that gave no answer: with the stacks
    ``stacks_of(runner)`` takes before the runner is stopped, and where it was stuck), and a new
    runner takes the scenarios after it. Returns when every scenario is done or ``stop`` is
    set."""
    job.work.mkdir(parents=True, exist_ok=True)
    remaining = list(job.entries)
    while remaining and not stop.is_set():
        attempt = job.restarts
        suite_file = job.work / (f"suite.{attempt}.json" if attempt else "suite.json")
        suite_file.write_text(json.dumps({"scenarios": remaining}, indent=1))
        runner = start(remaining, suite_file, attempt)
        watchdog = None
        stacks = ""
        try:
            watchdog = _watch(runner, lead, remaining, stop)
            if stacks_of is not None and _hung(remaining):
                stacks = stacks_of(runner)
        finally:
            runner.stop_all()
        job.startup += _startup(runner, remaining)
        pending = [e for e in remaining if not completed(e)]
        if not pending or stop.is_set():
            break
        current = pending[0]
        outcome = read_json(current["outcome_file"]) or {}
        error = outcome.get("error")
        t_start = _scenario_start(runner, remaining, current)
        if error is None:
            dead = [
                n for n, c in (runner.died or {}).items() if not (n == lead and c == normal_exit)
            ]
            if dead:
                error = runner.death(dead[0])
            elif watchdog is not None:
                error = watchdog
            else:
                error = N.run_error(
                    N.NODE_DIED,
                    f"the {lead} ended before the scenario's verdict",
                    log=runner.tail(lead, 30),
                )
        if stacks and error.get("kind") in (N.NO_ANSWER, N.TIMEOUT):
            error = _with_stacks(error, stacks)
        ended = outcome.get("ended_wall") or time.time()
        job.reports[current["id"]] = {
            "error": error,
            "time": max(0.0, ended - (outcome.get("started_wall") or t_start)),
            "logs": {n: str(p) for n, p in runner.logs.items()},
        }
        remaining = remaining[remaining.index(current) + 1 :]
        job.restarts += 1


def _hung(entries: list[dict]) -> bool:
    """The scenario under way ended with no answer of the flight software (or its time out)."""
    current = next((e for e in entries if not completed(e)), None)
    outcome = read_json(current["outcome_file"]) if current else None
    return ((outcome or {}).get("error") or {}).get("kind") in (N.NO_ANSWER, N.TIMEOUT)


def _with_stacks(error: dict, stacks: str) -> dict:
    """A hang's error with the flight software's stacks (JUnit's <error> text, the report) and
    where the user's code was stuck (its message)."""
    from ..processes import stuck_at

    where = stuck_at(stacks)
    text = error.get("text", "") + (f"; the flight software was at {where}" if where else "")
    return {**error, "text": text, "where": where, "stacks": stacks.strip()}


def completed(e: dict) -> bool:
    """A scenario that gave its verdict (and whose outcome was written without error)."""
    o = read_json(e["outcome_file"])
    return o is not None and o.get("error") is None and Path(e["verdict_file"]).exists()


def _scenario_start(runner: Runner, entries: list[dict], current: dict) -> float:
    """Wall time (epoch s) at which ``current`` began: the previous scenario's end, or the
    runner's start."""
    i = entries.index(current)
    prev = read_json(entries[i - 1]["outcome_file"]) if i else None
    if prev and prev.get("ended_wall"):
        return prev["ended_wall"]
    return time.time() - (time.monotonic() - runner.started)


def _startup(runner: Runner, entries: list[dict]) -> float:
    """s from the runner's start to its first scenario's start (0 if none started)."""
    o = read_json(entries[0]["outcome_file"]) if entries else None
    if not o or not o.get("started_wall"):
        return 0.0
    t0 = time.time() - (time.monotonic() - runner.started)
    return max(0.0, o["started_wall"] - t0)


def _watch(runner: Runner, lead: str, entries: list[dict], stop: threading.Event) -> dict | None:
    """Wait until the ``lead`` process ends, another dies, ``stop`` is set, or the scenario
    under way overruns its timeout by WATCHDOG_GRACE_S (then its error, names.TIMEOUT)."""
    while not stop.is_set():
        if runner.procs[lead].poll() is not None or runner.failed():
            return None
        current = next((e for e in entries if read_json(e["outcome_file"]) is None), None)
        if current is None:
            return None
        t0 = _scenario_start(runner, entries, current)
        if time.time() - t0 > current["timeout"] + WATCHDOG_GRACE_S:
            return N.run_error(
                N.TIMEOUT,
                f"no verdict within the scenario's {current['timeout']:g} s (its {lead} did not "
                f"end it itself within {WATCHDOG_GRACE_S:g} s more: stopped)",
                log=runner.tail(lead, 30),
            )
        time.sleep(0.05)
    return None


# ---- each scenario's own logs ------------------------------------------------------------------
def scenario_logs(e: dict) -> Path:
    """The folder of a scenario's own node logs (beside its config.yaml)."""
    return Path(e["config_file"]).parent / "logs"


# The most of one node's output kept per scenario: its first and last halves (a flight software
# that prints at every sample writes megabytes; what matters is how it began and how it ended)
SCENARIO_LOG_MAX_BYTES = 1 << 20


def capped(text: str, limit: int = SCENARIO_LOG_MAX_BYTES) -> str:
    """``text`` within ``limit`` bytes: its first and last halves, with how much was left out."""
    data = text.encode()
    if len(data) <= limit:
        return text
    half = limit // 2
    head = data[:half].decode(errors="ignore")
    tail = data[-half:].decode(errors="ignore")
    cut = len(data) - len(head.encode()) - len(tail.encode())
    return f"{head}\n[... {cut} bytes of this scenario's output left out ...]\n{tail}"


def split_logs(job: Job) -> None:
    """Each scenario's part of the job's process logs, in its own folder (``logs/<node>.log``
    beside its config.yaml): every runner marks the start of a scenario in its log
    (``sim_core.interface.names.SCENARIO_LOG_MARK``), so the lines from one mark to the next are
    that scenario's, each part at most SCENARIO_LOG_MAX_BYTES. The job's own logs then keep
    their start-up before the first mark alone (each scenario's output is kept once). A runner
    restarted after an error adds its logs (``<node>.N.log``) after the earlier ones."""
    from sim_core.interface.names import SCENARIO_LOG_MARK

    by_id = {e["id"]: e for e in job.entries}
    parts: dict[tuple[str, str], list[str]] = {}

    def attempt(p: Path) -> int:
        mid = p.name.split(".")[1:-1]
        return int(mid[0]) if mid and mid[0].isdigit() else 0

    for log in sorted(job.work.glob("*.log"), key=lambda p: (attempt(p), p.name)):
        node = log.name.split(".")[0]
        current = None
        startup: list[str] = []
        ran: list[str] = []  # the scenarios this log holds a part of
        for line in log.read_text(errors="replace").splitlines(keepends=True):
            if SCENARIO_LOG_MARK in line:
                sid = line.split(SCENARIO_LOG_MARK, 1)[1].strip()
                current = sid if sid in by_id else current
                if current is not None and current not in ran:
                    ran.append(current)
            if current is not None:
                parts.setdefault((current, node), []).append(line)
            else:
                startup.append(line)
        if ran:
            note = f"[the scenarios' output is in their own logs: {', '.join(ran)}]\n"
            log.write_text(capped("".join(startup)) + note)
    for (sid, node), lines in parts.items():
        d = scenario_logs(by_id[sid])
        d.mkdir(parents=True, exist_ok=True)
        (d / f"{node}.log").write_text(capped("".join(lines)))
