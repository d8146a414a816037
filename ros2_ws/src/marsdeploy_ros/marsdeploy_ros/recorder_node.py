"""recorder: records every topic of the graph to one MCAP file (ROS 2 profile, like rosbag2).

Subscriptions are raw (serialized CDR bytes), reliable and keep-all, so nothing is lost or
re-encoded; latched topics are subscribed transient-local so their last message is kept. Topics
that appear later are found by polling the graph (``discover``). Each channel is registered with
the QoS its publishers offer. SIGINT / SIGTERM close the file cleanly; after SIGKILL the chunks
already written stay readable.

Besides what it receives, it writes the transforms of the aircraft (``/tf_static`` once when it
opens a file, ``/tf`` once per sample from the three recorded ``/truth/{A,B,C}/odom`` messages of
that stamp; ``contract.DERIVED_TOPIC_SPECS``), encoded by ``sim_core.interface`` (``cdr``,
``streams``: each odometry's pose read from its bytes, the /tf written in place): no node
publishes them live (``tf2_msgs`` is not among the PyPI message packages the graph is built on;
``make`` builds it for ``mcap replay`` alone).
"""

from __future__ import annotations

import json
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header, String

from sim_core.interface import contract as C
from sim_core.interface import messages as M
from sim_core.interface.cdr import encoder
from sim_core.interface.mcap_writer import McapRos2Writer, RecordingError, contract_qos
from sim_core.interface.streams import StreamEncoder, odometry_pose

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

