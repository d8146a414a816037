"""Reading a deployment recording (MCAP, ROS 2 profile) into plain Python data: the one reader
of the tools (``mars-deploy mcap``, ``view``) and of the graph's runner (a scenario's trace).

Files that are not recordings give a :class:`RecordingError` with a clear message, never a
traceback: not an MCAP file, not the ROS 2 profile, no header. A damaged recording is salvaged
chunk by chunk and says what was lost (:attr:`Recording.damaged`, ``problems``,
``lost_messages``):

* a chunk whose compressed records do not decompress, or whose CRC does not match, is dropped
  whole; its messages are counted from the message-index records that follow it;
* a file cut short (a killed recorder, a truncated copy) is read up to the last complete record;
  what the cut chunk held is not known;
* a missing or unreadable summary section (statistics, indexes) is reported, and when the
  statistics are there the number of lost messages is exact: recorded minus salvaged.

A recording whose run did not finish (no ``finished`` event on ``/deployment/events``: the
simulator was killed, or the recorder stopped first) is intact but incomplete
(:attr:`Recording.finished`). Both are one rule for every command that reads a recording
(:meth:`Recording.losses`): it runs on what the file holds, says what is missing, and exits
``EXIT_DAMAGED`` (marsdeploy_tools.recording), never 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from . import contract as C
from .mcap_writer import RecordingError
from .messages import seconds_of
from .names import FINISHED

MAGIC = b"\x89MCAP0\r\n"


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
    lost_messages: int | None = 0  # None: some were lost, how many is not known

    @property
    def damaged(self) -> bool:
        """Anything wrong with the file: cut short, a dropped chunk, lost messages, no summary."""
        return bool(self.problems) or self.partial or self.lost_messages != 0

    def damage_report(self) -> str:
        """One line saying what was lost."""
        lost = "an unknown number of" if self.lost_messages is None else str(self.lost_messages)
        return f"'{self.path}' is damaged: {lost} messages lost, {len(self.messages)} salvaged" + (
            " (cut short)" if self.partial else ""
        )

    @property
    def finished(self) -> bool:
        """The run's last event (``finished`` on /deployment/events) is in the recording."""
        return self.event(FINISHED) is not None

    def unfinished_report(self) -> str:
        """One line saying that the run did not finish."""
        return (
            f"'{self.path}': the run did not finish (no '{FINISHED}' event on {C.EVENTS}: the "
            "simulator was stopped, or the recording ended, before the end of the run)"
        )

    def losses(self) -> list[str]:
        """What the recording lacks, one line each (empty: intact and finished)."""
        return ([self.damage_report()] if self.damaged else []) + (
            [] if self.finished else [self.unfinished_report()]
        )

    def of(self, topic: str) -> list[Message]:
        return [m for m in self.messages if m.topic == topic]

    def events(self) -> list[dict]:
        return [json.loads(m.msg.data) for m in self.of(C.EVENTS)]

    def event(self, kind: str) -> dict | None:
        return next((e for e in self.events() if e.get("kind") == kind), None)

    def verdict(self) -> dict | None:
        v = self.of(C.VERDICT)
        return json.loads(v[-1].msg.data) if v else None

    def sim_time_range(self) -> tuple[float, float] | None:
        c = self.of(C.CLOCK)
        if not c:
            return None
        t = [m.msg.clock.sec + m.msg.clock.nanosec * 1e-9 for m in c]
        return min(t), max(t)


def _check_file(path: Path) -> None:
    if not path.exists():
        raise RecordingError(f"no such file: '{path}'")
    if path.is_dir():
        raise RecordingError(f"'{path}' is a directory, not a recording")
    if not path.is_file():
        raise RecordingError(f"'{path}' is not a regular file")
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC))
    if head != MAGIC:
        raise RecordingError(f"'{path}' is not an MCAP file (bad magic)")


def read_recording(path: str | Path, decode: bool = True) -> Recording:
    """Read every message of a recording (decoded with its ros2msg schema when ``decode``),
    salvaging what a damaged file still holds (module docstring)."""
    path = Path(path)
    _check_file(path)
    decoder = DecoderFactory()
    schemas, channels, decoders = {}, {}, {}
    messages: list[Message] = []
    metadata: dict[str, dict[str, str]] = {}
    problems: list[str] = []
    profile = ""
    footer = statistics = None
    in_summary = False
    lost_known = 0  # messages known lost (damaged chunks, undecodable payloads)
    lost_unknown = False  # a cut chunk: how many it held is not known
    chunk_no = 0
    damaged_chunk = False  # the chunk before the message indexes being read was dropped

    def take(rec) -> None:
        nonlocal lost_known
        kind = type(rec).__name__
        if kind == "Schema":
            schemas[rec.id] = rec
        elif kind == "Channel":
            channels[rec.id] = rec
        elif kind == "Message":
            ch = channels.get(rec.channel_id)
            if ch is None:
                problems.append(f"message on unknown channel {rec.channel_id}")
                lost_known += 1
                return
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
                    lost_known += 1
                    return
            messages.append(Message(ch.topic, rec.log_time, rec.publish_time, rec.data, msg))

    with open(path, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False, emit_chunks=True).records:
                kind = type(rec).__name__
                if kind == "Header":
                    profile = rec.profile
                    if profile != "ros2":
                        raise RecordingError(
                            f"'{path}' is not a ROS 2 recording (MCAP profile '{profile}')"
                        )
                elif kind == "Chunk":
                    chunk_no += 1
                    try:
                        # raises if it does not decompress or its CRC does not match
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:
                        damaged_chunk = True
                        problems.append(
                            f"chunk {chunk_no} is damaged and was dropped "
                            f"({type(exc).__name__}: {exc})"
                        )
                        continue
                    damaged_chunk = False
                    for r in inner:
                        take(r)
                elif kind == "MessageIndex":
                    if damaged_chunk:
                        lost_known += len(rec.records)
                elif kind == "Metadata":
                    metadata[rec.name] = dict(rec.metadata)
                elif kind == "DataEnd":
                    in_summary = True
                elif kind == "Statistics":
                    statistics = rec
                elif kind == "Footer":
                    footer = rec
                    break
                elif not in_summary:
                    take(rec)  # an unchunked Schema, Channel or Message
                elif kind in ("Schema", "Channel"):
                    take(rec)
        except RecordingError:
            raise
        except Exception as exc:  # cut short or a damaged record outside any chunk
            lost_unknown = not in_summary
            where = "in the summary section" if in_summary else f"after chunk {chunk_no}"
            problems.append(
                f"the file ends early or is corrupt {where}: {type(exc).__name__}: {exc}"
            )
    if not profile:
        raise RecordingError(f"'{path}' has no MCAP header (empty or truncated file)")
    lost: int | None = lost_known
    if statistics is not None:
        lost = int(statistics.message_count) - len(messages)
    elif lost_unknown:
        lost = None
    if footer is None or statistics is None:
        problems.append(
            "no summary section (statistics and indexes): the recording was not "
            "closed, or the file was cut"
        )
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
    return Recording(path, profile, footer is None, topics, messages, metadata, problems, lost)


def summary_counts(path: str | Path) -> dict[str, int]:
    """Per-topic message counts from the summary section (fast; complete files only)."""
    with open(path, "rb") as fh:
        s = make_reader(fh).get_summary()
    return {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}


def stamp_seconds(h) -> float:
    """The stamp of a decoded std_msgs/Header in seconds (the double nearest it)."""
    return seconds_of(h.stamp.sec, h.stamp.nanosec)
