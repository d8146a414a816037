"""The graph's node processes: the loopback DDS environment of a run (its own domain, its run id),
starting the four nodes (or a replacement command for one) as separate processes with their
logs, stopping every one of them whatever happens, what a dead node left in its log, and the one
configuration resolution of a run. Used by ``mars-deploy graph`` and ``mars-deploy fsil``."""

from __future__ import annotations

import atexit
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from importlib import resources
from pathlib import Path

from sim_core.interface import names as N
from sim_core.interface.dds import (
    DomainBusyError,
    DomainLease,
    lease_domain,
    loopback_environment,
    requested_domain,
)

NODES = ("monitor", "recorder", "release_sequencer", "simulator")
MODULES = {
    "simulator": "marsdeploy_ros.simulator_node",
    "release_sequencer": "marsdeploy_ros.sequencer_node",
    "monitor": "marsdeploy_ros.monitor_node",
    "recorder": "marsdeploy_ros.recorder_node",
}
STOP_GRACE_S = 5.0  # s a node gets after SIGINT to close its files before it is killed
# A node given this signal writes the stack of every one of its threads to its log
# (faulthandler, common.run_node): what a flight software stuck in its step was doing
STACK_SIGNAL = signal.SIGUSR1
STACK_WAIT_S = 2.0  # s to wait for the stacks to reach the log
SCENARIO_ERROR_EXIT = 3  # the simulator's exit code when a scenario ended as an error


# Every node process this process started, until it is reaped: whatever path a run takes to its
# end (a signal between two scenarios, a graph being started or stopped when it comes), what is
# left is killed before this process exits (kill_leftovers, at exit), so "every node stopped" is
# true when it is said. A process killed with SIGKILL runs no exit code: then each node's
# parent-death signal ends it (_pdeathsig_prefix) and its own closing limit (common.CLOSE_LIMIT_S).
_STARTED: dict[int, subprocess.Popen] = {}
_STARTED_LOCK = threading.Lock()


def kill_leftovers() -> list[int]:
    """SIGKILL the process group of every node this process started that is still alive, and
    reap it; returns their pids (empty when every graph stopped its own)."""
    with _STARTED_LOCK:
        procs = list(_STARTED.values())
        _STARTED.clear()
    left = [p for p in procs if p.poll() is None]  # not reaped: its pid is still its own
    for p in left:
        _signal_group(p, signal.SIGKILL)  # a node's own children too
    for p in left:
        p.wait()
    return [p.pid for p in left]


atexit.register(kill_leftovers)


def data_file(name: str) -> Path:
    return Path(str(resources.files("marsdeploy_ros") / "data" / name))


def dds_environment(
    domain_id: int | None = None, env: dict | None = None, profile: str | None = None
) -> dict:
    """The environment of a loopback-only participant (sim_core.interface.dds): Fast DDS, the
    shipped profile unless ``profile`` or the environment names another, ``domain_id`` if given."""
    e = loopback_environment(env, domain_id, profile)
    e["PYTHONUNBUFFERED"] = "1"
    return e


def new_run_id() -> str:
    """A run's id: 12 hex digits, random (contract.RUN_KEY)."""
    return uuid.uuid4().hex[:12]


