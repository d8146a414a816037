"""The graph's node processes: the loopback DDS environment, starting the four nodes (or a
replacement command for one) as separate processes with their logs, and the one configuration
resolution of a run. Used by ``mars-deploy graph`` and ``mars-deploy fsil``."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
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
    from sim_core.interface.dds import loopback_environment

    e = loopback_environment(env)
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

    def __init__(
        self,
        params: dict[str, dict],
        params_file: Path,
        env: dict,
        log_dir: Path,
        nodes: tuple[str, ...] = NODES,
        commands: dict[str, list[str]] | None = None,
    ):
        """``commands``: a node's process replaced by this command (e.g. an external flight
        software as the release_sequencer), started with the same environment."""
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        for name in nodes:
            self.logs[name] = log_dir / f"{name}.log"
            fh = open(self.logs[name], "w")
            cmd = (commands or {}).get(name) or [
                sys.executable,
                "-m",
                MODULES[name],
                "--ros-args",
                "--params-file",
                str(params_file),
                *_ros_args(params.get(name, {})),
            ]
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


class GraphError(RuntimeError):
    """The graph produced no verdict, or its nodes did not all run the requested configuration."""


def resolve_config(
    config: str | None = None,
    overrides: list[str] | None = None,
    F: float | None = None,
    T_SR: float | None = None,
    T_SL: float | None = None,
):
    """The one configuration of a graph run: defaults, the file, the overrides, then the
    shorthands F / T_SR / T_SL (each only an override of its deployment.* key)."""
    from sim_core.config import load_config, parse_set

    over = parse_set([o for o in (overrides or []) if o])
    for key, value in (("deployment.F", F), ("deployment.T_SR", T_SR), ("deployment.T_SL", T_SL)):
        if value is not None:
            over[key] = float(value)
    return load_config(config, over)


def config_disagreement(verdict: dict, expected_hash: str) -> str | None:
    """The NODE_CONFIG check of a verdict: None when the simulator, the release sequencer and the
    monitor all ran the configuration of ``expected_hash`` and the monitor found them agreeing,
    else what differs."""
    check = verdict.get("config") or {}
    confirmed = check.get("confirmed", {})
    wrong = [
        f"{n} ran configuration {confirmed.get(n)}"
        for n in ("simulator", "release_sequencer", "monitor")
        if confirmed.get(n) != expected_hash
    ]
    if wrong or not check.get("agree"):
        return "; ".join(wrong + check.get("problems", []))
    return None


def check_run_options(rtf: float, domain_id: int | None) -> None:
    """ConfigError (exit 2) for a negative real-time factor or a domain id outside 0..232."""
    from sim_core.config import ConfigError

    if rtf < 0:
        raise ConfigError(f"--rtf must be >= 0, got {rtf}")
    if domain_id is not None and not 0 <= domain_id <= 232:
        raise ConfigError(f"--domain-id must lie in 0..232, got {domain_id}")
