"""An MCAP file written chunk by chunk, with a message's record packed in one step.

The same file, record for record and byte for byte, as ``mcap.writer.Writer`` writes with its
defaults (chunked, zstd, every index, schemas and channels repeated in the summary, statistics,
summary offsets, CRCs of the chunks and of the summary, no CRC of the data section):
tests/test_mcap_chunks.py writes the same content both ways and compares the bytes. What
differs is the cost of a message: one ``struct`` pack and two appends to the open chunk (about
a microsecond) where the library builds a record object and writes it field by field (about
seven here), which is most of what a recording costs the simulator per sample. The rarer
records (header, schema, channel, chunk, indexes, metadata, summary) are the library's own.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
# a message record: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = _MESSAGE.size - 9  # the record's length without its data
_INDEX_HEAD = struct.Struct("<BQHI")  # a message index: opcode, length, channel, records' bytes


def _message_index(channel_id: int, flat: list[int]) -> bytes:
    """A message index record of (log time, offset) pairs given flat: one pack, not two a pair."""
    n = len(flat) * 8
    return _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + n, channel_id, n) + struct.pack(
        f"<{len(flat)}Q", *flat
    )


def _bytes(record: McapRecord) -> bytes:
    rb = RecordBuilder()
    record.write(rb)
    return rb.end()


class ChunkedMcapWriter:
    """Write an MCAP file to ``stream`` (anything with ``write`` and ``tell``): ``start``, then
    schemas, channels, messages and metadata in any order, then ``finish``. A chunk is closed
    when its records pass ``chunk_size`` bytes, as the library does."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 1024 * 1024):
        self._out = stream
        self._chunk_size = chunk_size
        self._chunk = bytearray()  # the open chunk's records, uncompressed
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0  # its messages' log times, ns
        self._chunk_index: dict[int, list[int]] = {}  # channel -> log time, offset, log time, ...
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}  # channel -> messages, in order of its first message
        self._messages = 0
        self._start = self._end = 0  # the file's messages' log times, ns
        self._chunks = 0

    def start(self, profile: str, library: str) -> None:
        self._out.write(MAGIC)
        self._out.write(_bytes(Header(profile, library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_to_chunk(_bytes(schema))
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels.append(channel)
        self._add_to_chunk(_bytes(channel))
        return channel.id

    @property
    def message_times(self) -> tuple[int, int]:
        """The earliest and the latest log time of the file's messages, ns (0, 0: none)."""
        return self._start, self._end

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int
    ) -> None:
        self._note_time(log_time)
        self._append(channel_id, sequence, log_time, publish_time, data)

    def add_messages(self, rows: list[tuple[int, int, bytes]], log_time: int) -> None:
        """Messages (channel id, sequence, data) logged and published at one time: the file
        ``add_message`` gives for each in turn."""
        if not rows:
            return
        self._note_time(log_time)
        for channel_id, sequence, data in rows:
            self._append(channel_id, sequence, log_time, log_time, data)

    def _note_time(self, log_time: int) -> None:
        """The file's first and last log times (its statistics) with one more message's."""
        if self._messages == 0 or log_time < self._start:
            self._start = log_time
        if log_time > self._end:
            self._end = log_time

    def _append(
        self, channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes
    ) -> None:
        """One message record into the open chunk, its index and counts; the chunk closed when
        it passes ``chunk_size``, as the library does after each message."""
        self._counts[channel_id] = self._counts.get(channel_id, 0) + 1
        self._messages += 1
        if self._chunk_messages == 0 or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        chunk = self._chunk
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index += (log_time, len(chunk))
        self._chunk_messages += 1
        chunk += _MESSAGE.pack(
            Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time, publish_time
        )
        chunk += data
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record in the data section (outside the open chunk, as the library)."""
        offset = self._out.tell()
        record = _bytes(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self._out.write(record)

    def _add_to_chunk(self, record: bytes) -> None:
        self._chunk += record
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        if self._chunk_messages == 0:
            return  # a chunk of schemas and channels alone waits for its first message
        self._chunks += 1
        raw = bytes(self._chunk)
        packed = zstandard.compress(raw)
        chunk = Chunk(
            compression="zstd",
            data=packed,
            message_start_time=self._chunk_start,
            message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw),
        )
        start = self._out.tell()
        record = _bytes(chunk)
        self._out.write(record)
        index_start = start + len(record)
        offsets, indexes = {}, bytearray()
        for channel_id, flat in self._chunk_index.items():
            offsets[channel_id] = index_start + len(indexes)
            indexes += _message_index(channel_id, flat)
        self._out.write(bytes(indexes))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._chunk_start,
                message_end_time=self._chunk_end,
                chunk_start_offset=start,
                chunk_length=len(record),
                message_index_offsets=offsets,
                message_index_length=len(indexes),
                compression="zstd",
                compressed_size=len(packed),
                uncompressed_size=len(raw),
            )
        )
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0

    def finish(self) -> None:
        """The last chunk, the data section's end, the summary, its offsets and the footer."""
        self._finish_chunk()
        self._out.write(_bytes(DataEnd(0)))
        summary_start = self._out.tell()
        summary = bytearray()
        offsets = []

        def group(opcode: Opcode, records) -> None:
            begin = len(summary)
            for r in records:
                summary.extend(_bytes(r))
            offsets.append(SummaryOffset(opcode, summary_start + begin, len(summary) - begin))

        statistics = Statistics(
            attachment_count=0,
            channel_count=len(self._channels),
            channel_message_counts=dict(self._counts),
            chunk_count=self._chunks,
            message_count=self._messages,
            metadata_count=len(self._metadata_indexes),
            message_start_time=self._start,
            message_end_time=self._end,
            schema_count=len(self._schemas),
        )
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + len(summary)
        for o in offsets:
            summary.extend(_bytes(o))
        start = 0 if not summary else summary_start
        crc = zlib.crc32(bytes(summary))
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, start, summary_offset_start), crc
        )
        self._out.write(bytes(summary))
        self._out.write(_bytes(Footer(start, summary_offset_start, crc)))
        self._out.write(MAGIC)