def take_domain(domain_id: int | None, share: bool):
    """The run's domain lease: ``domain_id`` (or an exported ROS_DOMAIN_ID) if free, else a
    ConfigError (exit 2) unless ``share``; without either, a free random one."""
    from sim_core.config import ConfigError

    try:
        requested = domain_id if domain_id is not None else requested_domain()
        return lease_domain(requested, share)
    except (DomainBusyError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


def _pdeathsig_prefix() -> list[str]:
    """A prefix that makes a child die with the thread that started it, even when this process
    is killed with SIGKILL (util-linux setpriv --pdeathsig, Linux); empty where unavailable."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "TERM", "--"] if setpriv else []


def _ros_args(params: dict) -> list[str]:
    out = []
    for k, v in params.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, list):
            text = "[" + ",".join(f"'{x}'" for x in v) + "]"
        elif isinstance(v, str):  # quoted: rcl reads the value as YAML, so '507827936062'
            text = "'" + v.replace("'", "''") + "'"  # (a run id) would else be an integer
        else:
            text = repr(v)
        out += ["-p", f"{k}:={text}"]
    return out


def _signal_text(signum: int) -> str:
    """``signal 9 (SIGKILL)``: a signal by number and name."""
    try:
        return f"signal {signum} ({signal.Signals(signum).name})"
    except ValueError:
        return f"signal {signum}"


class Graph:
    """The running graph: one process (and process group) per node, each with its log."""

    def __init__(
        self,
        params: dict[str, dict],
        params_file: Path,
        env: dict,
        log_dir: Path,
        nodes: tuple[str, ...] = NODES,
        commands: dict[str, list[str]] | None = None,
        log_suffix: str = "",
        persistent: tuple[str, ...] = (),
    ):
        """``commands``: a node's process replaced by this command (e.g. an external flight
        software as the release_sequencer), started with the same environment. ``persistent``:
        the nodes that run until they are stopped (a suite's job: all but the simulator, which
        ends the suite), whose exit is a death whatever its code. Every process is the leader of
        its own process group (so its children stop with it) and dies with the thread that
        started it."""
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.commands = dict(commands or {})
        self.persistent = frozenset(persistent)
        self.died: dict[str, int] | None = None  # failed() as stop_all found it
        self.started = time.monotonic()
        prefix = _pdeathsig_prefix()
        try:
            for name in nodes:
                self.logs[name] = log_dir / f"{name}{log_suffix}.log"
                cmd = (commands or {}).get(name) or [
                    sys.executable,
                    "-m",
                    MODULES[name],
                    "--ros-args",
                    "--params-file",
                    str(params_file),
                    *_ros_args(params.get(name, {})),
                ]
                with open(self.logs[name], "w") as fh, _STARTED_LOCK:
                    self.procs[name] = subprocess.Popen(
                        [*prefix, *cmd],
                        env=env,
                        stdout=fh,
                        stderr=subprocess.STDOUT,
                        stdin=subprocess.DEVNULL,
                        start_new_session=True,
                    )
                    _STARTED[self.procs[name].pid] = self.procs[name]
        except BaseException:
            self.stop_all()
            raise

    def wait(self, name: str, timeout: float, watch: bool = False, stop=None) -> int | None:
        """Wait for one node to exit; with ``watch``, give up as soon as another node fails;
        ``stop`` (a threading.Event) ends the wait early. None: it did not exit."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            code = self.procs[name].poll()
            if code is not None:
                return code
            if watch and self.failed():
                return None
            if stop is not None and stop.is_set():
                return None
            time.sleep(0.02)
        return None

    def failed(self) -> dict[str, int]:
        """The nodes that have exited when they should not have: with a non-zero code (a
        node's own end is 0), or at all for a persistent one."""
        out = {}
        for n, p in self.procs.items():
            code = p.poll()
            if code is not None and (code != 0 or n in self.persistent):
                out[n] = code
        return out

    def stop(self, name: str, grace: float = STOP_GRACE_S) -> int:
        """SIGINT to the node's process group, SIGKILL after ``grace`` s."""
        p = self.procs[name]
        if p.poll() is None:
            _signal_group(p, signal.SIGINT)
            try:
                p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.wait()
        _signal_group(p, signal.SIGKILL)  # whatever the node itself started
        return p.returncode

    def stop_all(self) -> None:
        """Stop every node: SIGINT to all at once, then SIGKILL what is left after the grace.
        ``died`` keeps the nodes that had died before (a stopped node's exit is not a death)."""
        if self.died is None:
            self.died = self.failed()
        live = [p for p in self.procs.values() if p.poll() is None]
        for p in live:
            _signal_group(p, signal.SIGINT)
        deadline = time.monotonic() + STOP_GRACE_S
        for p in live:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs.values():
            _signal_group(p, signal.SIGKILL)
            if p.poll() is None:
                p.wait()
        with _STARTED_LOCK:
            for p in self.procs.values():
                _STARTED.pop(p.pid, None)

    def stacks(self, name: str) -> str:
        """The stack of every thread of node ``name`` now (STACK_SIGNAL: the node writes them to
        its log; what it added is returned, '' when the node is gone, runs a program of the
        user's in its place, or wrote nothing within STACK_WAIT_S)."""
        p = self.procs.get(name)
        if p is None or p.poll() is not None or name in self.commands:
            return ""  # a user's program may not take the signal (its default ends it)
        log = self.logs[name]
        start = log.stat().st_size if log.exists() else 0
        try:
            os.kill(p.pid, STACK_SIGNAL)
        except ProcessLookupError:
            return ""
        deadline = time.monotonic() + STACK_WAIT_S
        size, steady = start, 0
        while time.monotonic() < deadline:  # until the dump has stopped growing
            time.sleep(0.05)
            now = log.stat().st_size
            steady = steady + 1 if now == size and now > start else 0
            size = now
            if steady >= 4:
                break
        with open(log, "rb") as fh:
            fh.seek(start)
            return fh.read().decode(errors="replace")

    def tail(self, name: str, lines: int = 20) -> str:
        try:
            text = self.logs[name].read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(text[-lines:])

    def died_text(self, name: str, what: str) -> str:
        """How the death of process ``name`` is told (``what``: its exit code or signal)."""
        if name in self.commands:  # a program of the user's in the node's place
            prog = shlex.join(self.commands[name])
            return f"the external '{name}' ({prog}) ended ({what}) while the graph ran"
        return f"node '{name}' died ({what})"

    def death(self, name: str) -> dict:
        """The error of a node that exited when it should not have (names.NODE_DIED): its exit
        code and, from its log, the exception it raised (type, message, file:line)."""
        code = self.procs[name].poll()
        what = f"exit code {code}" if code is None or code >= 0 else _signal_text(-code)
        log = self.logs[name].read_text(errors="replace") if self.logs[name].exists() else ""
        tb = python_traceback(log)
        text = self.died_text(name, what)
        if tb:
            text += f": {tb['type']}: {tb['message']}" + (
                f" ({tb['where']})" if tb["where"] else ""
            )
        else:  # a bad parameter (common.run_node: exit 2) names itself on its last line
            bad = [ln for ln in log.splitlines() if ln.startswith("error: parameter ")]
            if bad:
                text += f": {bad[-1].removeprefix('error: ')}"
        return N.run_error(
            N.NODE_DIED, text, node=name, exit_code=code, **(tb or {}), log=self.tail(name, 40)
        )


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


