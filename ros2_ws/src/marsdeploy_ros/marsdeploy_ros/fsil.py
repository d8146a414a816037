"""``mars-deploy fsil SUITE.yaml``: a suite of scenarios through the real node graph.

The graph starts once per suite (per job): the four node processes stay alive and the simulator
conducts the suite over the protocol topics of ``sim_core.interface.contract`` (SCENARIO,
NODE_CONFIG with the scenario id, VERDICT with the scenario id, RECORDER_STATUS, NODE_ERROR):
each scenario resets every node, the simulator runs it from t = 0 when all are ready, the monitor
publishes its verdict (and writes it to the scenario's verdict file), the recorder closes that
scenario's MCAP. ``--jobs N`` runs N such graphs in parallel, each on a ROS domain of its own,
the scenarios dealt out round-robin.

A scenario either gives a verdict, judged against what it expects, or ends as an error (the
flight software raised or gave no answer, a node died, its time ran out, another run
interfered: ``names.ERROR_KINDS``): the graph (or the external flight software) is then
restarted and the next scenario runs as if nothing had happened. Each scenario's wall time,
start-up included, is bounded by its ``timeout:`` (else ``--timeout``).

Exit codes: 0 every scenario met its expected verdict; 1 one did not or ended as an error; 2 bad
input, before anything starts; 128 + the signal number when interrupted (every process stopped,
the JUnit report written with the scenarios that did not run).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import re
import shlex
import socket
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from sim_core.config import add_layer_args
from sim_core.expectations import miss_line
from sim_core.scenario import (
    SUITE_SEPARATOR,
    load_scenario,
    load_suite,
    reason_text,
    run_config,
    select,
)

from .fsil_executors import Executor, read_json, scenario_logs
from .fsil_executors.cluster import CHUNK_MAX
from .outcomes import ERROR, MET, NO_OFFLINE, NOT_MET, NOT_RUN

__all__ = ["judge", "junit_xml", "load_scenario", "load_suite", "run_suite"]


# ---- outcome of one scenario -----------------------------------------------------------------
def judge(expect, verdict: dict | None, error: str | None, trace=None) -> tuple[bool, str, list]:
    """(met, message, misses): whether the verdict (and, for an expectation on events and
    signals, the run's ``trace``) meets the scenario's Expectation, why not, and each unmet
    expectation (``sim_core.expectations.Miss``)."""
    if verdict is None:
        return False, error or "no verdict", []
    if error:
        return False, error, []
    misses = expect.misses(verdict, trace)
    if misses:
        return False, "; ".join(str(m) for m in misses), misses
    why = reason_text(verdict)
    return True, f"{verdict.get('status')}" + (f": {why}" if why else ""), []


def _counts(results: list[dict]) -> str:
    """The tests, failures, errors and skipped attributes of a JUnit element over ``results``."""
    c = {k: sum(1 for r in results if r["outcome"] == k) for k in (NOT_MET, ERROR, NOT_RUN)}
    return (
        f"tests={quoteattr(str(len(results)))} failures={quoteattr(str(c[NOT_MET]))}"
        f" errors={quoteattr(str(c[ERROR]))} skipped={quoteattr(str(c[NOT_RUN]))}"
    )


def junit_xml(
    suite_name: str,
    results: list[dict],
    wall: float,
    started: float | None = None,
    hostname: str | None = None,
    suite_of: dict[str, str] | None = None,
) -> str:
    """One ``testsuite`` per suite (``suite_of``: each result's suite name; without it, all of
    them in ``suite_name``) with one ``testcase`` per scenario: a ``failure`` (type "verdict")
    names the violated limit or the failure reason of a verdict that missed its expectation, an
    ``error`` (type the error's kind or exception) a scenario that gave no verdict, ``skipped``
    one that did not run. A testcase's time is its scenario's (announcement to verdict); a
    suite's is their sum, the root's the whole wall time with the graphs' start-up."""
    stamp = datetime.fromtimestamp(started if started is not None else time.time(), UTC)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<testsuites {_counts(results)} time={quoteattr(f'{wall:.3f}')}>",
    ]
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault((suite_of or {}).get(r["name"], suite_name), []).append(r)
    for name, rs in groups.items():
        total = sum(r.get("time", 0.0) for r in rs)
        lines.append(
            f"  <testsuite name={quoteattr(name)} {_counts(rs)} time={quoteattr(f'{total:.3f}')}"
            f" timestamp={quoteattr(stamp.isoformat(timespec='seconds'))}"
            f" hostname={quoteattr(hostname or socket.gethostname())}>"
        )
        lines += _testcases(name, rs)
        lines.append("  </testsuite>")
    lines += ["</testsuites>", ""]
    return "\n".join(lines)


def _testcases(suite_name: str, results: list[dict]) -> list[str]:
    """The ``testcase`` elements of one suite's results."""
    lines = []
    for r in results:
        v = r.get("verdict") or {}
        t = f"{r.get('time', 0.0):.3f}"
        attrs = (
            f"name={quoteattr(r['name'])} classname={quoteattr('fsil.' + suite_name)}"
            f" time={quoteattr(t)}"
        )
        out = json.dumps(
            {
                "outcome": r["outcome"],
                "status": v.get("status"),
                "failure_reason": v.get("failure_reason"),
                "margins": v.get("margins"),
                "lock_time": v.get("lock_time"),
                "release_time": v.get("release_time"),
                "misses": r.get("misses") or [],
                "error": r.get("error"),
                "recording": r.get("recording"),
                "logs": r.get("logs"),
            }
        )
        repro = r.get("repro") or {}
        out = (
            "".join(f"{k}: {repro[k] or NO_OFFLINE}\n" for k in ("offline", "graph") if k in repro)
            + out
        )
        lines.append(f"    <testcase {attrs}>")
        props = r.get("properties") or {}
        if props:
            lines.append("      <properties>")
            lines += [
                f"        <property name={quoteattr(k)} value={quoteattr(v)}/>"
                for k, v in props.items()
            ]
            lines.append("      </properties>")
        msg = quoteattr(r["message"])
        if r["outcome"] == NOT_MET:
            # each unmet expectation on a line of its own
            body = "\n".join(miss_line(m) for m in r.get("misses") or [])
            lines.append(
                f'      <failure message={msg} type="verdict">{escape(body or r["message"])}'
                "</failure>"
            )
        elif r["outcome"] == ERROR:
            e = r.get("error") or {}
            kind = quoteattr(e.get("type") or e.get("kind") or "error")
            body = e.get("stacks") or e.get("traceback") or e.get("log") or r["message"]
            lines.append(f"      <error message={msg} type={kind}>{escape(body)}</error>")
        elif r["outcome"] == NOT_RUN:
            lines.append(f"      <skipped message={msg}/>")
        lines.append(f"      <system-out>{escape(out)}</system-out>")
        lines.append("    </testcase>")
    return lines


# ---- running ----------------------------------------------------------------------------------
SAFE_NAME_CHARS = 80  # of a scenario's name in its folder's and recording's file names


def _safe(name: str) -> str:
    """A scenario's name as a file name: word characters, dots and dashes; a long one cut to
    SAFE_NAME_CHARS with a hash of the whole (file systems take 255 bytes)."""
    safe = re.sub(r"[^\w.-]+", "_", name).strip("_") or "scenario"
    if len(safe) > SAFE_NAME_CHARS:
        digest = hashlib.sha1(name.encode()).hexdigest()[:8]
        safe = f"{safe[:SAFE_NAME_CHARS]}-{digest}"
    return safe


@dataclasses.dataclass
class SuiteReport:
    """A suite's run: one result per scenario (suite order), the wall time (s), when it
    started (epoch s), the kept log directory (None: removed), each job's domain, run id,
    start-up time and restarts, and the interruption that ended it early (None: ran through)."""

    results: list[dict]
    wall: float
    started: float
    logs: str | None
    jobs: list[dict]
    interrupted: BaseException | None = None


def run_suite(
    scenarios,
    base_cfg,
    *,
    record_dir: str | None = None,
    jobs: int = 1,
    rtf: float = 0.0,
    sequencer_cmd: list[str] | None = None,
    domain_id: int | None = None,
    timeout: float = 120.0,
    log_dir: str | None = None,
    extra: dict | None = None,
    share_domain: bool = False,
    dds_profile: str | None = None,
    stop: threading.Event | None = None,
    maxfail: int | None = None,
    overrides: dict | None = None,
    executor: Executor | None = None,
    trace_all: bool = False,
) -> SuiteReport:
    """Run every scenario with ``executor`` (``marsdeploy_ros.fsil_executors``; default: the
    node graph in ``jobs`` graphs, each on its own domain, ``domain_id`` + job number when
    given, else free ones, with ``rtf``, ``sequencer_cmd``, ``share_domain``, ``dds_profile``
    and the node parameters ``extra``). ``stop`` ends every job early; so does an exception in
    the calling thread (a signal: every runner is stopped first, then the report says what ran,
    the rest NOT_RUN, and ``interrupted`` holds it), and ``maxfail`` scenarios that did not meet
    their expectation or ended as an error (those under way are stopped and, with the rest,
    NOT_RUN). ``trace_all``: every scenario's events and signals are kept (a report's plots),
    not only those of the scenarios whose expectations need them."""
    from sim_core.config import config_hash, resolved_yaml
    from sim_core.evaluation import limit_bounds
    from sim_core.fileio import atomic_write_text

    from .processes import RunDirectory

    if executor is None:
        from .fsil_executors.graph import GraphExecutor

        executor = GraphExecutor(
            jobs,
            rtf=rtf,
            sequencer_cmd=sequencer_cmd,
            domain_id=domain_id,
            share_domain=share_domain,
            dds_profile=dds_profile,
            extra=extra,
        )
    run_dir = RunDirectory(log_dir, "marsdeploy-fsil-")
    work = run_dir.path
    rec = Path(record_dir).resolve() if record_dir else None
    if rec:
        rec.mkdir(parents=True, exist_ok=True)
    # expectations on events and signals are checked on each scenario's recording: without
    # --record, it is written beside the scenario's logs
    traced = trace_all or any(sc.expect.needs_trace for sc in scenarios)
    entries, hashes = [], []
    for i, sc in enumerate(scenarios):
        # the scenario over the base, then the command line's --set (sim_core.scenario.run_config)
        cfg = run_config(sc, base=base_cfg, overrides=overrides)  # bad key: exit 2, named
        d = work / "scenarios" / f"{i:03d}-{_safe(sc.name)}"
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_text(d / "config.yaml", resolved_yaml(cfg))
        hashes.append(config_hash(cfg))
        for f in ("verdict.json", "outcome.json"):
            (d / f).unlink(missing_ok=True)
        entries.append(
            {
                "id": sc.name,
                "config_file": str(d / "config.yaml"),
                "record": (
                    str(rec / f"{i:03d}-{_safe(sc.name)}.mcap")
                    if rec
                    else str(d / "recording.mcap")
                    if traced
                    else ""
                ),
                "needs_trace": trace_all or sc.expect.needs_trace,
                "limits": limit_bounds(cfg.limits),  # margin -> (low, high), for a report
                "keep_recording": bool(rec),  # the user's (--record), not only for the trace
                "trace_file": str(d / "trace.npz"),  # where an executor may leave the trace
                "verdict_file": str(d / "verdict.json"),
                "outcome_file": str(d / "outcome.json"),
                "timeout": float(sc.timeout or timeout),
                "seed": cfg.sensors.seed,
                "sequencer": shlex.join(sequencer_cmd)
                if sequencer_cmd
                else cfg.flight_software.sequencer,
            }
        )
    stop = stop or threading.Event()
    try:
        job_list = executor.plan(entries, work)
        t0 = time.monotonic()
        started = time.time()
        failures: list[BaseException] = []
        judged: dict[str, tuple] = {}  # scenario -> its judgement, once its verdict is in

        def one(job) -> None:
            try:
                executor.run_job(job, stop)
            except BaseException as exc:  # reported after every job stopped
                failures.append(exc)
                stop.set()

        threads = [threading.Thread(target=one, args=(job,)) for job in job_list]
        for t in threads:
            t.start()
        interrupted, stop_reason = None, None
        results_of = _Results(scenarios, entries, hashes, job_list, executor, judged)
        try:
            while any(t.is_alive() for t in threads):
                for t in threads:
                    t.join(0.1)
                if maxfail and not stop.is_set():
                    so_far = results_of(False, None)
                    if sum(r["outcome"] in (NOT_MET, ERROR) for r in so_far) >= maxfail:
                        stop_reason = f"--maxfail {maxfail} reached"
                        stop.set()
        except BaseException as exc:  # a signal: stop every runner, then report what ran
            interrupted = exc
            stop.set()
            for t in threads:
                t.join()
        wall = time.monotonic() - t0
    finally:
        executor.close()
    if failures and interrupted is None:
        raise failures[0]
    for job in job_list:
        executor.finish(job)
    results = results_of(stop.is_set(), interrupted, stop_reason)
    kept = run_dir.finish(all(r["outcome"] == MET for r in results))
    for r in results:
        if kept is None:
            r["logs"] = None
            r["trace_file"] = None
            if not rec:  # the recording of an expectation on events went with the logs
                r["recording"] = None
    jobs_info = [
        {
            "job": job.index,
            "domain_id": job.domain,
            "run_id": job.run_id,
            "startup_s": job.startup,
            "restarts": job.restarts,
        }
        for job in job_list
    ]
    return SuiteReport(results, wall, started, kept, jobs_info, interrupted)


@dataclasses.dataclass
class _Results:
    """Each scenario's result (call it: ``stopped``, ``interrupted``, ``stop_reason``): its
    verdict judged (MET / NOT_MET), its error, or NOT_RUN (why: ``stop_reason``, else the
    interruption). ``judged`` keeps each judgement once made (a recording is read once however
    often the results are asked for)."""

    scenarios: list
    entries: list[dict]
    hashes: list[str]
    job_list: list
    executor: Executor
    judged: dict

    def __call__(self, stopped: bool, interrupted, stop_reason=None) -> list[dict]:
        judged = self.judged
        by_id = {e["id"]: (job, e) for job in self.job_list for e in job.entries}
        why_not = stop_reason or "the suite was interrupted" + (
            f" ({interrupted})" if interrupted and str(interrupted) else ""
        )
        results = []
        for i, sc in enumerate(self.scenarios):
            job, e = by_id[sc.name]
            verdict = read_json(e["verdict_file"])
            outcome = read_json(e["outcome_file"]) or {}
            report = job.reports.get(sc.name)
            logs = scenario_logs(e)
            base = {
                "name": sc.name,
                "executor": self.executor.kind,
                "expect": sc.expect.to_dict(),
                "misses": [],
                "verdict": None,
                "error": None,
                "status": None,
                "reason": None,
                "time": 0.0,
                "job": job.index,
                "domain_id": job.domain,
                "run_id": job.run_id,
                "recording": e["record"] if e["record"] and Path(e["record"]).exists() else None,
                "trace_file": e["trace_file"] if Path(e["trace_file"]).exists() else None,
                "limits": e["limits"],
                "logs": str(logs if logs.is_dir() else job.work),
                # what identifies the run (the JUnit testcase's <properties>)
                "properties": {
                    "executor": self.executor.kind,
                    "tags": ",".join(sc.tags),
                    "seed": str(e["seed"]),
                    "sequencer": e["sequencer"],
                    "config_hash": self.hashes[i],
                },
            }
            if report is not None:
                err = report["error"]
                base.update(outcome=ERROR, met=False, error=err, time=report["time"])
                base["message"] = f"error ({err.get('kind')}): {err.get('text')}"
            elif verdict is not None and outcome and outcome.get("error") is None:
                error = self.config_error(verdict, self.hashes[i], sc.name) or (
                    verdict.get("error") or {}
                ).get("text")
                if sc.name not in judged:
                    trace, why = self.executor.trace(e) if sc.expect.needs_trace else (None, None)
                    judged[sc.name] = (
                        (False, f"its events and signals could not be checked: {why}", [])
                        if why and not error
                        else judge(sc.expect, verdict, error, trace)
                    )
                met, message, misses = judged[sc.name]
                base.update(
                    outcome=MET if met else NOT_MET,
                    met=met,
                    message=message,
                    misses=[m.to_dict() for m in misses],
                    verdict=verdict,
                    status=verdict.get("status"),
                    reason=reason_text(verdict),
                    time=max(0.0, outcome["ended_wall"] - outcome["started_wall"]),
                )
                if verdict.get("error"):
                    base.update(outcome=ERROR, error=verdict["error"])
            else:
                base.update(
                    outcome=NOT_RUN,
                    met=False,
                    message=f"not run: {why_not}" if stopped else "not run",
                )
            results.append(base)
        return results

    def config_error(self, verdict: dict, expected: str, name: str) -> str | None:
        """The scenario ran its own configuration (the executor's check) and gave its verdict."""
        detail = self.executor.config_error(verdict, expected)
        if detail is not None:
            return (
                f"{self.executor.not_its_config} scenario '{name}''s configuration "
                f"{expected} ({detail})"
            )
        if verdict.get("scenario") != name:
            return f"the verdict is of scenario {verdict.get('scenario')!r}, not {name!r}"
        return None


# ---- --repeat: the same scenario, the same verdict ----------------------------------------------
REPEAT_MAX = 100  # repeats of each scenario; more than enough to show a rare race
# verdict fields that differ between identical runs by design: wall-clock time, the run's id, the
# scenario's (repeat's) name, the diagnostics published at a wall-clock rate
NOT_COMPARED = ("wall_time", "run", "scenario", "diagnostics_published")
# the order a nondeterminism's differences are named in: the events and their times first (a
# release that came at another time is the cause), then the verdict, then what follows from it
DIFFERENCE_ORDER = (
    "release_time",
    "lock_time",
    "t_end",
    "status",
    "failure_reason",
    "failure_cause",
    "lock_slack_s",
    "wing_end",
    "margins",
    "danger_reasons",
    "samples",
    "published",
    "extrema",
)


def _difference_rank(d: str) -> tuple[int, str]:
    top = re.split(r"[.\[:]", d, maxsplit=1)[0]
    n = len(DIFFERENCE_ORDER)
    return (DIFFERENCE_ORDER.index(top) if top in DIFFERENCE_ORDER else n, d)


def repeated(scenarios, n: int) -> tuple[list, dict[str, str]]:
    """Each scenario ``n`` times, named NAME[1] .. NAME[n] (``n`` 1: as they are), and each run's
    name -> its scenario's."""
    if n == 1:
        return list(scenarios), {sc.name: sc.name for sc in scenarios}
    runs = [
        dataclasses.replace(sc, name=f"{sc.name}[{k}]") for sc in scenarios for k in range(1, n + 1)
    ]
    return runs, {r.name: r.name.rpartition("[")[0] for r in runs}


def _differences(a, b, path: str = "") -> list[str]:
    """Where two verdict trees differ: 'path: a vs b' for each leaf (numbers compared exactly)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [
            d
            for k in sorted(set(a) | set(b), key=str)
            if not (not path and k in NOT_COMPARED)
            for d in _differences(a.get(k), b.get(k), f"{path}.{k}" if path else str(k))
        ]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in _differences(x, y, f"{path}[{i}]")
        ]
    same = a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)  # NaN
    return [] if same else [f"{path}: {a!r} vs {b!r}"]


def check_repeats(results: list[dict], base_of: dict[str, str]) -> None:
    """Each repeat with a verdict against its scenario's first: a difference makes it NOT_MET,
    its message naming the fields (the graph runs in lockstep: nothing may differ)."""
    first: dict[str, dict] = {}
    for r in results:
        if r["verdict"] is None:
            continue
        ref = first.setdefault(base_of[r["name"]], r)
        diff = _differences(ref["verdict"], r["verdict"]) if ref is not r else []
        diff.sort(key=_difference_rank)
        if diff:
            shown = "; ".join(diff[:3]) + (f"; and {len(diff) - 3} more" if len(diff) > 3 else "")
            r.update(
                outcome=NOT_MET,
                met=False,
                nondeterministic=True,
                message=f"nondeterministic: differs from {ref['name']} in {shown}",
            )


# ---- the scenarios that did not meet, for --rerun-failed ----------------------------------------
CACHE_DIR = ".fsil_cache"  # relative to the working directory, as pytest's .pytest_cache
LAST_FAILED = "lastfailed.json"  # {absolute suite path: [names of the scenarios that did not meet]}


def _cache_file(cache_dir: str) -> Path:
    return Path(cache_dir) / LAST_FAILED


class CorruptCacheError(ValueError):
    """lastfailed.json exists but is not the record fsil writes."""


def _cache(cache_dir: str, strict: bool = False) -> dict:
    """The record of the last runs ({} when there is none). A file that is not the record fsil
    writes (not JSON, not a mapping of suites to lists of names) is CorruptCacheError when ``strict``
    (what --rerun-failed reads), else taken as empty (a new run then rewrites it)."""
    from sim_core.config import ConfigError, read_input_text

    path = _cache_file(cache_dir)
    if not path.exists():
        return {}
    try:
        data = json.loads(read_input_text(path, "--rerun-failed", "cache"))
        ok = isinstance(data, dict) and all(
            isinstance(v, list) and all(isinstance(n, str) for n in v) for v in data.values()
        )
        if not ok:
            raise ValueError("not a mapping of suites to lists of scenario names")
    except (ConfigError, ValueError) as exc:
        if strict:
            raise CorruptCacheError(
                f"'{path}' is not fsil's record of the last runs ({exc})"
            ) from None
        return {}
    return data


def last_failed(cache_dir: str, suite: str) -> set[str] | None:
    """The scenarios of ``suite`` that did not meet their expectation when it last ran (None:
    no run of it recorded); CorruptCacheError for a record that cannot be read."""
    names = _cache(cache_dir, strict=True).get(str(Path(suite).resolve()))
    return None if names is None else set(names)


def record_failed(cache_dir: str, suite: str, results: list[dict]) -> None:
    """Keep the scenarios that did not meet; a run of part of the suite (-k, --rerun-failed)
    updates only the scenarios it ran."""
    from sim_core.fileio import atomic_write_text

    key = str(Path(suite).resolve())
    data = _cache(cache_dir)
    ran = {r["name"] for r in results}
    before = set(data.get(key) or []) - ran
    data[key] = sorted(before | {r["name"] for r in results if r["outcome"] != MET})
    Path(cache_dir).mkdir(parents=True, exist_ok=True)
    atomic_write_text(_cache_file(cache_dir), json.dumps(data, indent=1) + "\n")


# ---- the suites of one run ---------------------------------------------------------------------
SUITE_PATTERNS = ("*.yaml", "*.yml")  # the suite files of a directory given as a suite


def load_suites(refs: list[str]) -> list[tuple[str, list]]:
    """Each suite of ``refs`` (a file, FILE::NAME for one scenario of it, or a directory: its
    SUITE_PATTERNS files, sorted, not recursed into) with its scenarios, in order. The scenario
    names of one run are unique (its results, logs and records are named by them): a name in
    two suites is a ConfigError naming both; so is a file given twice or an empty directory."""
    from sim_core.config import ConfigError

    out: list[tuple[str, list]] = []
    seen: dict[str, str] = {}
    for ref in refs:
        path, sep, only = ref.rpartition(SUITE_SEPARATOR)
        if not sep:
            path, only = ref, None
        if only is None and Path(path).is_dir():
            files = sorted({str(f) for pat in SUITE_PATTERNS for f in Path(path).glob(pat)})
            if not files:
                raise ConfigError(
                    f"suite directory '{path}' holds no {' or '.join(SUITE_PATTERNS)}"
                )
        else:
            files = [path]
        for f in files:
            if any(Path(f).resolve() == Path(g).resolve() for g, _ in out):
                raise ConfigError(f"suite '{f}' is given twice")
            suite = load_suite(f)
            if only is not None:
                names = [sc.name for sc in suite]
                if only not in names:
                    raise ConfigError(
                        f"suite '{f}' has no scenario {only!r} (its scenarios: {', '.join(names)})"
                    )
                suite = [sc for sc in suite if sc.name == only]
            for sc in suite:
                if sc.name in seen:
                    raise ConfigError(
                        f"scenario {sc.name!r} is in both '{seen[sc.name]}' and '{f}': the "
                        "scenarios of one run need names of their own"
                    )
                seen[sc.name] = f
            out.append((f, suite))
    return out


# ---- the mars-deploy sub-command ------------------------------------------------------------
JOBS_MAX = 16  # parallel graphs: each is four processes; more than the cores only queues them


def register_fsil(sub: argparse._SubParsersAction):
    from .processes import add_dds_options

    p = sub.add_parser(
        "fsil",
        help="run a suite of scenarios through the ROS 2 node graph (JUnit, recordings)",
        description=__doc__.split("\n")[0],
    )
    p.add_argument(
        "suites",
        nargs="+",
        metavar="SUITE",
        help="YAML file with a 'scenarios:' list (or one scenario), or a directory of them (its "
        "*.yaml files, sorted); several run in one graph; SUITE.yaml::NAME runs the scenario "
        "NAME alone",
    )
    p.add_argument(
        "-k",
        "--filter",
        dest="select",
        metavar="EXPR",
        help="run only the scenarios this expression selects: words (a tag, or text of the "
        'name) joined by and, or, not and parentheses, e.g. "gust and not closed_loop"',
    )
    p.add_argument(
        "--list",
        action="store_true",
        help="print the (selected) scenarios, their tags and descriptions, and exit; no graph",
    )
    p.add_argument(
        "--rerun-failed",
        action="store_true",
        help="run only the scenarios that did not meet their expectation (missed, error, not "
        "run) when this suite last ran from this directory (with -k: those it also selects)",
    )
    p.add_argument(
        "--cache-dir",
        metavar="DIR",
        default=CACHE_DIR,
        help="where each suite's scenarios that did not meet are kept for --rerun-failed",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--sequencer",
        default=None,
        help="fixed, closed_loop or module:Class: the Sequencer the release_sequencer node runs "
        "(default: each scenario's flight_software.sequencer)",
    )
    g.add_argument(
        "--sequencer-cmd",
        metavar="CMD",
        help="run this command as the release_sequencer (flight software in its own process; "
        "a scenario's own sequencer is then not used)",
    )
    p.add_argument(
        "--offline",
        action="store_true",
        help="run the suite through the offline loop of 'simulate --scenario' (no ROS graph, "
        "no DDS; one worker process per job): the same selection, expectations, JUnit and "
        "report, in seconds; not with --sequencer-cmd or --rtf",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the suite on the Dask cluster of this scheduler (e.g. tcp://host:8786; the "
        "one 'grid --scheduler' uses): the scenarios in tasks, each a node graph on a domain "
        "its worker leases, one JUnit, report and set of recordings here; not with --offline",
    )
    p.add_argument(
        "--chunk",
        type=int,
        metavar="N",
        help="with --scheduler: scenarios per task (default: two tasks per worker thread, at "
        f"most {CHUNK_MAX})",
    )
    p.add_argument("--junit", metavar="FILE", help="write a JUnit XML report here")
    p.add_argument(
        "--report",
        metavar="DIR",
        help="write DIR/report.md and DIR/report.html (self-contained): each scenario's "
        "verdict, margins, event timeline, recording and rerun commands, the failing first",
    )
    p.add_argument("--record", metavar="DIR", help="one MCAP per scenario in this directory")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help=f"parallel graphs, each on its own domain (1..{JOBS_MAX})",
    )
    add_layer_args(
        p,
        config_help="base configuration under every scenario",
        set_help="override one base config value (repeatable)",
    )
    p.add_argument("--rtf", type=float, default=0.0, help="real-time factor (0 = fast as possible)")
    add_dds_options(p, "first ROS_DOMAIN_ID (job j takes this + j)")
    p.add_argument(
        "--timeout",
        type=float,
        default=120.0,
        help="s of wall time each scenario may take, start-up included (a scenario's own "
        "'timeout:' first); past it, the scenario is an error",
    )
    p.add_argument(
        "--logs",
        metavar="DIR",
        help="keep the node logs and configs here (default: a temporary directory, removed "
        "when every scenario met its expectation, kept and named otherwise)",
    )
    p.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="N",
        help="run each scenario N times (NAME[1] .. NAME[N]); every repeat must give the first's "
        "verdict, margins and event times exactly, a difference is reported as nondeterminism",
    )
    p.add_argument(
        "--maxfail",
        type=int,
        metavar="N",
        help="stop after N scenarios did not meet their expectation or ended as an error (the "
        "scenarios under way and the rest: not run)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    return cmd_fsil


def cmd_fsil(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError, parse_set
    from sim_core.fileio import check_output_dir, check_output_file

    from .processes import (
        check_command,
        check_dds_profile,
        check_run_options,
        resolve_config,
    )

    check_run_options(args.rtf, args.domain_id, args.timeout)
    profile = check_dds_profile(args.dds_profile)  # bad: exit 2
    if not 1 <= args.jobs <= JOBS_MAX:
        raise ConfigError(f"--jobs must lie in 1..{JOBS_MAX}, got {args.jobs}")
    if args.maxfail is not None and args.maxfail < 1:
        raise ConfigError(f"--maxfail must be at least 1, got {args.maxfail}")
    if not 1 <= args.repeat <= REPEAT_MAX:
        raise ConfigError(f"--repeat must lie in 1..{REPEAT_MAX}, got {args.repeat}")
    if args.offline and args.sequencer_cmd is not None:
        raise ConfigError(
            "--offline runs the flight software in the offline loop: a program of its own "
            "(--sequencer-cmd) needs the graph"
        )
    if args.offline and args.rtf:
        raise ConfigError("--rtf paces the graph's simulator: the offline loop has no pace")
    if args.offline and args.scheduler:
        raise ConfigError("--offline and --scheduler: the suite runs one way (choose one)")
    if args.chunk is not None and (not args.scheduler or args.chunk < 1):
        raise ConfigError(f"--chunk needs --scheduler and at least 1 scenario, got {args.chunk}")
    if args.scheduler:
        from sim_core.robustness.runner import check_scheduler

        for given, opt in (
            (args.jobs != 1, "--jobs"),
            (args.domain_id is not None, "--domain-id"),
            (args.share_domain, "--share-domain"),
        ):
            if given:  # each task's graph takes a free domain on its worker
                raise ConfigError(
                    f"{opt} with --scheduler: the cluster's workers run the graphs, each on a "
                    "free domain of its machine (--chunk sets the scenarios per task)"
                )
        check_scheduler(args.scheduler)
    cmd = shlex.split(args.sequencer_cmd) if args.sequencer_cmd else None
    if args.sequencer_cmd is not None:
        if not cmd:
            raise ConfigError("--sequencer-cmd: empty command")
        check_command(cmd)
    for opt, check in (
        ("junit", lambda path, opt: check_output_file(path, opt, parents=True)),
        ("record", check_output_dir),
        ("logs", check_output_dir),
        ("report", check_output_dir),
    ):
        if getattr(args, opt):
            check(getattr(args, opt), f"--{opt}")
    if args.report and not args.logs:  # the report links its logs: they go inside it, kept
        args.logs = str(Path(args.report) / "logs")
    over = list(args.overrides)
    if args.sequencer:  # flight_software.sequencer, as --set (every scenario's)
        over.append(f"flight_software.sequencer={args.sequencer}")
    # the layers every command has (sim_core.scenario.run_config): the defaults, --preset and
    # --config under each scenario, --set over it
    base = resolve_config(args.config, preset=args.preset)
    overrides = parse_set(over)
    suites = load_suites(args.suites)  # [(suite file, its scenarios)], names unique
    suite_of = {sc.name: path for path, scs in suites for sc in scs}
    suite = [sc for _, scs in suites for sc in scs]
    scenarios = select(suite, args.select)
    if args.rerun_failed:
        failed: set[str] = set()
        for path, scs in suites:
            try:
                last = last_failed(args.cache_dir, path)
            except CorruptCacheError as exc:
                raise ConfigError(f"--rerun-failed: {exc}; remove it to start afresh") from None
            if last is None:
                raise ConfigError(
                    f"--rerun-failed: no earlier run of '{path}' is recorded in "
                    f"'{args.cache_dir}' (run the suite once without it)"
                )
            gone = sorted(last - {sc.name for sc in scs})
            if gone:  # renamed or removed since: they cannot be rerun, nothing says they pass
                raise ConfigError(
                    f"--rerun-failed: the last run of '{path}' failed {', '.join(gone)}, which "
                    f"the suite no longer has (renamed or removed?); its scenarios: "
                    f"{', '.join(sc.name for sc in scs)}"
                )
            failed |= last
        scenarios = [sc for sc in scenarios if sc.name in failed]
        if not scenarios:
            names = ", ".join(f"'{path}'" for path, _ in suites)
            print(f"fsil: the last run of {names} left nothing to rerun", file=sys.stderr)
            return 0
    # every one resolves before a graph starts (a bad key: exit 2)
    configs = [run_config(sc, base=base, overrides=overrides) for sc in scenarios]
    if args.list:
        _print_list(scenarios)
        return 0
    if len(scenarios) < len(suite):
        by = " and ".join(
            w
            for w, on in (
                (f"-k {args.select!r}", args.select),
                ("--rerun-failed", args.rerun_failed),
            )
            if on
        )
        print(f"fsil: {by} selects {len(scenarios)} of the {len(suite)} scenarios", file=sys.stderr)
    if cmd is None:
        from sim_core.sequencers import SequencerError, check_sequencer

        for sc, c in zip(scenarios, configs, strict=True):
            try:  # a bad name, a missing module or class, a bad parameter: exit 2 now
                check_sequencer(c)
            except SequencerError:
                pass  # the user's module raised on import: the error of each scenario using it
            except ConfigError as exc:
                raise ConfigError(f"scenario '{sc.name}': {exc}") from None
    else:
        own = [
            sc.name
            for sc, c in zip(scenarios, configs, strict=True)
            if c.flight_software.sequencer != "fixed"
        ]
        if own:
            print(
                f"fsil: warning: --sequencer-cmd runs '{args.sequencer_cmd}' for every scenario; "
                f"the sequencer of {', '.join(own)} is not used",
                file=sys.stderr,
            )
    from sim_core.interrupts import exit_code_of

    runs, base_of = repeated(scenarios, args.repeat)
    executor = None  # the graph, from the options below
    if args.offline:
        from .fsil_executors.offline import OfflineExecutor

        executor = OfflineExecutor(args.jobs)
    elif args.scheduler:
        from sim_core.robustness.runner import connect_scheduler

        from .fsil_executors.cluster import ClusterExecutor

        client = connect_scheduler(args.scheduler)  # unreachable: exit 2, named
        if not client.nthreads():
            client.close()
            raise ConfigError(f"--scheduler: the scheduler at '{args.scheduler}' has no worker")
        executor = ClusterExecutor(
            client,
            chunk=args.chunk,
            rtf=args.rtf,
            sequencer_cmd=cmd,
            dds_profile=profile,
        )
    # a signal (mars-deploy's main raises sim_core.interrupts.Interrupted) ends it early, reported
    report = run_suite(
        runs,
        base,
        record_dir=args.record,
        jobs=args.jobs,
        rtf=args.rtf,
        sequencer_cmd=cmd,
        domain_id=args.domain_id,
        timeout=args.timeout,
        log_dir=args.logs,
        share_domain=args.share_domain,
        dds_profile=profile,
        maxfail=args.maxfail,
        overrides=overrides,
        executor=executor,
        trace_all=bool(args.report),  # the report plots every scenario's margins over time
    )
    results = report.results
    if args.repeat > 1:
        check_repeats(results, base_of)
    by_name = {sc.name: sc for sc in scenarios}
    for r in results:
        name = base_of[r["name"]]
        r["repro"] = repro_commands(args, by_name[name], suite_of[name])
    try:
        for path, _ in suites:
            ran = [{**r, "name": base_of[r["name"]]} for r in results]
            record_failed(args.cache_dir, path, [r for r in ran if suite_of[r["name"]] == path])
    except OSError as exc:  # a read-only working directory: the run stands, --rerun-failed lacks it
        print(f"fsil: warning: --cache-dir '{args.cache_dir}' not written ({exc})", file=sys.stderr)
    title = " + ".join(Path(path).stem for path, _ in suites)
    if args.junit:
        from sim_core.fileio import atomic_write_text

        of = {r["name"]: Path(suite_of[base_of[r["name"]]]).stem for r in results}
        atomic_write_text(
            args.junit,
            junit_xml(title, results, report.wall, report.started, suite_of=of),
        )
    if args.report:
        from .report import write_report

        md, page = write_report(args.report, title, results, report.wall, report.started)
        print(f"fsil: report in {md} and {page}", file=sys.stderr)
    met = sum(r["met"] for r in results)
    if args.json:
        out = {
            "wall_time": report.wall,
            "met": met,
            "logs": report.logs,
            "jobs": report.jobs,
            "interrupted": str(report.interrupted) if report.interrupted else None,
            "scenarios": results,
        }
        print(json.dumps(out, indent=2))
    else:
        _print_table(results)
        errors = sum(r["outcome"] == ERROR for r in results)
        not_run = sum(r["outcome"] == NOT_RUN for r in results)
        print(
            f"fsil: {met} of {len(results)} scenarios met their expected verdict"
            + (f", {errors} ended as an error" if errors else "")
            + (f", {not_run} did not run" if not_run else "")
            + f" in {report.wall:.1f} s"
            + (f"; logs in {report.logs}" if report.logs else "")
        )
    if report.interrupted is not None:
        sys.stderr.write(f"fsil: interrupted ({report.interrupted}); every node stopped\n")
        return exit_code_of(report.interrupted)
    if met != len(results):
        sys.stderr.write("fsil: some scenarios did not meet their expected verdict\n")
        return 1
    return 0


def repro_commands(args: argparse.Namespace, sc, suite: str) -> dict[str, str | None]:
    """The one command that reruns scenario ``sc`` offline and the one that reruns it through
    the graph, with the options of this run that shape it (``--preset``, ``--config``,
    ``--set``, ``--sequencer``, ``--sequencer-cmd``, ``--rtf``) and the files as absolute paths:
    every command lays them the same way (sim_core.scenario.run_config), so both run this
    run's configuration. A flight software in its own process (``--sequencer-cmd``) has no
    offline rerun: ``offline`` is None. ``suite``: the file the scenario comes from."""
    ref = f"{Path(suite).resolve()}{SUITE_SEPARATOR}{sc.name}"
    config = ["--config", str(Path(args.config).resolve())] if args.config else []
    if args.preset:
        config = ["--preset", args.preset, *config]
    graph = ["mars-deploy", "fsil", ref, *config]
    for item in args.overrides:
        graph += ["--set", item]
    if args.sequencer:
        graph += ["--sequencer", args.sequencer]
    if args.sequencer_cmd:
        graph += ["--sequencer-cmd", args.sequencer_cmd]
    if args.rtf:
        graph += ["--rtf", f"{args.rtf:g}"]
    if args.sequencer_cmd:
        return {"offline": None, "graph": shlex.join(graph)}
    offline = ["mars-deploy", "simulate", "--scenario", ref, *config]
    for item in args.overrides:
        offline += ["--set", item]
    if args.sequencer:
        offline += ["--sequencer", args.sequencer]
    return {"offline": shlex.join(offline), "graph": shlex.join(graph)}


def _print_list(scenarios) -> None:
    """One line per scenario (a matrix's cases each): its name, tags, seed and description."""
    w = max(len(sc.name) for sc in scenarios)
    for sc in scenarios:
        tags = f"[{', '.join(sc.tags)}]" if sc.tags else "[]"
        seed = f"  seed {sc.seed}" if sc.seed is not None else ""
        print(f"{sc.name:<{w}}  {tags}{seed}" + (f"  {sc.description}" if sc.description else ""))


def _print_table(results: list[dict]) -> None:
    """One line per scenario (the whole message); under a scenario that missed more than one
    expectation, each on a line of its own; under an error its traceback or log."""
    w = max(len(r["name"]) for r in results)
    marks = {MET: "ok   ", NOT_MET: "FAIL ", ERROR: "ERROR", NOT_RUN: "SKIP "}
    for r in results:
        exp = r["expect"]["status"] or "any"
        misses = r.get("misses") or []
        message = f"{len(misses)} expectations not met" if len(misses) > 1 else r["message"]
        print(f"{marks[r['outcome']]} {r['name']:<{w}}  expected {exp:<8} {message}")
        if len(misses) > 1:
            for m in misses:
                print(f"      {miss_line(m, timed=False)}")
        if r["outcome"] == ERROR:
            detail = (r.get("error") or {}).get("traceback") or (r.get("error") or {}).get("stacks")
            if detail:
                print("\n".join("      " + line for line in detail.splitlines()))
