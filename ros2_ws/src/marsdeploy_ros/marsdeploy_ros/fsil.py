"""``mars-deploy fsil SUITE.yaml``: a suite of scenarios through the real node graph.

The graph starts once per suite (per job): the four node processes stay alive and the simulator
conducts the suite over the protocol topics of ``sim_core.interface.contract`` (SCENARIO,
NODE_CONFIG with the scenario id, VERDICT with the scenario id, RECORDER_STATUS): each scenario
resets every node, the simulator runs it from t = 0 when all are ready, the monitor publishes its
verdict (and writes it to the scenario's verdict file), the recorder closes that scenario's MCAP.
``--jobs N`` runs N such graphs in parallel, each on its own ROS_DOMAIN_ID, the scenarios dealt
out round-robin. Exit 0 when every scenario met its expected verdict, 1 otherwise, 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import random
import re
import shlex
import sys
import tempfile
import threading
import time
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

from sim_core.scenario import load_scenario, load_suite, reason_text

from .processes import config_disagreement

__all__ = ["judge", "junit_xml", "load_scenario", "load_suite", "run_suite"]


# ---- outcome of one scenario -----------------------------------------------------------------
def judge(expect, verdict: dict | None, error: str | None) -> tuple[bool, str]:
    """(met, message): whether the verdict meets the scenario's Expectation, and why not."""
    if verdict is None:
        return False, error or "no verdict"
    if error:
        return False, error
    bad = expect.check(verdict)
    if bad:
        return False, bad
    why = reason_text(verdict)
    return True, f"{verdict.get('status')}" + (f": {why}" if why else "")


def junit_xml(suite_name: str, results: list[dict], wall: float) -> str:
    """One ``testsuite`` with one ``testcase`` per scenario; a ``failure`` names the violated
    limit or the failure reason."""
    fails = sum(1 for r in results if not r["met"])
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<testsuites tests={quoteattr(str(len(results)))} failures={quoteattr(str(fails))}"
        f" time={quoteattr(f'{wall:.3f}')}>",
        f"  <testsuite name={quoteattr(suite_name)} tests={quoteattr(str(len(results)))}"
        f' failures={quoteattr(str(fails))} errors="0" time={quoteattr(f"{wall:.3f}")}>',
    ]
    for r in results:
        v = r.get("verdict") or {}
        t = f"{r.get('time', 0.0):.3f}"
        attrs = (
            f"name={quoteattr(r['name'])} classname={quoteattr('fsil.' + suite_name)}"
            f" time={quoteattr(t)}"
        )
        out = json.dumps(
            {
                "status": v.get("status"),
                "failure_reason": v.get("failure_reason"),
                "margins": v.get("margins"),
                "lock_time": v.get("lock_time"),
                "release_time": v.get("release_time"),
                "recording": r.get("recording"),
            }
        )
        lines.append(f"    <testcase {attrs}>")
        if not r["met"]:
            lines.append(
                f'      <failure message={quoteattr(r["message"])} type="verdict">'
                f"{escape(r['message'])}</failure>"
            )
        lines.append(f"      <system-out>{escape(out)}</system-out>")
        lines.append("    </testcase>")
    lines += ["  </testsuite>", "</testsuites>", ""]
    return "\n".join(lines)


# ---- running ----------------------------------------------------------------------------------
def _safe(name: str) -> str:
    return re.sub(r"[^\w.-]+", "_", name).strip("_") or "scenario"