SUITE_TOPICS = {t for t, _, _ in C.SUITE_TOPIC_SPECS}
DERIVED_TOPICS = {t for t, _, _ in C.DERIVED_TOPIC_SPECS}
ODOM_TOPICS = set(C.ODOM.values())
JSON_TOPICS = {C.NODE_CONFIG, C.EVENTS, C.VERDICT}  # tagged with their run (contract.RUN_KEY)
# marked with the scenario they answer (contract.SCENARIO_MARK): a late one of an earlier
# scenario, which the simulator drops, is not part of this scenario's recording either
MARKED_TOPICS = set(C.RELEASE.values())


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
        self.chunk = chunk
        self.suite = declare(self, "suite", False, "one MCAP per /deployment/scenario")
        declare_run(self)
        self.writer: McapRos2Writer | None = None
        self.streams = StreamEncoder()  # the derived /tf, serialized in place
        self.scenario: str | None = None
        self.scenario_index: int | None = None  # the suite's scenario under way (SCENARIO)
        self.held: dict[str, list[tuple[str, bytes, int]]] = {}  # scenario id -> early reports
        if not self.suite:
            self.open(self.output)
        self.subs = {}
        self.types = {}
        self.finished_counts: dict[str, int] | None = None  # what the simulator says it published
        self.finished_release: dict[str, float | None] = {}
        self.finished_commanded: list[str] | None = None
        self.verdict_seen = False
        self.verdict: dict = {}
        self.done = False
        self.exit_code = 0
        for topic, type_name, qos in Q.topic_table():
            self._subscribe(topic, type_name, qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        if self.discover:
            self.create_timer(0.5, self.poll_topics)
        if self.suite:
            self.pub_status = self.create_publisher(String, C.RECORDER_STATUS, Q.EVENT_LOG)
            self.create_subscription(String, C.SCENARIO, self.on_scenario, Q.LATCHED)

    def open(self, path: str) -> None:
        try:
            self.writer = McapRos2Writer(path, chunk_size=self.chunk)
        except RecordingError as exc:
            raise ParameterError(f"parameter 'output': {exc}") from None
        self.writer.custom_data["recorder"] = "marsdeploy_ros"
        self.output = path
        self.finished_counts = None
        self.finished_release: dict[str, float | None] = {}
        self.finished_commanded: list[str] | None = None
        self.verdict_seen = False
        self.verdict = {}
        self.done = False
        self.tf_pending: dict[tuple[int, int], dict[str, tuple]] = {}  # stamp -> body -> pose
        self.write_derived(
            C.TF_STATIC, encoder(C.TOPIC_TYPES[C.TF_STATIC])(M.tf_static()), time.time_ns()
        )

    def write_derived(self, topic: str, data: bytes, now: int) -> None:
        """Write a message this recorder makes itself (contract.DERIVED_TOPIC_SPECS)."""
        if topic not in self.writer.topics:
            self.writer.add_topic(topic, C.TOPIC_TYPES[topic], [contract_qos(topic)])
        self.writer.write(topic, data, log_time_ns=now)

    def derive_tf(self, data: bytes, now: int) -> None:
        """One body's odometry to its transform; once the three bodies of a sample (one odometry
        stamp) are in, one /tf message of them (A, B, C), logged when the last arrived and
        stamped with that log time: a display looks transforms up at its playback time, which
        in this recording is the receive time (the sample's sim time stays in its odometry).
        The pose is read from the CDR bytes (interface.streams.odometry_pose), not deserialized."""
        try:
            key, parent, child, position, rotation = odometry_pose(data)
        except ValueError:  # another encapsulation than rmw_fastrtps' little-endian CDR
            m = deserialize_message(data, Odometry)
            p, o = m.pose.pose.position, m.pose.pose.orientation
            key, parent, child = (
                (m.header.stamp.sec, m.header.stamp.nanosec),
                m.header.frame_id,
                m.child_frame_id,
            )
            position, rotation = (p.x, p.y, p.z), (o.w, o.x, o.y, o.z)
        got = self.tf_pending.setdefault(key, {})
        got[child] = (parent, child, position, rotation)
        if len(got) == len(C.BODY_FRAMES):
            del self.tf_pending[key]
            poses = [got[b] for b in C.BODY_FRAMES]
            self.write_derived(C.TF, self.streams.tf_message(poses, now), now)

    def on_scenario(self, msg: String) -> None:
        """A suite's next scenario: a new file (the previous one was closed when complete)."""
        sc = json.loads(msg.data)
        if not of_this_run(self, sc, C.SCENARIO):
            return
        log_scenario(self, sc["id"])
        if self.writer is not None:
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
                or topic in SUITE_TOPICS  # a suite's protocol: not part of a scenario's recording
                or topic in DERIVED_TOPICS  # written by this recorder itself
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
        if topic in JSON_TOPICS:
            d = json.loads(deserialize_message(data, String).data)
            if not of_this_run(self, d, topic):
                return  # another run's: not part of this one's recording
        if self.suite and topic == C.NODE_CONFIG:
            # a node may be ready for a scenario before this recorder has opened its file
            sid = d.get("scenario")
            if sid != self.scenario or self.writer is None:
                self.held.setdefault(sid, []).append((topic, data, now))
                return
        if self.writer is None:
            return  # between a suite's scenarios: nothing of a scenario is published then
        if self.suite and topic in MARKED_TOPICS:
            frame = deserialize_message(data, Header).frame_id
            if M.split_scenario_frame(frame)[1] not in (None, self.scenario_index):
                return  # an answer to an earlier scenario of the suite
        self.write(topic, data, now)

    def write(self, topic: str, data: bytes, now: int) -> None:
        if topic not in self.writer.topics:
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            if not offered:  # the graph cache may not list a writer whose first sample is here
                offered = (
                    [contract_qos(topic)]
                    if topic in C.TOPIC_QOS  # the contract's publishers offer its QoS
                    else [self.subs[topic].qos_profile]
                )
            self.writer.add_topic(topic, self.types[topic], offered)
        self.writer.write(topic, data, log_time_ns=now)
        if topic in ODOM_TOPICS:
            self.derive_tf(data, now)
        elif topic == C.EVENTS:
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
            self.verdict_seen = True
            self.verdict = json.loads(deserialize_message(data, String).data)
        if self.stop_on_verdict and self.verdict_seen and self.all_recorded():
            if not self.suite:
                self.done = True
            elif self.scenario_complete():
                counts = self.counts()
                self.close()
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
        """A suite's scenario is in the file: the monitor's diagnostics up to its verdict and the
        release command of every wing the flight software commanded (the simulator's finished
        event names them; a release fault may free a wing nobody commanded, or none)."""
        have = self.counts()
        commanded = self.finished_commanded
        if commanded is None:
            commanded = [w for w, t in self.finished_release.items() if t is not None]
        return have.get(C.DIAGNOSTICS, 0) >= self.verdict.get("diagnostics_published", 0) and all(
            have.get(C.RELEASE[w], 0) >= 1 for w in commanded
        )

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
        if self.writer is None:
            return {}
        return {t: v.count for t, v in self.writer.topics.items()}

    def close(self) -> None:
        if self.writer is None:
            return
        if self.tf_pending:  # a sample whose odometry did not all arrive: no transforms of it
            self.get_logger().warn(f"{len(self.tf_pending)} sample(s) without all three odometries")
        self.tf_pending = {}
        counts = self.counts()
        self.writer.close()
        self.writer = None
        self.get_logger().info(f"wrote {self.output}: {json.dumps(counts)}")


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
