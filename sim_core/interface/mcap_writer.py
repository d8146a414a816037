"""MCAP files in the ROS 2 profile, as rosbag2's MCAP storage writes them (no rclpy needed).

``ros2`` profile, ``ros2msg`` schemas named ``pkg/msg/Type`` with their full definitions, ``cdr``
messages, each channel's ``offered_qos_profiles`` (rosbag2's YAML, metadata version 9), and a
``rosbag2`` metadata record with the serialized bag metadata when the file is closed. Messages are
written in zstd chunks (``mcap_chunks``: the file the mcap library writes, a message packed in
one step) to an unbuffered file, so after a crash every complete chunk can still be read.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from . import contract as C
from .mcap_chunks import ChunkedMcapWriter
from .ros2msg import full_definition

ROS_DISTRO = "jazzy"
INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
_DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
_LIVELINESS = {
    0: "system_default",
    1: "automatic",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}


class RecordingError(ValueError):
    """A recording cannot be written, or a file is not a usable recording (the message says why)."""


def _duration(d: Any) -> dict:
    if d is None:
        return dict(INFINITE)
    ns = getattr(d, "nanoseconds", None)
    if ns is None:
        return dict(INFINITE)
    if ns >= INFINITE["sec"] * 1_000_000_000:
        return dict(INFINITE)
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def qos_dict(profile: Any) -> dict:
    """One rclpy QoSProfile as rosbag2's YAML mapping (version 9: policy names as strings)."""

    def val(x):
        return int(getattr(x, "value", x))

    deadline = _duration(profile.deadline)
    lifespan = _duration(profile.lifespan)
    lease = _duration(profile.liveliness_lease_duration)
    zero = {"sec": 0, "nsec": 0}
    return {
        "history": _HISTORY.get(val(profile.history), "unknown"),
        "depth": int(profile.depth),
        "reliability": _RELIABILITY.get(val(profile.reliability), "unknown"),
        "durability": _DURABILITY.get(val(profile.durability), "unknown"),
        "deadline": INFINITE if deadline == zero else deadline,
        "lifespan": INFINITE if lifespan == zero else lifespan,
        "liveliness": _LIVELINESS.get(val(profile.liveliness), "unknown"),
        "liveliness_lease_duration": INFINITE if lease == zero else lease,
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_from_spec(spec: dict) -> dict:
    """A ``contract.QOS_SPEC`` entry as a full rosbag2 QoS mapping (no rclpy needed)."""
    return {
        "history": spec["history"],
        "depth": spec["depth"],
        "reliability": spec["reliability"],
        "durability": spec["durability"],
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def contract_qos(topic: str) -> dict:
    """The QoS mapping the contract's publishers of ``topic`` offer (``contract.TOPIC_QOS``)."""
    return qos_from_spec(C.QOS_SPEC[C.TOPIC_QOS[topic]])


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):  # type: ignore[misc]
    """libyaml's emitter when PyYAML has it (the same YAML, about ten times faster: a
    recording's channels and its rosbag2 metadata are dumped once per file), else the
    pure-Python one; a mapping met twice is written out twice, never as an alias."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(data: Any) -> str:
    """``data`` as YAML, keys in their order (what ``yaml.safe_dump(sort_keys=False)`` gives)."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False)


def qos_profiles(profiles: list[Any]) -> list[dict]:
    """Publisher QoS profiles (rclpy QoSProfiles or rosbag2 mappings) as rosbag2 mappings."""
    return [p if isinstance(p, dict) else qos_dict(p) for p in profiles]


class _UnbufferedFile:
    """Raw file whose write() always writes everything (FileIO may write part of a buffer)."""

    def __init__(self, path: Path):
        self._raw = open(path, "wb", buffering=0)

    def write(self, data) -> int:
        mv = memoryview(data)
        while mv.nbytes:
            n = self._raw.write(mv)
            mv = mv[n:]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._raw.close()


@dataclass
class _Topic:
    channel_id: int
    type: str
    qos: str  # the channel's offered_qos_profiles (YAML)
    profiles: list  # the same, as rosbag2 mappings (the bag metadata's)
    count: int = 0


class McapRos2Writer:
    """Write serialized (CDR) ROS 2 messages to one MCAP file; a context manager.

    Times are nanosecond UNIX timestamps (``log_time``: receive time; ``publish_time``: send time
    when known). ``close`` writes the rosbag2 metadata and the summary.
    """

    def __init__(
        self,
        path: str | Path,
        chunk_size: int = 64 * 1024,
        library: str = "marsdeploy",
    ):
        self.path = Path(path)
        try:
            self._fh = _UnbufferedFile(self.path)
        except OSError as exc:
            raise RecordingError(f"cannot write '{path}': {exc.strerror}") from None
        self._writer = ChunkedMcapWriter(self._fh, chunk_size=chunk_size)
        self._writer.start(profile="ros2", library=library)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        self.custom_data: dict[str, str] = {}

    def __enter__(self) -> McapRos2Writer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def topics(self) -> dict[str, _Topic]:
        return self._topics

    def add_topic(self, topic: str, type_name: str, offered_qos: str | list) -> None:
        """Register a topic (``type_name`` like ``nav_msgs/msg/Odometry``)."""
        if topic in self._topics:
            return
        if isinstance(offered_qos, str):
            qos, profiles = offered_qos, yaml.safe_load(offered_qos) or []
        else:
            profiles = qos_profiles(offered_qos)
            qos = dump_yaml(profiles)
        try:  # a schema or a channel may close the open chunk: a write
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding="ros2msg", data=full_definition(type_name).encode()
                )
            cid = self._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=self._schemas[type_name],
                metadata={"offered_qos_profiles": qos, "topic_type_hash": ""},
            )
        except OSError as exc:
            raise self._failed(exc) from exc
        self._topics[topic] = _Topic(cid, type_name, qos, profiles)

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialized message on a registered topic."""
        t = self._topics[topic]
        log_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        pub_ns = log_ns if publish_time_ns is None else int(publish_time_ns)
        try:
            self._writer.add_message(t.channel_id, log_ns, data, pub_ns, t.count)
        except OSError as exc:
            raise self._failed(exc) from exc
        t.count += 1

    def write_batch(self, messages: list[tuple[str, bytes]], log_time_ns: int) -> None:
        """Append serialized messages (topic, bytes) on registered topics, all logged (and
        published) at ``log_time_ns``: what ``write`` gives for each in turn, done once."""
        rows = []
        for topic, data in messages:
            t = self._topics[topic]
            rows.append((t.channel_id, t.count, data))
            t.count += 1
        try:
            self._writer.add_messages(rows, log_time_ns)
        except OSError as exc:
            raise self._failed(exc) from exc

    def bag_metadata(self) -> dict:
        """rosbag2 BagMetadata (version 9) of what was written."""
        start, last = self._writer.message_times
        return {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": max(0, last - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(t.count for t in self._topics.values()),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": t.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.profiles,
                        "type_description_hash": "",
                    },
                    "message_count": t.count,
                }
                for name, t in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": max(0, last - start)},
                    "message_count": sum(t.count for t in self._topics.values()),
                }
            ],
            "custom_data": dict(self.custom_data),
            "ros_distro": ROS_DISTRO,
        }

    def _failed(self, exc: OSError) -> RecordingError:
        """A write that failed (a full disk, a removed device): the file is given up as it is
        (its complete chunks stay readable) and nothing more is written to it."""
        self._closed = True
        try:
            self._fh.close()
        except OSError:
            pass
        return RecordingError(f"cannot write '{self.path}': {exc.strerror or exc}")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.add_metadata(
                "rosbag2",
                {
                    "serialized_metadata": dump_yaml(self.bag_metadata()),
                    "ROS_DISTRO": ROS_DISTRO,
                },
            )
            self._writer.finish()
        except OSError as exc:
            raise self._failed(exc) from exc
        self._fh.close()
