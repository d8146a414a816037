"""``mars-deploy graph``: start the four nodes as separate processes (as ``ros2 launch`` would),
wait for the monitor's verdict, print it, and stop the graph.

Separate processes, not one executor: the nodes then talk over real DDS exactly as in a launched
graph (and as a user's replacement flight software would), and a stalled or crashed node cannot
take the others down. DDS stays on 127.0.0.1 through the shipped Fast DDS profile unless
FASTRTPS_DEFAULT_PROFILES_FILE points elsewhere; each run gets its own ROS_DOMAIN_ID unless one is
set.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

from .processes import (  # noqa: F401  (re-exported: the graph's API)
    MODULES,
    NODES,
    Graph,
    GraphError,
    check_run_options,
    config_disagreement,
    data_file,
    dds_environment,
    resolve_config,
)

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
) -> dict:
    """Run one deployment through the graph; returns the monitor's verdict (plus run details).

    ``cfg``, an already resolved sim_core Config, is used as it is (``config``, ``overrides``,
    ``F``, ``T_SR``, ``T_SL`` then must not be given); otherwise the configuration is resolved
    once here (:func:`resolve_config`). It is written whole to
    ``config.yaml`` in the log directory, and that one file is every node's ``config_file``. The
    nodes report the hash of what they loaded; the run fails (GraphError) if any differs from the
    resolved configuration's, or if the graph produced no verdict in time.
    """
    from sim_core.config import config_hash, resolved_yaml
    from sim_core.fileio import atomic_write_text

    if cfg is None:
        cfg = resolve_config(config, overrides, F, T_SR, T_SL)
    elif config or overrides or any(v is not None for v in (F, T_SR, T_SL)):
        raise ValueError("run_graph: pass either cfg or config/overrides/F/T_SR/T_SL, not both")
    cfg = with_fault(cfg, fault)
    expected_hash = config_hash(cfg)
    log_path = Path(log_dir or tempfile.mkdtemp(prefix="marsdeploy-graph-"))
    log_path.mkdir(parents=True, exist_ok=True)
    config_file = log_path / "config.yaml"
    atomic_write_text(
        config_file,
        "# the resolved configuration of this graph run (every key)\n" + resolved_yaml(cfg),
    )
    verdict_file = log_path / "verdict.json"
    if verdict_file.exists():
        verdict_file.unlink()
    common = {"config_file": str(config_file)}
    sim = {**common, "real_time_factor": float(rtf)}
    if rate_hz is not None:
        sim["rate_hz"] = float(rate_hz)
    seq = dict(common)
    wait_for = ["release_sequencer", "monitor"] + (["recorder"] if record else [])
    sim["wait_for"] = wait_for
    mon = {
        **common,
        "verdict_file": str(verdict_file),
        "wait_for_subscribers": 1 if record else 0,
    }
    rec = {"output": str(Path(record).resolve()) if record else str(log_path / "unused.mcap")}
    params = {"simulator": sim, "release_sequencer": seq, "monitor": mon, "recorder": rec}
    for node, p in (extra or {}).items():
        params.setdefault(node, {}).update(p)
    env = dds_environment(domain_id)
    nodes = tuple(n for n in NODES if record or n != "recorder")
    graph = Graph(params, data_file("deployment.yaml"), env, log_path, nodes)
    t0 = time.monotonic()
    try:
        code = graph.wait("monitor", timeout, watch=True)
        if code is None or not verdict_file.exists():
            bad = graph.failed()
            logs = "".join(f"\n--- {n} log:\n{graph.tail(n)}" for n in (bad or graph.procs))
            raise GraphError(f"no verdict within {timeout:g} s (nodes that failed: {bad}){logs}")
        if record:
            if graph.wait("recorder", 30.0) is None:
                graph.stop("recorder")
        graph.wait("simulator", 10.0)
    finally:
        graph.stop_all()
    verdict = json.loads(verdict_file.read_text())
    verdict["graph"] = {
        "domain_id": int(env["ROS_DOMAIN_ID"]),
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
    return verdict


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
    p.add_argument("--rtf", type=float, default=0.0, help="real-time factor (0 = fast as possible)")
    p.add_argument("--config", metavar="FILE", help="YAML file overriding the shipped defaults")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable); every node gets the same",
    )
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
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random)")
    p.add_argument("--timeout", type=float, default=300.0, help="s to wait for the verdict")
    p.add_argument("--logs", metavar="DIR", help="keep the node logs here")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    from .fsil import register_fsil

    return {"graph": cmd_graph, "fsil": register_fsil(sub)}


def cmd_graph(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError

    check_run_options(args.rtf, args.domain_id)
    cfg = resolve_config(args.config, args.overrides, args.F, args.T_SR)  # bad input: exit 2
    scenario = None
    if args.scenario:
        from sim_core.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        cfg = scenario.config(cfg)
    if args.record:
        rec = Path(args.record)
        if not rec.parent.exists():
            raise ConfigError(f"--record: directory '{rec.parent}' does not exist")
    try:
        v = run_graph(
            cfg=cfg,
            record=args.record,
            rtf=args.rtf,
            fault=args.fault,
            domain_id=args.domain_id,
            timeout=args.timeout,
            log_dir=args.logs,
        )
    except GraphError as exc:
        print(f"mars-deploy graph: error: {exc}", file=sys.stderr)
        return 1
    if scenario is not None:
        from .fsil import judge

        met, message = judge(scenario.expect, v, None)
        v["scenario"] = {
            "name": scenario.name,
            "expect": dataclasses.asdict(scenario.expect),
            "met": met,
        }
    if args.json:
        print(json.dumps(v, indent=2))
        return 0
    if scenario is not None:
        exp = scenario.expect.status
        print(f"scenario {scenario.name}: expected {exp}, {'met' if met else 'NOT met'}: {message}")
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
    print(
        f"graph: domain {g['domain_id']}, {g['wall_time']:.1f} s wall, logs in {g['logs']}; "
        f"every node ran configuration {g['config_hash']} ({g['config_file']})"
    )
    if g["recording"]:
        print(f"recording: {g['recording']}")
    return 0
