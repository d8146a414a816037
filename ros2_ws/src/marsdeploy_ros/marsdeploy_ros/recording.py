"""Recording a run to MCAP from inside a node's process (ROS 2 profile, like rosbag2).

Two parts, used by the simulator (which records its own messages as it publishes them, the way
rosbag2 can record in the publisher's process) and by the recorder node (which records every
topic it receives):

* :class:`Recording`: one MCAP file of a run or of a suite's scenario; thread-safe (the node's
  callbacks and its main loop both write). Besides what it is given it writes the aircraft's
  transforms (``/tf_static`` once when it opens, ``/tf`` once per sample from the three
  ``/truth/{A,B,C}/odom`` messages of that stamp; ``contract.DERIVED_TOPIC_SPECS``), encoded by
  ``sim_core.interface`` (``cdr``, ``streams``: each odometry's pose read from its bytes): no node
  publishes them live (``tf2_msgs`` is not among the PyPI message packages the graph is built on).
* :class:`Taps`: raw subscriptions (serialized CDR bytes: nothing re-encoded) of a host node to the
  graph's topics but its own, reliable and keep-all, latched topics transient-local so their last
  message is kept; topics that appear later are found by polling the graph.

Each channel is registered with the QoS its publishers offer as the graph lists them (the
contract's, as discovery reports it, when the graph does not list them yet). After SIGKILL the
chunks already written stay readable; a write that fails (RecordingError) gives the file up as
it is.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterable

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

SUITE_TOPICS = {t for t, _, _ in C.SUITE_TOPIC_SPECS}  # a suite's protocol: never recorded
DERIVED_TOPICS = {t for t, _, _ in C.DERIVED_TOPIC_SPECS}  # written by Recording itself
ODOM_TOPICS = set(C.ODOM.values())
JSON_TOPICS = {C.NODE_CONFIG, C.EVENTS, C.VERDICT}  # tagged with their run (contract.RUN_KEY)
# marked with the scenario they answer (contract.SCENARIO_MARK): a late one of an earlier
# scenario, which the simulator drops, is not part of this scenario's recording either
MARKED_TOPICS = set(C.RELEASE.values())

RECORD, DROP, LATER = "record", "drop", "later"  # what classify() says of a received message
_BATCH = object()  # a deferred entry of several messages handed over together


def get_message(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    import importlib

    pkg, ns, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{ns}"), name)


def request_qos(latched: bool) -> QoSProfile:
    """A recording subscription's QoS: reliable, keep-all, transient-local for a latched topic."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def wire_bytes(data: bytes) -> bytes:
    """A serialized message as a subscriber receives it: the DDS payload is padded with zeros to
    a multiple of 4 bytes (what rmw_fastrtps delivers, and so what a recorder of the topic
    writes), so a message recorded by its publisher has the same bytes."""
    pad = -len(data) % 4
    return data + b"\0" * pad if pad else data


def classify(
    topic: str,
    data: bytes,
    of_run: Callable[[dict, str], bool],
    suite: bool,
    scenario: str | None,
    index: int | None,
) -> str:
    """Whether a received message belongs to the recording of the run's (a suite's: the
    scenario ``scenario``, number ``index``'s) messages: RECORD; DROP for another run's (JSON
    topics, ``of_run(message, topic)`` false) or an answer to an earlier scenario (MARKED_TOPICS);
    LATER for a suite's node report of another scenario (a node may be ready for the next one
    before the recorder node opened its file)."""
    if topic in JSON_TOPICS:
        d = json.loads(deserialize_message(data, String).data)
        if not of_run(d, topic):
            return DROP
        if suite and topic == C.NODE_CONFIG and d.get("scenario") != scenario:
            return LATER
    if suite and topic in MARKED_TOPICS:
        frame = deserialize_message(data, Header).frame_id
        if M.split_scenario_frame(frame)[1] not in (None, index):
            return DROP
    return RECORD


def others_complete(counts: dict[str, int], verdict: dict | None, commanded: Iterable[str]) -> bool:
    """The other nodes' part of a scenario is in the file (``counts``: messages per topic): the
    monitor's verdict and its diagnostics up to it (the verdict says how many it published) and
    the release command of every wing in ``commanded`` (a release fault may free a wing nobody
    commanded, or none)."""
    if verdict is None or counts.get(C.VERDICT, 0) < 1:
        return False
    return counts.get(C.DIAGNOSTICS, 0) >= verdict.get("diagnostics_published", 0) and all(
        counts.get(C.RELEASE[w], 0) >= 1 for w in commanded
    )


