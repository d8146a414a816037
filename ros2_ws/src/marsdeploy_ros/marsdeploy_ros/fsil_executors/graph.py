"""The ROS 2 node graph as a suite's executor (``mars-deploy fsil``'s default).

The graph starts once per job: the four node processes stay alive and the simulator conducts
the job's scenarios over the protocol topics of ``sim_core.interface.contract`` (SCENARIO,
NODE_CONFIG with the scenario id, VERDICT with the scenario id, RECORDER_STATUS, NODE_ERROR):
each scenario resets every node, the simulator runs it from t = 0 when all are ready, the monitor
publishes its verdict (and writes it to the scenario's verdict file), the simulator closes that
scenario's MCAP (written in its process: ``marsdeploy_ros.recording``; with ``recorder_node``
a recorder node writes it instead, every sample crossing DDS a second time). ``jobs`` graphs run in parallel, each on a ROS domain of its own, the scenarios
dealt out round-robin. After a scenario that ended as an error the graph is stopped and a new
one takes the scenarios after it.
"""

from __future__ import annotations

import threading
from pathlib import Path

from . import Executor, Job, dealt, supervise


class GraphExecutor(Executor):
    """``jobs`` node graphs side by side, each on its own leased domain (``domain_id`` + job
    number when given, else free ones). ``sequencer_cmd``: a program run as the release
    sequencer (an external flight software); ``extra``: node -> parameters of its own (tests);
    ``rtf``: the simulator's real-time factor (0: as fast as it goes); ``recorder_node``: record
    through the recorder node rather than in the simulator's process (the same files)."""

    kind = "graph"
    not_its_config = "the nodes did not all run"

    def __init__(
        self,
        jobs: int = 1,
        *,
        rtf: float = 0.0,
        sequencer_cmd: list[str] | None = None,
        domain_id: int | None = None,
        share_domain: bool = False,
        dds_profile: str | None = None,
        extra: dict | None = None,
        recorder_node: bool = False,
    ):
        self.jobs, self.rtf, self.sequencer_cmd = jobs, rtf, sequencer_cmd
        self.recorder_node = recorder_node
        self.domain_id, self.share_domain = domain_id, share_domain
        self.dds_profile, self.extra = dds_profile, extra
        self.leases: list = []

    def plan(self, entries: list[dict], work: Path) -> list[Job]:
        from ..processes import new_run_id, take_domain

        out = []
        for j, mine in enumerate(dealt(entries, self.jobs)):
            first = None if self.domain_id is None else self.domain_id + j
            lease = take_domain(first, self.share_domain)
            self.leases.append(lease)
            out.append(Job(j, mine, work / f"job{j}", lease.domain, new_run_id()))
        return out

    def close(self) -> None:
        for lease in self.leases:
            lease.release()
        self.leases = []

    def config_error(self, verdict: dict, expected_hash: str) -> str | None:
        """The NODE_CONFIG check: every node ran the scenario's configuration."""
        from ..processes import config_disagreement

        return config_disagreement(verdict, expected_hash)

    def run_job(self, job: Job, stop: threading.Event) -> None:
        from ..processes import SCENARIO_ERROR_EXIT, dds_environment

        env = dds_environment(job.domain, profile=self.dds_profile)
        record = any(e["record"] for e in job.entries)

        def start(remaining: list[dict], suite_file: Path, attempt: int):
            return self._graph(job, remaining, suite_file, attempt, record, env)

        supervise(
            job,
            start,
            stop,
            lead="simulator",
            normal_exit=SCENARIO_ERROR_EXIT,
            stacks_of=lambda graph: graph.stacks("release_sequencer"),
        )

    def _graph(self, job: Job, remaining, suite_file: Path, attempt: int, record: bool, env):
        """A graph for the ``remaining`` scenarios (in ``suite_file``), its logs suffixed by the
        attempt: the simulator ends when they are done, every other node runs until stopped."""
        from ..processes import Graph, data_file

        first = remaining[0]["config_file"]
        use_recorder = record and self.recorder_node
        wait_for = ["release_sequencer", "monitor"] + (["recorder"] if use_recorder else [])
        common = {"config_file": first, "suite": True, "run_id": job.run_id}
        params = {
            "simulator": {
                "config_file": first,
                "run_id": job.run_id,
                "real_time_factor": float(self.rtf),
                "suite_file": str(suite_file),
                "wait_for": wait_for,
                "publish_sensors": self.sequencer_cmd is not None,
                "record_scenarios": record and not self.recorder_node,
            },
            "release_sequencer": {**common, "suite_file": str(suite_file)},
            "monitor": {**common, "wait_for_subscribers": 1 if record else 0},
            "recorder": {
                "suite": True,
                "run_id": job.run_id,
                "output": str(job.work / "unused.mcap"),
            },
        }
        for node, p in (self.extra or {}).items():  # a node given a parameter of its own
            params.setdefault(node, {}).update(p)
        nodes = tuple(
            n
            for n in ("monitor", "recorder", "release_sequencer", "simulator")
            if use_recorder or n != "recorder"
        )
        commands = {"release_sequencer": self.sequencer_cmd} if self.sequencer_cmd else None
        suffix = f".{attempt}" if attempt else ""
        persistent = tuple(n for n in nodes if n != "simulator")
        return Graph(
            params, data_file("deployment.yaml"), env, job.work, nodes, commands, suffix, persistent
        )
