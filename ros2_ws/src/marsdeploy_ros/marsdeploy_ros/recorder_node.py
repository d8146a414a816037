"""recorder: records every topic of the graph to one MCAP file (ROS 2 profile, like rosbag2).

Subscriptions are raw (serialized CDR bytes), reliable and keep-all, so nothing is lost or
re-encoded; latched topics are subscribed transient-local so their last message is kept. Topics
that appear later are found by polling the graph (``discover``). Each channel is registered with
the QoS its publishers offer. SIGINT / SIGTERM close the file cleanly; after SIGKILL the chunks
already written stay readable.
"""

from __future__ import annotations

import json
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from sim_core.interface import contract as C
from sim_core.interface.mcap_writer import McapRos2Writer, RecordingError

from . import qos as Q
from .common import ParameterError, declare, run_node


def get_message(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    import importlib

    pkg, ns, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def _request_qos(latched: bool) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.output = declare(self, "output", "deployment.mcap", "MCAP file to write")
        self.discover = declare(self, "discover", True, "also record topics that appear later")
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
        try:
            self.writer = McapRos2Writer(self.output, chunk_size=chunk)
        except RecordingError as exc:
            raise ParameterError(f"parameter 'output': {exc}") from None
        self.writer.custom_data["recorder"] = "marsdeploy_ros"
        self.subs = {}
        self.types = {}
        self.finished_counts: dict[str, int] | None = None  # what the simulator says it published
        self.verdict_seen = False
        self.done = False
        self.exit_code = 0
        for topic, type_name, qos in Q.topic_table():
            self._subscribe(topic, type_name, qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        if self.discover:
            self.create_timer(0.5, self.poll_topics)

    def _subscribe(self, topic: str, type_name: str, latched: bool) -> None:
        if topic in self.subs:
            return
        msg_type = get_message(type_name)
        self.types[topic] = type_name
        self.subs[topic] = self.create_subscription(
            msg_type,
            topic,
            lambda data, topic=topic: self.on_message(topic, data),
            _request_qos(latched),
            raw=True,
        )

    def poll_topics(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if (
                topic in self.subs
                or not types
                or topic.startswith("/rosout")
                or topic == "/parameter_events"
            ):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            latched = bool(infos) and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
            )
            try:
                self._subscribe(topic, types[0], latched)
                self.get_logger().info(f"recording new topic {topic} ({types[0]})")
            except (ValueError, ModuleNotFoundError, AttributeError) as exc:
                self.get_logger().warn(f"cannot record {topic}: {exc}")

    def on_message(self, topic: str, data: bytes) -> None:
        now = time.time_ns()  # receive time is the log time
        if topic not in self.writer.topics:
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            self.writer.add_topic(topic, self.types[topic], offered)
        self.writer.write(topic, data, log_time_ns=now)
        if topic == C.EVENTS:
            e = json.loads(deserialize_message(data, String).data)
            if e.get("kind") == "finished":
                self.finished_counts = e.get("published", {})
        elif topic == C.VERDICT:
            self.verdict_seen = True
        if self.stop_on_verdict and self.verdict_seen and self.all_recorded():
            self.done = True

    def all_recorded(self) -> bool:
        """Every message the simulator says it published is in the file."""
        if self.finished_counts is None:
            return False
        have = self.counts()
        return all(have.get(t, 0) >= n for t, n in self.finished_counts.items())

    def unrecorded_publishers(self) -> list[str]:
        """Subscribed topics that have a publisher in the graph but nothing recorded yet."""
        have = self.counts()
        return [t for t in self.subs if not have.get(t) and self.count_publishers(t) > 0]

    def counts(self) -> dict[str, int]:
        return {t: v.count for t, v in self.writer.topics.items()}

    def close(self) -> None:
        self.writer.close()
        self.get_logger().info(f"wrote {self.output}: {json.dumps(self.counts())}")


def spin(node: Recorder) -> None:
    executor = SingleThreadedExecutor()  # one executor for the whole run: cheap per callback
    executor.add_node(node)
    while rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.1)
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
