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
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

NODES = ("monitor", "recorder", "release_sequencer", "simulator")
MODULES = {
    "simulator": "marsdeploy_ros.simulator_node",
    "release_sequencer": "marsdeploy_ros.sequencer_node",
    "monitor": "marsdeploy_ros.monitor_node",
    "recorder": "marsdeploy_ros.recorder_node",
}


def data_file(name: str) -> Path:
    return Path(str(resources.files("marsdeploy_ros") / "data" / name))


def dds_environment(domain_id: int | None = None, env: dict | None = None) -> dict:
    """The environment for a loopback-only graph: Fast DDS, the shipped profile, a domain ID."""
    e = dict(os.environ if env is None else env)
    e.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    e.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(data_file("fastdds_loopback.xml")))
    if domain_id is not None:
        e["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in e:
        e["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ time.time_ns()).randint(10, 200))
    e["PYTHONUNBUFFERED"] = "1"
    return e


def _ros_args(params: dict) -> list[str]:
    out = []
    for k, v in params.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, list):
            text = "[" + ",".join(f"'{x}'" for x in v) + "]"
        elif isinstance(v, str):
            text = v if v else "''"
        else:
            text = repr(v)
        out += ["-p", f"{k}:={text}"]
    return out


class Graph:
    """The running graph: four processes with their logs."""

    def __init__(self, params: dict[str, dict], params_file: Path, env: dict, log_dir: Path,
                 nodes: tuple[str, ...] = NODES):  # fmt: skip
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        for name in nodes:
            self.logs[name] = log_dir / f"{name}.log"
            fh = open(self.logs[name], "w")
            cmd = [sys.executable, "-m", MODULES[name], "--ros-args", "--params-file",
                   str(params_file), *_ros_args(params.get(name, {}))]  # fmt: skip
            self.procs[name] = subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
            fh.close()

    def wait(self, name: str, timeout: float, watch: bool = False) -> int | None:
        """Wait for one node to exit; with ``watch``, give up as soon as another node fails."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            code = self.procs[name].poll()
            if code is not None:
                return code
            if watch and self.failed():
                return None
            time.sleep(0.02)
        return None

    def failed(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() not in (None, 0)}

    def stop(self, name: str, grace: float = 5.0) -> int:
        p = self.procs[name]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        return p.returncode

    def stop_all(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name)

    def tail(self, name: str, lines: int = 20) -> str:
        text = self.logs[name].read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])


def run_graph(F: float | None = None, T_SR: float | None = None, T_SL: float | None = None,
              record: str | None = None, rtf: float = 0.0, config: str | None = None,
              overrides: list[str] | None = None, fault: str = "none",
              domain_id: int | None = None, timeout: float = 300.0, rate_hz: float | None = None,
              log_dir: str | None = None, extra: dict | None = None) -> dict:  # fmt: skip
    """Run one deployment through the graph; returns the monitor's verdict (plus run details).

    Raises RuntimeError if the graph did not produce a verdict in time.
    """
    overrides = [o for o in (overrides or []) if o]
    log_path = Path(log_dir or tempfile.mkdtemp(prefix="marsdeploy-graph-"))
    log_path.mkdir(parents=True, exist_ok=True)
    verdict_file = log_path / "verdict.json"
    if verdict_file.exists():
        verdict_file.unlink()
    common = {"config_file": str(Path(config).resolve()) if config else ""}
    sim = {**common, "real_time_factor": float(rtf), "overrides": overrides or [""]}
    if F is not None:
        sim["F"] = float(F)
    if rate_hz is not None:
        sim["rate_hz"] = float(rate_hz)
    seq = {**common, "fault": fault}
    if T_SR is not None:
        seq["T_SR"] = float(T_SR)
    if T_SL is not None:
        seq["T_SL"] = float(T_SL)
    wait_for = ["release_sequencer", "monitor"] + (["recorder"] if record else [])
    sim["wait_for"] = wait_for
    mon = {
        **common,
        "overrides": overrides or [""],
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
            raise RuntimeError(f"no verdict within {timeout:g} s (nodes that failed: {bad}){logs}")
        if record:
            if graph.wait("recorder", 30.0) is None:
                graph.stop("recorder")
        graph.wait("simulator", 10.0)
    finally:
        graph.stop_all()
    verdict = json.loads(verdict_file.read_text())
    verdict["graph"] = {"domain_id": int(env["ROS_DOMAIN_ID"]), "logs": str(log_path),
                        "recording": str(Path(record).resolve()) if record else None,
                        "wall_time": time.monotonic() - t0,
                        "exit_codes": {n: p.returncode for n, p in graph.procs.items()}}  # fmt: skip
    return verdict


# ---- the mars-deploy sub-command ---------------------------------------------------------------
def register(sub: argparse._SubParsersAction):
    p = sub.add_parser("graph", help="run a deployment through the ROS 2 node graph",
                       description=__doc__.split("\n")[0])  # fmt: skip
    p.add_argument("--F", type=float, default=None, help="deployment torque scale (config default)")
    p.add_argument("--t-sr", dest="T_SR", type=float, default=None, help="right-wing delay, s")
    p.add_argument("--record", metavar="FILE", help="record every topic to this MCAP file")
    p.add_argument("--rtf", type=float, default=0.0, help="real-time factor (0 = fast as possible)")
    p.add_argument("--config", metavar="FILE")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE")  # fmt: skip
    p.add_argument("--fault", default="none", choices=["none", "both_at_once", "never_right"],
                   help="fault injected into the release sequencer")  # fmt: skip
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random)")
    p.add_argument("--timeout", type=float, default=300.0, help="s to wait for the verdict")
    p.add_argument("--logs", metavar="DIR", help="keep the node logs here")
    p.add_argument("--json", action="store_true", help="print the verdict as JSON")
    return cmd_graph


def cmd_graph(args: argparse.Namespace) -> int:
    from sim_core.config import ConfigError, load_config, parse_set

    if args.rtf < 0:
        raise ConfigError(f"--rtf must be >= 0, got {args.rtf}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ConfigError(f"--domain-id must lie in 0..232, got {args.domain_id}")
    over = parse_set(args.overrides)
    if args.F is not None:
        over["deployment.F"] = args.F
    if args.T_SR is not None:
        over["deployment.T_SR"] = args.T_SR
    load_config(args.config, over)  # validate before starting anything
    if args.record:
        rec = Path(args.record)
        if not rec.parent.exists():
            raise ConfigError(f"--record: directory '{rec.parent}' does not exist")
    v = run_graph(F=args.F, T_SR=args.T_SR, record=args.record, rtf=args.rtf, config=args.config,
                  overrides=args.overrides, fault=args.fault, domain_id=args.domain_id,
                  timeout=args.timeout, log_dir=args.logs)  # fmt: skip
    if args.json:
        print(json.dumps(v, indent=2))
        return 0
    m = v.get("margins", {})
    lt = {k: ("-" if x is None else f"{x:.3f} s") for k, x in v.get("lock_time", {}).items()}
    rt = {k: ("-" if x is None else f"{x:.3f} s") for k, x in v.get("release_time", {}).items()}
    print(f"monitor verdict: {v['status'].upper()}"
          + (f" ({v['failure_reason']})" if v.get("failure_reason") else "")
          + f"; margins load factor {m.get('load_factor', float('nan')):+.3f}, hinge moment "
          f"{m.get('hinge_moment', float('nan')):+.3f} N m, wing bending "
          f"{m.get('wing_bending', float('nan')):+.3f} N m; released right {rt.get('right')}, "
          f"left {rt.get('left')}; locked right {lt.get('right')}, left {lt.get('left')}")  # fmt: skip
    g = v["graph"]
    print(f"graph: domain {g['domain_id']}, {g['wall_time']:.1f} s wall, logs in {g['logs']}")
    if g["recording"]:
        print(f"recording: {g['recording']}")
    return 0