def run_job(
    entries: list[dict],
    work: Path,
    domain_id: int,
    rtf: float,
    record: bool,
    sequencer_cmd: list[str] | None,
    timeout: float,
    extra: dict | None = None,
) -> dict:
    """One graph for a list of scenarios (already resolved to config files); returns
    {"wall": s, "failed": {node: exit code}, "logs": {...}, "finished": [mtime per verdict]}."""
    from .processes import Graph, data_file, dds_environment

    work.mkdir(parents=True, exist_ok=True)
    suite_file = work / "suite.json"
    suite_file.write_text(json.dumps({"scenarios": entries}, indent=1))
    first = entries[0]["config_file"]
    wait_for = ["release_sequencer", "monitor"] + (["recorder"] if record else [])
    params = {
        "simulator": {
            "config_file": first,
            "real_time_factor": float(rtf),
            "suite_file": str(suite_file),
            "wait_for": wait_for,
            "scenario_timeout": float(timeout),
        },
        "release_sequencer": {"config_file": first, "suite": True},
        "monitor": {
            "config_file": first,
            "suite": True,
            "wait_for_subscribers": 1 if record else 0,
        },
        "recorder": {"suite": True, "output": str(work / "unused.mcap")},
    }
    for node, p in (extra or {}).items():  # e.g. a node given a parameter of its own (tests)
        params.setdefault(node, {}).update(p)
    env = dds_environment(domain_id)
    nodes = tuple(
        n
        for n in ("monitor", "recorder", "release_sequencer", "simulator")
        if record or n != "recorder"
    )
    commands = {"release_sequencer": sequencer_cmd} if sequencer_cmd else None
    t0 = time.monotonic()
    graph = Graph(params, data_file("deployment.yaml"), env, work, nodes, commands)
    try:
        code = graph.wait("simulator", timeout * len(entries) + 60.0, watch=True)
        failed = graph.failed()
    finally:
        graph.stop_all()
    logs = {n: graph.tail(n, 15) for n in graph.procs}
    return {
        "wall": time.monotonic() - t0,
        "t0_wall": time.time() - (time.monotonic() - t0),
        "failed": failed if code is None or failed else {},
        "simulator_exit": code,
        "logs": logs,
        "domain_id": domain_id,
    }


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
) -> tuple[list[dict], float]:
    """Run every scenario through the graph; (results in suite order, wall time s)."""
    from sim_core.config import config_hash, resolved_yaml
    from sim_core.fileio import atomic_write_text

    work = Path(log_dir or tempfile.mkdtemp(prefix="marsdeploy-fsil-"))
    work.mkdir(parents=True, exist_ok=True)
    rec = Path(record_dir).resolve() if record_dir else None
    if rec:
        rec.mkdir(parents=True, exist_ok=True)
    entries, hashes = [], []
    for i, sc in enumerate(scenarios):
        cfg = sc.config(base_cfg)  # bad override: ConfigError naming the key (exit 2)
        d = work / "scenarios" / f"{i:03d}-{_safe(sc.name)}"
        d.mkdir(parents=True, exist_ok=True)
        atomic_write_text(d / "config.yaml", resolved_yaml(cfg))
        hashes.append(config_hash(cfg))
        entries.append(
            {
                "id": sc.name,
                "config_file": str(d / "config.yaml"),
                "record": str(rec / f"{i:03d}-{_safe(sc.name)}.mcap") if rec else "",
                "verdict_file": str(d / "verdict.json"),
            }
        )
        vf = d / "verdict.json"
        if vf.exists():
            vf.unlink()
    jobs = max(1, min(jobs, len(entries)))
    if domain_id is None:
        domain_id = random.Random(os.getpid() ^ time.time_ns()).randint(10, 200)
    share = [list(range(j, len(entries), jobs)) for j in range(jobs)]
    reports: list[dict | None] = [None] * jobs
    t0 = time.monotonic()

    def one(j: int) -> None:
        reports[j] = run_job(
            [entries[i] for i in share[j]],
            work / f"job{j}",
            (domain_id + j) % 233,
            rtf,
            rec is not None,
            sequencer_cmd,
            timeout,
            extra,
        )

    threads = [threading.Thread(target=one, args=(j,)) for j in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.monotonic() - t0
    results: list[dict] = [{} for _ in entries]
    for j, idx in enumerate(share):
        rep = reports[j] or {"failed": {"?": None}, "logs": {}, "t0_wall": time.time()}
        prev = rep["t0_wall"]
        for i in idx:
            e, sc = entries[i], scenarios[i]
            vf = Path(e["verdict_file"])
            verdict, error, dt = None, None, 0.0
            if vf.exists():
                verdict = json.loads(vf.read_text())
                m = vf.stat().st_mtime
                dt, prev = max(0.0, m - prev), m
                error = _config_error(verdict, hashes[i], sc.name)
            else:
                logs = "".join(f"\n--- {n} log:\n{t}" for n, t in rep["logs"].items())
                error = f"no verdict (nodes that failed: {rep['failed']}){logs}"
            met, message = judge(sc.expect, verdict, error)
            results[i] = {
                "name": sc.name,
                "expect": dataclasses.asdict(sc.expect),
                "met": met,
                "message": message,
                "status": (verdict or {}).get("status"),
                "reason": reason_text(verdict) if verdict else None,
                "verdict": verdict,
                "time": dt,
                "job": j,
                "domain_id": rep.get("domain_id"),
                "recording": e["record"] or None,
                "logs": str(work / f"job{j}"),
            }
    return results, wall


def _config_error(verdict: dict, expected: str, name: str) -> str | None:
    """The NODE_CONFIG check, per scenario: every node ran this scenario's configuration."""
    detail = config_disagreement(verdict, expected)
    if detail is not None:
        return f"the nodes did not all run scenario '{name}''s configuration {expected} ({detail})"
    if verdict.get("scenario") != name:
        return f"the verdict is of scenario {verdict.get('scenario')!r}, not {name!r}"
    return None


# ---- the mars-deploy sub-command ------------------------------------------------------------
def register_fsil(sub: argparse._SubParsersAction):
    p = sub.add_parser(
        "fsil",
        help="run a suite of scenarios through the ROS 2 node graph (JUnit, recordings)",
        description=__doc__.split("\n")[0],
    )
    p.add_argument("suite", metavar="SUITE.yaml", help="YAML file with a 'scenarios:' list")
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
        help="run this command as the release_sequencer (flight software in its own process)",
    )
    p.add_argument("--junit", metavar="FILE", help="write a JUnit XML report here")
    p.add_argument("--record", metavar="DIR", help="one MCAP per scenario in this directory")
    p.add_argument("--jobs", type=int, default=1, help="parallel graphs (own domain ids)")
    p.add_argument("--config", metavar="FILE", help="base configuration under every scenario")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one base config value (repeatable)",
    )
    p.add_argument("--rtf", type=float, default=0.0, help="real-time factor (0 = fast as possible)")
    p.add_argument(
        "--domain-id", type=int, default=None, help="first ROS_DOMAIN_ID (default: random)"
    )
    p.add_argument("--timeout", type=float, default=120.0, help="s to wait for each verdict")
    p.add_argument("--logs", metavar="DIR", help="keep the node logs and configs here")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    return cmd_fsil


