"""Reading a deployment recording (MCAP, ROS 2 profile) into plain Python data.

Bad files give a :class:`RecordingError` with a clear message, never a traceback: not an MCAP file,
not the ROS 2 profile, or a file cut short. A file cut short (a killed recorder) is read as far as
its complete chunks go and marked ``partial``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

MAGIC = b"\x89MCAP0\r\n"


class RecordingError(ValueError):
    """The file is not a usable deployment recording (message says why)."""


@dataclass
class TopicInfo:
    name: str
    type: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    qos: list[dict] = field(default_factory=list)

    @property
    def rate_hz(self) -> float | None:
        if self.count < 2 or self.first_ns is None or self.last_ns == self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) * 1e-9)


@dataclass
class Message:
    topic: str
    log_ns: int
    publish_ns: int
    data: bytes
    msg: Any  # decoded


@dataclass
class Recording:
    path: Path
    profile: str
    partial: bool
    topics: dict[str, TopicInfo]
    messages: list[Message]
    metadata: dict[str, dict[str, str]]
    problems: list[str] = field(default_factory=list)

    def of(self, topic: str) -> list[Message]:
        return [m for m in self.messages if m.topic == topic]

    def events(self) -> list[dict]:
        return [json.loads(m.msg.data) for m in self.of("/deployment/events")]

    def event(self, kind: str) -> dict | None:
        return next((e for e in self.events() if e.get("kind") == kind), None)

    def verdict(self) -> dict | None:
        v = self.of("/deployment/verdict")
        return json.loads(v[-1].msg.data) if v else None

    def sim_time_range(self) -> tuple[float, float] | None:
        c = self.of("/clock")
        if not c:
            return None
        t = [m.msg.clock.sec + m.msg.clock.nanosec * 1e-9 for m in c]
        return min(t), max(t)


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise RecordingError(f"no such file: '{path}'")
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC))
    if head != MAGIC:
        raise RecordingError(f"'{path}' is not an MCAP file (bad magic)")


def read_recording(path: str | Path, decode: bool = True) -> Recording:
    """Read every message of a recording (decoded with its ros2msg schema when ``decode``)."""
    path = Path(path)
    _check_file(path)
    decoder = DecoderFactory()
    schemas, channels, decoders = {}, {}, {}
    messages: list[Message] = []
    metadata: dict[str, dict[str, str]] = {}
    problems: list[str] = []
    profile = ""
    partial = False
    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False, emit_chunks=False).records:
                kind = type(rec).__name__
                if kind == "Header":
                    profile = rec.profile
                    if profile != "ros2":
                        raise RecordingError(
                            f"'{path}' is not a ROS 2 recording (MCAP profile '{profile}')"
                        )
                elif kind == "Schema":
                    schemas[rec.id] = rec
                elif kind == "Channel":
                    channels[rec.id] = rec
                elif kind == "Metadata":
                    metadata[rec.name] = dict(rec.metadata)
                elif kind == "Message":
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        problems.append(f"message on unknown channel {rec.channel_id}")
                        continue
                    msg = None
                    if decode:
                        sc = schemas.get(ch.schema_id)
                        fn = decoders.get(ch.id)
                        if fn is None:
                            fn = decoder.decoder_for(ch.message_encoding, sc)
                            if fn is None:
                                raise RecordingError(
                                    f"'{path}': topic {ch.topic} is not ROS 2 CDR "
                                    f"({ch.message_encoding}, schema {getattr(sc, 'encoding', None)})"
                                )
                            decoders[ch.id] = fn
                        try:
                            msg = fn(rec.data)
                        except Exception as exc:  # corrupt payload
                            problems.append(f"{ch.topic}: undecodable message ({exc})")
                            continue
                    messages.append(
                        Message(ch.topic, rec.log_time, rec.publish_time, rec.data, msg)
                    )
                elif kind == "Footer":
                    break
        except RecordingError:
            raise
        except (McapError, EOFError, ValueError, OSError, IndexError) as exc:
            partial = True
            problems.append(f"file ends early or is corrupt after {len(messages)} messages: "
                            f"{type(exc).__name__}: {exc}")  # fmt: skip
        except Exception as exc:  # any other parse failure of a damaged file
            partial = True
            problems.append(f"unreadable from here on: {type(exc).__name__}: {exc}")
    if not profile:
        raise RecordingError(f"'{path}' has no MCAP header (empty or truncated file)")
    topics: dict[str, TopicInfo] = {}
    for ch in channels.values():
        sc = schemas.get(ch.schema_id)
        try:
            qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "")) or []
        except yaml.YAMLError:
            qos = []
        topics[ch.topic] = TopicInfo(ch.topic, sc.name if sc else "?", qos=qos)
    for m in messages:
        t = topics[m.topic]
        t.count += 1
        t.first_ns = m.log_ns if t.first_ns is None else min(t.first_ns, m.log_ns)
        t.last_ns = m.log_ns if t.last_ns is None else max(t.last_ns, m.log_ns)
    return Recording(path, profile, partial, topics, messages, metadata, problems)


def summary_counts(path: str | Path) -> dict[str, int]:
    """Per-topic message counts from the summary section (fast; complete files only)."""
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    return {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}
