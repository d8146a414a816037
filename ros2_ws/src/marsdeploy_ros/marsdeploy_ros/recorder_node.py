"""recorder: records every topic of the graph to one MCAP file (ROS 2 profile, like rosbag2).

The graph's out-of-process recorder: every sample crosses DDS a second time into it. The graph
records in the simulator's process instead (``recording``: the simulator writes its own messages
as it publishes them and takes only the other nodes' few); this node records a graph it is not
part of (a flight software's own topics on a domain, a replay), and a suite recorded with
``recorder_node`` set, the same file message for message.

Subscriptions and the file are ``recording.Taps`` and ``recording.Recording``. SIGINT / SIGTERM
close the file cleanly; after SIGKILL the chunks already written stay readable.
"""

from __future__ import annotations

import json
import time

import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from sim_core.interface import contract as C
from sim_core.interface.mcap_writer import RecordingError

from . import qos as Q
from .common import (
    ParameterError,
    declare,
    declare_run,
    log_scenario,
    make_executor,
    of_this_run,
    run_node,
    tag,
)
from .recording import DROP, LATER, RECORD, Recording, Taps, classify, others_complete


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.output = declare(self, "output", "deployment.mcap", "MCAP file to write")
        discover = declare(self, "discover", True, "also record topics that appear later")
        self.stop_on_verdict = declare(
            self, "stop_on_verdict", True, "close the file once the monitor's verdict is recorded"
        )
        chunk = declare(self, "chunk_size", 65536, "MCAP chunk size, bytes")
        self.latch_timeout = declare(
            self,
            "latch_timeout",
            5.0,
            "s to wait at the end for late-matched latched topics",
            0.0,
            3600.0,
        )
        if chunk < 1024:
            raise ParameterError(f"parameter 'chunk_size' must be >= 1024, got {chunk}")
        self.chunk = chunk
        self.suite = declare(self, "suite", False, "one MCAP per /deployment/scenario")
        declare_run(self)
        self.recording: Recording | None = None
        self.scenario: str | None = None
        self.scenario_index: int | None = None  # the suite's scenario under way (SCENARIO)
        self.held: dict[str, list[tuple[str, bytes, int]]] = {}  # scenario id -> early reports
        if not self.suite:
            self.open(self.output)
        self.finished_counts: dict[str, int] | None = None  # what the simulator says it published
        self.finished_release: dict[str, float | None] = {}
        self.finished_commanded: list[str] | None = None
        self.verdict: dict | None = None
        self.done = False
        self.exit_code = 0
        self.taps = Taps(self, self.on_message, discover=discover)
        if self.suite:
            self.pub_status = self.create_publisher(String, C.RECORDER_STATUS, Q.EVENT_LOG)
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)

    def open(self, path: str) -> None:
        try:
            self.recording = Recording(path, self.chunk, writer_name=self.get_name())
        except RecordingError as exc:
            raise ParameterError(f"parameter 'output': {exc}") from None
        self.output = path
        self.finished_counts = None
        self.finished_release = {}
        self.finished_commanded = None
        self.verdict = None
        self.done = False

    def on_scenario(self, msg: String) -> None:
        """A suite's next scenario: a new file (the previous one was closed when complete)."""
        sc = json.loads(msg.data)
        if not of_this_run(self, sc, C.SCENARIO):
            return
        log_scenario(self, sc["id"])
        if self.recording is not None:
            self.get_logger().warn(f"closing the incomplete recording {self.output}")
            self.close()
        self.scenario, self.scenario_index = sc["id"], int(sc["index"])
        try:
            self.open(sc["record"])
        except ParameterError as exc:
            self.get_logger().error(f"scenario {self.scenario}: {exc}")
            return
        for topic, data, t in self.held.pop(self.scenario, []):
            self.write(topic, data, t)
        self.pub_status.publish(
            tag(self, {"scenario": self.scenario, "state": "open", "path": self.output})
        )

    def on_message(self, topic: str, data: bytes, now: int) -> None:
        """A received message (its receive time is its log time), recorded if it is this run's
        (this scenario's)."""
        where = classify(
            topic,
            data,
            lambda d, t: of_this_run(self, d, t),
            self.suite,
            self.scenario,
            self.scenario_index,
        )
        if (
            self.suite
            and topic == C.NODE_CONFIG
            and where != DROP
            and (where == LATER or self.recording is None)
        ):
            # a node may be ready for a scenario before this recorder has opened its file
            sid = json.loads(deserialize_message(data, String).data).get("scenario")
            self.held.setdefault(sid, []).append((topic, data, now))
            return
        if where != RECORD or self.recording is None:
            return  # another run's, an earlier scenario's, or between a suite's scenarios
        self.write(topic, data, now)

    def write(self, topic: str, data: bytes, now: int) -> None:
        self.taps.write(self.recording, topic, data, now)
        if topic == C.EVENTS:
            e = json.loads(deserialize_message(data, String).data)
            if e.get("kind") == "finished" and e.get("error") is not None:
                # the scenario ended as an error: no verdict comes; keep what was recorded
                self.get_logger().warn(f"the run ended as an error: {e['error'].get('text')}")
                if self.suite:
                    self.close()
                else:
                    self.done = True
                return
            if e.get("kind") == "finished":
                self.finished_counts = e.get("published", {})
                self.finished_release = e.get("release_time", {})
                self.finished_commanded = e.get("commanded")
        elif topic == C.VERDICT:
            self.verdict = json.loads(deserialize_message(data, String).data)
        if self.stop_on_verdict and self.verdict is not None and self.all_recorded():
            if not self.suite:
                self.done = True
            elif self.scenario_complete():
                counts = self.close()
                self.pub_status.publish(
                    tag(
                        self,
                        {
                            "scenario": self.scenario,
                            "state": "closed",
                            "path": self.output,
                            "counts": counts,
                        },
                    )
                )

    def scenario_complete(self) -> bool:
        """A suite's scenario is in the file (recording.others_complete over the wings the
        simulator's finished event says were commanded)."""
        commanded = self.finished_commanded
        if commanded is None:
            commanded = [w for w, t in self.finished_release.items() if t is not None]
        return others_complete(self.counts(), self.verdict, commanded)

    def all_recorded(self) -> bool:
        """Every message the simulator says it published is in the file."""
        if self.finished_counts is None:
            return False
        have = self.counts()
        return all(have.get(t, 0) >= n for t, n in self.finished_counts.items())

    def unrecorded_publishers(self) -> list[str]:
        """Subscribed topics that have a publisher in the graph but nothing recorded yet."""
        have = self.counts()
        return [t for t in self.taps.subs if not have.get(t) and self.count_publishers(t) > 0]

    def counts(self) -> dict[str, int]:
        return {} if self.recording is None else self.recording.counts()

    def close(self) -> dict[str, int]:
        if self.recording is None:
            return {}
        counts = self.recording.close(self.get_logger())
        self.recording = None
        return counts


def spin(node: Recorder) -> None:
    executor = make_executor("recorder")  # one executor for the whole run: cheap per callback
    executor.add_node(node)
    while rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.1)
    if node.suite:
        return
    # The monitor's last diagnostics may still be in flight, and a node whose writers this
    # recorder discovered late (e.g. the sequencer's latched release commands in a fast run)
    # delivers its transient-local history only once matched: wait until every subscribed topic
    # that has a publisher in the graph has been recorded, up to latch_timeout.
    t0 = time.monotonic()
    while rclpy.ok() and time.monotonic() - t0 < node.latch_timeout:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() - t0 >= 0.3 and not node.unrecorded_publishers():
            break


def main() -> None:
    raise SystemExit(run_node(Recorder, spin))


if __name__ == "__main__":
    main()