_FRAME = re.compile(r'^\s*File "(?P<file>[^"]+)", line (?P<line>\d+), in (?P<func>.+)$')


_STACK_FRAME = re.compile(r'^\s*File "(?P<file>[^"]+)", line (?P<line>\d+) in (?P<func>.+)$')


def stuck_at(stacks: str) -> str:
    """Where the user's code was in a faulthandler dump (:meth:`Graph.stacks`): the most recent
    frame, in the thread that took the signal first, then in the others, that is neither in
    Python's library and the installed packages nor in this project's own packages
    ('file:line in function'; '' when none is)."""
    from sim_core.sequencers import is_library_file

    ours = tuple(str(Path(m.__file__).resolve().parent) for m in _own_packages())
    blocks = re.split(r"\n(?=(?:Current thread|Thread) 0x)", stacks)
    blocks.sort(key=lambda b: not b.lstrip().startswith("Current thread"))
    for block in blocks:
        for line in block.splitlines():
            m = _STACK_FRAME.match(line)
            if m and not is_library_file(m["file"]) and not m["file"].startswith(ours):
                return f"{m['file']}:{m['line']} in {m['func']}"
    return ""


def _own_packages():
    import marsdeploy_ros
    import sim_core

    return (sim_core, marsdeploy_ros)


def python_traceback(log: str) -> dict | None:
    """The last Python traceback in a log: {type, message, where (the innermost frame outside
    Python's library and the installed packages, as sequencers.code_location), traceback}."""
    start = log.rfind("Traceback (most recent call last):")
    if start < 0:
        return None
    lines = log[start:].splitlines()
    frames, end = [], len(lines)
    for i, line in enumerate(lines[1:], 1):
        m = _FRAME.match(line)
        if m:
            frames.append(m.groupdict())
        elif not line.startswith(" ") and frames:
            end = i + 1
            break
    last = lines[end - 1] if end - 1 < len(lines) else ""
    typ, _, message = last.partition(": ")
    from sim_core.sequencers import is_library_file

    mine = [f for f in frames if not is_library_file(f["file"])]
    f = (mine or frames or [None])[-1]
    where = f"{f['file']}:{f['line']} in {f['func']}" if f else ""
    return {
        "type": typ.strip(),
        "message": message.strip(),
        "where": where,
        "traceback": "\n".join(lines[:end]),
    }


class GraphError(RuntimeError):
    """The graph produced no verdict, or its nodes did not all run the requested configuration.
    ``error``: the run error (names.run_error) when the run ended as one."""

    def __init__(self, message: str, error: dict | None = None):
        super().__init__(message)
        self.error = error


