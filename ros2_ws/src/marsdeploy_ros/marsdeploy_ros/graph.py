"""``mars-deploy graph``: start the four nodes as separate processes (as ``ros2 launch`` would),
wait for the monitor's verdict, print it, and stop the graph.

Separate processes, not one executor: the nodes then talk over real DDS exactly as in a launched
graph (and as a user's replacement flight software would), and a stalled or crashed node cannot
take the others down. DDS stays on 127.0.0.1 through the shipped Fast DDS profile unless
``--dds-profile`` or FASTRTPS_DEFAULT_PROFILES_FILE names another. Each run takes a ROS domain of
its own (sim_core.interface.dds: a random free one; ``--domain-id`` or an exported ROS_DOMAIN_ID
is refused when in use, unless ``--share-domain``) and an id that tags its messages.

Exit codes: 0 a verdict (whatever its status; with ``--scenario``, one that meets the scenario's
expectation); 1 no verdict (the run ended as an error: the flight software raised, gave no
answer, a node died, the time ran out, another run interfered) or, with ``--scenario``, a
verdict that does not meet the expectation; 2 bad input, before anything starts; 128 + the
signal number when interrupted (every node stopped).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

from sim_core.config import add_layer_args

from .processes import (  # noqa: F401  (re-exported: the graph's API)
    MODULES,
    NODES,
    SCENARIO_ERROR_EXIT,
    Graph,
    GraphError,
    RunDirectory,
    add_dds_options,
    check_dds_profile,
    check_run_options,
    config_disagreement,
    data_file,
    dds_environment,
    new_run_id,
    resolve_config,
    take_domain,
)

VERDICT_GRACE_S = 15.0  # s after the run's timeout for the monitor's verdict and the shutdown

# --fault: the release faults of the configuration (sim_core.actuators in the simulator node)
FAULT_OVERRIDES = {
    "none": {},
    "both_at_once": {"faults.both_at_once": True},  # the first command frees both hinges
    "never_right": {"faults.release_right.kind": "stuck"},  # the right wing never releases
}


def with_fault(cfg, fault: str):
    """``cfg`` with the named release fault set in its ``faults`` section."""
    from sim_core.config import ConfigError

    if fault not in FAULT_OVERRIDES:
        raise ConfigError(f"fault must be one of {', '.join(FAULT_OVERRIDES)}, got '{fault}'")
    return cfg.replace(**FAULT_OVERRIDES[fault]) if FAULT_OVERRIDES[fault] else cfg


def run_graph(
    F: float | None = None,
    T_SR: float | None = None,
    T_SL: float | None = None,
    record: str | None = None,
    rtf: float = 0.0,
    config: str | None = None,
    overrides: list[str] | None = None,
    fault: str = "none",
    domain_id: int | None = None,
    timeout: float = 300.0,
    rate_hz: float | None = None,
    log_dir: str | None = None,
    extra: dict | None = None,
    cfg=None,
    share_domain: bool = False,
    dds_profile: str | None = None,
    recorder_node: bool = False,
) -> dict:
    """Run one deployment through the graph; returns the monitor's verdict (plus run details).

    ``record``: an MCAP file of the run, written in the simulator's process (with
    ``recorder_node``, by a recorder node in the graph: the same file, every sample crossing DDS a
    second time).

    ``cfg``, an already resolved sim_core Config, is used as it is (``config``, ``overrides``,
    ``F``, ``T_SR``, ``T_SL`` then must not be given); otherwise the configuration is resolved
    once here (:func:`resolve_config`). It is written whole to
    ``config.yaml`` in the log directory, and that one file is every node's ``config_file``. The
    nodes report the hash of what they loaded; the run fails (GraphError) if any differs from the
    resolved configuration's. A run that ends without a verdict (names.ERROR_KINDS) raises
    GraphError carrying the error. ``timeout`` (s of wall time) bounds the run, start-up
    included. Without ``log_dir`` the logs go to a temporary directory, removed after a run that
    gave its verdict, kept (and named in the error) otherwise.
    """
    from sim_core.config import config_hash, resolved_yaml
    from sim_core.fileio import atomic_write_text

    if cfg is None:
        cfg = resolve_config(config, overrides, F, T_SR, T_SL)
    elif config or overrides or any(v is not None for v in (F, T_SR, T_SL)):
        raise ValueError("run_graph: pass either cfg or config/overrides/F/T_SR/T_SL, not both")
    cfg = with_fault(cfg, fault)
    expected_hash = config_hash(cfg)
    run_dir = RunDirectory(log_dir, "marsdeploy-graph-")
    log_path = run_dir.path
    lease = None
    ok = False
    try:
        lease = take_domain(domain_id, share_domain)
        run_id = new_run_id()
        config_file = log_path / "config.yaml"
        atomic_write_text(
            config_file,
            "# the resolved configuration of this graph run (every key)\n" + resolved_yaml(cfg),
        )
        verdict_file, outcome_file = log_path / "verdict.json", log_path / "outcome.json"
        for f in (verdict_file, outcome_file):
            f.unlink(missing_ok=True)
        common = {"config_file": str(config_file), "run_id": run_id}
        sim = {
            **common,
            "real_time_factor": float(rtf),
            "scenario_timeout": float(timeout),
            "outcome_file": str(outcome_file),
        }
        if rate_hz is not None:
            sim["rate_hz"] = float(rate_hz)
        use_recorder = bool(record) and recorder_node
        sim["wait_for"] = ["release_sequencer", "monitor"] + (["recorder"] if use_recorder else [])
        if record and not recorder_node:
            sim["record"] = str(Path(record).resolve())  # written in the simulator's process
        mon = {
            **common,
            "verdict_file": str(verdict_file),
            "wait_for_subscribers": 1 if record else 0,
        }
        rec = {
            "output": str(Path(record).resolve()) if record else str(log_path / "unused.mcap"),
            "run_id": run_id,
        }
        params = {
            "simulator": sim,
            "release_sequencer": dict(common),
            "monitor": mon,
            "recorder": rec,
        }
        for node, p in (extra or {}).items():
            params.setdefault(node, {}).update(p)
        env = dds_environment(lease.domain, profile=dds_profile)
        nodes = tuple(n for n in NODES if use_recorder or n != "recorder")
        t0 = time.monotonic()
        graph = Graph(params, data_file("deployment.yaml"), env, log_path, nodes)
        try:
            graph.wait("monitor", timeout + VERDICT_GRACE_S, watch=True)
            failed = graph.failed()
            if use_recorder and verdict_file.exists() and not failed:
                if graph.wait("recorder", 30.0) is None:
                    graph.stop("recorder")
            # a recording simulator ends once the other nodes' part is in its file
            graph.wait("simulator", 30.0 if record else 10.0)
        finally:
            graph.stop_all()
        error = _run_error(graph, outcome_file, verdict_file, failed, timeout)
        if error is not None:
            raise GraphError(f"the run gave no verdict: {error['text']} (logs: {log_path})", error)
        verdict = json.loads(verdict_file.read_text())
        verdict["graph"] = {
            "domain_id": lease.domain,
            "shared_domain": lease.shared,
            "run_id": run_id,
            "logs": str(log_path),
            "recording": str(Path(record).resolve()) if record else None,
            "wall_time": time.monotonic() - t0,
            "exit_codes": {n: p.returncode for n, p in graph.procs.items()},
            "config_file": str(config_file),
            "config_hash": expected_hash,
        }
        detail = config_disagreement(verdict, expected_hash)
        if detail is not None:
            raise GraphError(
                f"the nodes did not all run the requested configuration {expected_hash} "
                f"({detail}); the verdict is not of the scenario asked for. Logs and the "
                f"verdict: {log_path}"
            )
        ok = True
        return verdict
    except KeyboardInterrupt:  # a signal (Interrupted): the nodes are stopped, the logs kept
        if not run_dir.keep:
            print(f"mars-deploy graph: the run's logs are kept in {run_dir.path}", file=sys.stderr)
        raise
    finally:
        if lease is not None:
            lease.release()
        kept = run_dir.finish(ok)
        if ok and kept is None:
            verdict["graph"]["logs"] = None


def _run_error(graph, outcome_file: Path, verdict_file: Path, failed: dict, timeout: float):
    """The run's error (names.run_error), or None when it gave a verdict: the simulator's
    outcome first (it knows why the scenario ended), then a node that died, then the monitor's
    verdict (another run seen), then no verdict at all."""
    from sim_core.interface import names as N

    outcome = json.loads(outcome_file.read_text()) if outcome_file.exists() else {}
    if outcome.get("error"):
        return outcome["error"]
    dead = [n for n in failed if n != "simulator" or failed[n] != SCENARIO_ERROR_EXIT]
    if dead:
        return graph.death(dead[0])
    if not verdict_file.exists():
        return N.run_error(
            N.TIMEOUT, f"no verdict within {timeout:g} s", log=graph.tail("simulator", 20)
        )
    return json.loads(verdict_file.read_text()).get("error")


# ---- the mars-deploy sub-command ---------------------------------------------------------------
def register(sub: argparse._SubParsersAction):
    p = sub.add_parser(
        "graph",
        help="run a deployment through the ROS 2 node graph",
        description=__doc__.split("\n")[0],
    )
    p.add_argument("--F", type=float, default=None, help="shorthand for --set deployment.F=...")
    p.add_argument(
        "--t-sr",
        dest="T_SR",
        type=float,
        default=None,
        help="shorthand for --set deployment.T_SR=... (s)",
    )
    p.add_argument("--record", metavar="FILE", help="record every topic to this MCAP file")
    p.add_argument(
        "--recorder-node",
        action="store_true",
        help="record through a recorder node in the graph (every sample crossing DDS a second "
        "time) instead of in the simulator's process: the same file",
    )
    p.add_argument("--rtf", type=float, default=0.0, help="real-time factor (0 = fast as possible)")
    add_layer_args(p, set_help="override one config value (repeatable); every node gets the same")
    p.add_argument(
        "--fault",
        default="none",
        choices=list(FAULT_OVERRIDES),
        help="a release fault: both_at_once sets faults.both_at_once, never_right sets "
        "faults.release_right.kind=stuck",
    )
    p.add_argument(
        "--scenario",
        metavar="FILE",
        help="a scenario file (config overrides over --config/--set, dispersions, seed, "
        "sequencer, expect)",
    )
    add_dds_options(p, "ROS_DOMAIN_ID")
    p.add_argument(
        "--timeout",
        type=float,
        default=300.0,
        help="s of wall time the run may take, start-up included; past it, an error",
    )
    p.add_argument(
        "--logs",
        metavar="DIR",
        help="keep the node logs here (default: a temporary directory, removed after a run "
        "that gave its verdict, kept and named otherwise)",
    )
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    from .fsil import register_fsil

    return {"graph": cmd_graph, "fsil": register_fsil(sub)}


def cmd_graph(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError
    from sim_core.fileio import check_output_dir, check_output_file

    check_run_options(args.rtf, args.domain_id, args.timeout)
    profile = check_dds_profile(args.dds_profile)  # bad: exit 2
    if args.recorder_node and not args.record:
        raise ConfigError("--recorder-node: nothing is recorded without --record FILE")
    scenario = None
    if args.scenario:
        from sim_core.scenario import load_scenario_ref

        scenario = load_scenario_ref(args.scenario)
    cfg = resolve_config(  # bad input: exit 2
        args.config, args.overrides, args.F, args.T_SR, preset=args.preset, scenario=scenario
    )
    with_fault(cfg, args.fault)
    from sim_core.sequencers import SequencerError, check_sequencer

    try:  # a bad name is refused now (exit 2), before any node starts
        check_sequencer(cfg)
    except SequencerError as exc:  # the user's module raised on import: no run can be made
        print(f"mars-deploy graph: error: {exc}", file=sys.stderr)
        print(exc.traceback, file=sys.stderr)
        return 1
    if args.record:
        check_output_file(args.record, "--record")
    if args.logs:
        check_output_dir(args.logs, "--logs")
    record, scratch = args.record, None
    if scenario is not None and scenario.expect.needs_trace and not record:
        # its events and signals are checked on the run's recording: kept only with --record
        scratch = tempfile.mkdtemp(prefix="marsdeploy-graph-")
        record = str(Path(scratch) / "recording.mcap")
    try:
        return _graph_and_verdict(args, cfg, scenario, record, profile, kept_record=not scratch)
    finally:
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)


def _graph_and_verdict(
    args, cfg, scenario, record: str | None, profile, kept_record: bool = True
) -> int:
    """Run the graph and say its verdict; ``kept_record``: ``record`` is the user's (--record),
    not a scratch file for the scenario's checks (removed after: never shown as a recording)."""
    try:  # a signal: run_graph stops every node on the way out, mars-deploy's main says so
        v = run_graph(
            cfg=cfg,
            record=record,
            rtf=args.rtf,
            fault=args.fault,
            domain_id=args.domain_id,
            timeout=(scenario.timeout if scenario else None) or args.timeout,
            log_dir=args.logs,
            share_domain=args.share_domain,
            dds_profile=profile,
            recorder_node=args.recorder_node,
        )
    except GraphError as exc:
        print(f"mars-deploy graph: error: {exc}", file=sys.stderr)
        tb = (exc.error or {}).get("traceback")
        if tb:
            print(tb, file=sys.stderr)
        if args.json and exc.error is not None:
            print(json.dumps({"error": exc.error}, indent=2))
        return 1
    met = True
    if scenario is not None:
        from sim_core.trace import recording_trace

        from .fsil import judge

        trace, why = recording_trace(record) if scenario.expect.needs_trace else (None, None)
        error = (v.get("error") or {}).get("text")
        if why and not error:  # an error's recording is cut short: the error is what to say
            met, message, misses = False, f"its events and signals could not be checked: {why}", []
        else:
            met, message, misses = judge(scenario.expect, v, error, trace)
        v["scenario"] = {
            "name": scenario.name,
            "expect": scenario.expect.to_dict(),
            "met": met,
            "misses": [m.to_dict() for m in misses],
        }
    code = 0 if met else 1
    if not kept_record:  # the scratch recording of the checks goes with the command
        v["graph"]["recording"] = None
    if args.json:
        print(json.dumps(v, indent=2))
        return code
    if scenario is not None:
        print(f"scenario {scenario.name}: " + (f"met: {message}" if met else f"NOT MET: {message}"))
    m = v.get("margins", {})
    lt = {k: ("-" if x is None else f"{x:.3f} s") for k, x in v.get("lock_time", {}).items()}
    rt = {k: ("-" if x is None else f"{x:.3f} s") for k, x in v.get("release_time", {}).items()}
    print(
        f"monitor verdict: {v['status'].upper()}"
        + (f" ({v['failure_reason']})" if v.get("failure_reason") else "")
        + f"; margins load factor {m.get('load_factor', float('nan')):+.3f}, hinge moment "
        f"{m.get('hinge_moment', float('nan')):+.3f} N m, wing bending "
        f"{m.get('wing_bending', float('nan')):+.3f} N m; released right {rt.get('right')}, "
        f"left {rt.get('left')}; locked right {lt.get('right')}, left {lt.get('left')}"
    )
    g = v["graph"]
    logs = g["logs"] or "not kept (--logs DIR keeps them)"
    print(
        f"graph: domain {g['domain_id']}, run {g['run_id']}, {g['wall_time']:.1f} s wall, logs "
        f"{logs}; every node ran configuration {g['config_hash']}"
    )
    if g["recording"]:
        print(f"recording: {g['recording']}")
    if not met:
        print("mars-deploy graph: the scenario's expectation is not met", file=sys.stderr)
    return code