def cmd_fsil(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError

    from .processes import check_run_options, resolve_config

    check_run_options(args.rtf, args.domain_id)
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    cmd = shlex.split(args.sequencer_cmd) if args.sequencer_cmd else None
    if args.sequencer_cmd is not None and not cmd:
        raise ConfigError("--sequencer-cmd: empty command")
    over = list(args.overrides)
    if args.sequencer:  # flight_software.sequencer for every scenario without its own
        over.append(f"flight_software.sequencer={args.sequencer}")
    base = resolve_config(args.config, over)
    scenarios = load_suite(args.suite)
    for sc in scenarios:  # every configuration resolves before any graph starts
        sc.config(base)
    for opt in ("junit",):
        f = getattr(args, opt)
        if f and not Path(f).resolve().parent.exists():
            raise ConfigError(f"--{opt}: directory '{Path(f).parent}' does not exist")
    results, wall = run_suite(
        scenarios,
        base,
        record_dir=args.record,
        jobs=args.jobs,
        rtf=args.rtf,
        sequencer_cmd=cmd,
        domain_id=args.domain_id,
        timeout=args.timeout,
        log_dir=args.logs,
    )
    if args.junit:
        Path(args.junit).write_text(junit_xml(Path(args.suite).stem, results, wall))
    met = sum(r["met"] for r in results)
    if args.json:
        print(json.dumps({"wall_time": wall, "met": met, "scenarios": results}, indent=2))
    else:
        w = max(len(r["name"]) for r in results)
        for r in results:
            mark = "ok  " if r["met"] else "FAIL"
            exp = r["expect"]["status"] or "any"
            print(f"{mark} {r['name']:<{w}}  expected {exp:<8} {r['message']}"[:300])
        print(f"fsil: {met} of {len(results)} scenarios met their expected verdict in {wall:.1f} s")
    if met != len(results):
        sys.stderr.write("fsil: some scenarios did not meet their expected verdict\n")
        return 1
    return 0