class RunDirectory:
    """Where a run's logs go: ``log_dir`` if given (kept), else a temporary directory that is
    removed at the end unless the run went wrong (then kept, and its path said)."""

    def __init__(self, log_dir: str | None, prefix: str):
        self.keep = log_dir is not None
        self.path = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix=prefix))
        self.path.mkdir(parents=True, exist_ok=True)

    def finish(self, ok: bool) -> str | None:
        """Remove a temporary directory of a run that went right; the path kept, else None."""
        if self.keep or not ok:
            return str(self.path)
        shutil.rmtree(self.path, ignore_errors=True)
        return None


def resolve_config(
    config: str | None = None,
    overrides: list[str] | None = None,
    F: float | None = None,
    T_SR: float | None = None,
    T_SL: float | None = None,
    preset: str | None = None,
    scenario=None,
):
    """The one configuration of a graph run (sim_core.scenario.run_config, as every command's):
    defaults, the preset, the file, the scenario, then the overrides and the shorthands F / T_SR
    / T_SL (each only an override of its deployment.* key)."""
    from sim_core.config import parse_set
    from sim_core.scenario import run_config

    over = parse_set([o for o in (overrides or []) if o])
    for key, value in (("deployment.F", F), ("deployment.T_SR", T_SR), ("deployment.T_SL", T_SL)):
        if value is not None:
            over[key] = float(value)
    return run_config(scenario, preset=preset, config=config, overrides=over)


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


RTF_MAX = 1000.0  # the simulator node's real_time_factor bound


def check_run_options(rtf: float, domain_id: int | None, timeout: float | None = None) -> None:
    """ConfigError (exit 2), before anything starts, for a real-time factor that is not a number
    in [0, RTF_MAX], a domain id outside what Fast DDS takes, or a timeout that is not a number
    of seconds in (0, TIMEOUT_MAX_S]."""
    import math

    from sim_core.config import ConfigError
    from sim_core.interface.dds import check_domain_id
    from sim_core.scenario import TIMEOUT_MAX_S

    if not (math.isfinite(rtf) and 0 <= rtf <= RTF_MAX):
        raise ConfigError(
            f"--rtf must be a number in [0, {RTF_MAX:g}] (0: as fast as possible), got {rtf}"
        )
    if domain_id is not None:
        try:
            check_domain_id(domain_id)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    if timeout is not None and not (math.isfinite(timeout) and 0 < timeout <= TIMEOUT_MAX_S):
        raise ConfigError(
            f"--timeout must be a number of seconds in (0, {TIMEOUT_MAX_S:g}], got {timeout}"
        )


def check_command(cmd: list[str]) -> None:
    """ConfigError (exit 2) for a --sequencer-cmd whose program cannot be found or run."""
    from sim_core.config import ConfigError

    prog = cmd[0]
    path = shutil.which(prog)
    if path is None:
        why = "not found" if not Path(prog).exists() else "not executable"
        raise ConfigError(f"--sequencer-cmd: program '{prog}' {why}")


def add_dds_options(p, what: str) -> None:
    """--domain-id, --share-domain and --dds-profile (graph, fsil)."""
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help=f"{what} (default: a free one; an exported ROS_DOMAIN_ID is used if free); a "
        "domain in use is refused",
    )
    p.add_argument(
        "--share-domain",
        action="store_true",
        help="take the requested domain even if other DDS participants use it (e.g. your own "
        "ROS tools); every run's messages still carry its id",
    )
    p.add_argument(
        "--dds-profile",
        metavar="FILE",
        help="a Fast DDS profile of your own instead of the shipped loopback-only one (e.g. to "
        "run across a network)",
    )


def check_dds_profile(path: str | None) -> str | None:
    """The run's Fast DDS profile (sim_core.interface.dds.chosen_profile): ``--dds-profile``,
    else an exported one, each checked; None: the loopback profile. ConfigError (exit 2) for one
    that cannot be used."""
    from sim_core.config import ConfigError
    from sim_core.interface.dds import ProfileError, chosen_profile

    try:
        return chosen_profile(path)
    except ProfileError as exc:
        raise ConfigError(str(exc)) from None


__all__ = [
    "MODULES",
    "NODES",
    "DomainLease",
    "Graph",
    "GraphError",
    "RunDirectory",
    "add_dds_options",
    "check_command",
    "check_dds_profile",
    "check_run_options",
    "config_disagreement",
    "data_file",
    "dds_environment",
    "new_run_id",
    "python_traceback",
    "resolve_config",
    "take_domain",
]