class Recording:
    """One MCAP file in the ROS 2 profile (``McapRos2Writer``), written from several threads.

    ``path``: the file (RecordingError if it cannot be written); ``chunk_size``: MCAP chunk
    bytes; ``writer_name``: the node that writes it (bag metadata ``custom_data["written_by"]``).
    ``deferred``: messages wait in memory, each with its log time, until :meth:`flush` (the
    simulator writes a step's messages while its flight software answers that step's /clock,
    not before it publishes the /clock); else each is written at once."""

    def __init__(
        self,
        path: str,
        chunk_size: int = 65536,
        writer_name: str = "recorder",
        deferred: bool = False,
    ):
        self.path = path
        self.deferred = deferred
        self.pending: list[tuple] = []  # deferred messages, in the order given
        self.writer = McapRos2Writer(path, chunk_size=chunk_size)
        self.writer.custom_data["recorder"] = "marsdeploy_ros"
        self.writer.custom_data["written_by"] = writer_name
        self.lock = threading.Lock()
        self.closed = False  # a message arriving after close is not part of the file
        self.streams = StreamEncoder()  # the derived /tf, serialized in place
        self.tf_pending: dict[tuple[int, int], dict[str, tuple]] = {}  # stamp -> body -> pose
        tf_static = encoder(C.TOPIC_TYPES[C.TF_STATIC])(M.tf_static())
        with self.lock:
            self._write(C.TF_STATIC, tf_static, time.time_ns(), None, None)

    def write(
        self,
        topic: str,
        data: bytes,
        now: int | None = None,
        type_name: str | None = None,
        offered: Callable[[], list] | None = None,
    ) -> None:
        """Append one serialized message, logged at ``now`` (ns since the epoch; None: the time
        it is handed over, read under the file's lock, so the file is in log-time order whichever
        thread writes). A topic's first message registers its channel: ``type_name`` (default
        the contract's) and the QoS profiles ``offered()`` gives (default the contract's
        publishers')."""
        with self.lock:
            if self.closed:
                return
            if now is None:
                now = time.time_ns()
            if self.deferred:
                self.pending.append((topic, data, now, type_name, offered))
            else:
                self._write_one(topic, data, now, type_name, offered)

    def write_batch(
        self, messages: list[tuple[str, bytes]], offered: Callable[[str], Callable[[], list]]
    ) -> None:
        """Append a node's own messages (topic, serialized bytes), handed over together: one log
        time, the contract's types, each topic's QoS ``offered(topic)()``."""
        with self.lock:
            if self.closed:
                return
            batch = (_BATCH, messages, time.time_ns(), offered)
            if self.deferred:
                self.pending.append(batch)
            else:
                self._write_batch(*batch[1:])

    def flush(self) -> None:
        """Write the deferred messages (RecordingError if the file cannot take them)."""
        with self.lock:
            self._flush_locked()

    def _flush_locked(self) -> None:
        pending, self.pending = self.pending, []
        if self.closed:
            return
        try:
            for item in pending:
                if item[0] is _BATCH:
                    self._write_batch(*item[1:])
                else:
                    self._write_one(*item)
        except RecordingError:
            self.closed = True  # given up (McapRos2Writer): nothing more goes in
            raise

    def _write_batch(self, messages, now, offered) -> None:
        registered = self.writer.topics
        for topic, _ in messages:
            if topic not in registered:
                self.writer.add_topic(topic, C.TOPIC_TYPES[topic], offered(topic)())
        self.writer.write_batch(messages, now)
        for topic, data in messages:
            if topic in ODOM_TOPICS:
                self._derive_tf(data, now)

    def _write_one(self, topic, data, now, type_name, offered) -> None:
        self._write(topic, data, now, type_name, offered)
        if topic in ODOM_TOPICS:
            self._derive_tf(data, now)

    def _write(self, topic, data, now, type_name, offered) -> None:
        if topic not in self.writer.topics:
            qos = offered() if offered is not None else [contract_qos(topic)]
            self.writer.add_topic(topic, type_name or C.TOPIC_TYPES[topic], qos)
        self.writer.write(topic, data, log_time_ns=now)

    def _derive_tf(self, data: bytes, now: int) -> None:
        """One body's odometry to its transform; once the three bodies of a sample (one odometry
        stamp) are in, one /tf message of them (A, B, C), logged when the last arrived and
        stamped with that log time: a display looks transforms up at its playback time, which
        in this recording is the log time (the sample's sim time stays in its odometry)."""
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
            self._write(C.TF, self.streams.tf_message(poses, now), now, None, None)

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic (the deferred ones written first)."""
        self.flush()
        with self.lock:
            return {t: v.count for t, v in self.writer.topics.items()}

    def close(self, log) -> dict[str, int]:
        """Write what is deferred and close the file (the summary and rosbag2's metadata); the
        counts, logged. RecordingError if the file cannot take them (given up as it is)."""
        with self.lock:
            if self.closed:
                return {t: v.count for t, v in self.writer.topics.items()}
            try:
                self._flush_locked()
                if self.tf_pending:  # a sample whose odometry did not all arrive: no transforms
                    log.warn(f"{len(self.tf_pending)} sample(s) without all three odometries")
                self.tf_pending = {}
                counts = {t: v.count for t, v in self.writer.topics.items()}
                self.writer.close()
            finally:
                self.closed = True
        log.info(f"wrote {self.path}: {json.dumps(counts)}")
        return counts


class Taps:
    """Raw, recording-grade subscriptions of ``host`` to every topic of the graph
    (``qos.topic_table``) but ``own`` (the host's own, which it records itself), each message
    handed to ``sink(topic, data, receive_time_ns)`` on the host's executor. With ``discover``,
    topics that appear later (not the suite protocol, not the derived ones) are found every
    0.5 s."""

    def __init__(
        self,
        host: Node,
        sink: Callable[[str, bytes, int], None],
        own: Iterable[str] = (),
        discover: bool = True,
    ):
        self.host, self.sink, self.own = host, sink, set(own)
        self.subs: dict = {}
        self.types: dict[str, str] = {}
        self._offered: dict[str, Callable[[], list]] = {}
        self._own_qos: dict[str, list] = {}  # the host's own topics: what the graph listed
        for topic, type_name, qos in Q.topic_table():
            if topic not in self.own:
                self.subscribe(topic, type_name, qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        if discover:
            host.create_timer(0.5, self.poll_topics)

    def subscribe(self, topic: str, type_name: str, latched: bool) -> None:
        if topic in self.subs:
            return
        msg_type = get_message(type_name)
        self.types[topic] = type_name
        self.subs[topic] = self.host.create_subscription(
            msg_type,
            topic,
            lambda data, topic=topic: self.sink(topic, data, time.time_ns()),
            request_qos(latched),
            raw=True,
        )

    def poll_topics(self) -> None:
        for topic, types in self.host.get_topic_names_and_types():
            if (
                topic in self.subs
                or topic in self.own
                or not types
                or topic.startswith("/rosout")
                or topic == "/parameter_events"
                or topic in SUITE_TOPICS
                or topic in DERIVED_TOPICS
            ):
                continue
            infos = self.host.get_publishers_info_by_topic(topic)
            latched = bool(infos) and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
            )
            try:
                self.subscribe(topic, types[0], latched)
                self.host.get_logger().info(f"recording new topic {topic} ({types[0]})")
            except (ValueError, ModuleNotFoundError, AttributeError) as exc:
                self.host.get_logger().warn(f"cannot record {topic}: {exc}")

    def offered(self, topic: str) -> Callable[[], list]:
        """The QoS profiles ``topic``'s publishers offer as the graph lists them (for its
        channel; the host's own publishers too), read when needed."""
        if topic in self._offered:
            return self._offered[topic]

        def read() -> list:
            if topic in self._own_qos:
                return self._own_qos[topic]
            offered = [i.qos_profile for i in self.host.get_publishers_info_by_topic(topic)]
            if offered:
                if topic in self.own:  # the host's publishers stay what they are: asked once
                    self._own_qos[topic] = offered
                return offered
            # the graph cache may not list a writer whose first sample is here: the contract's
            # publishers offer its QoS, as discovery reports it (history and depth are not
            # part of what DDS announces of a remote writer: "unknown", 0), so the channel
            # reads the same whenever the first sample came
            if topic in C.TOPIC_QOS:
                return [{**contract_qos(topic), "history": "unknown", "depth": 0}]
            return [self.subs[topic].qos_profile]

        self._offered[topic] = read
        return read

    def write(self, recording: Recording, topic: str, data: bytes, now: int | None) -> None:
        """Write a received message to ``recording`` (its channel's type and offered QoS)."""
        recording.write(topic, data, now, self.types[topic], self.offered(topic))
