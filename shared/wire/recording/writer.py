"""Writing a session's streams into one MCAP file, as they were sent.

Each key is a channel (topic = the key expression, message encoding "protobuf") whose schema is the
FileDescriptorSet of its message type, so Foxglove, Rerun and `mcap`'s protobuf decoder read it without handmap.
Chunks are zstd-compressed and closed every `flush_interval_s` (and at `chunk_size`), then flushed to the OS:
a writer killed at any moment leaves every closed chunk on disk for `recover`, losing at most the open one.
"""

from __future__ import annotations

import struct
import tempfile
import time
from pathlib import Path
from typing import Any, BinaryIO

from google.protobuf.message import Message
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import ChunkIndex, MessageIndex
from mcap.writer import CompressionType, Writer

from shared.core.errors import HandmapError
from shared.wire.messages import file_descriptor_set

PROFILE = "handmap"
# The MCAP metadata record naming a hand's joints in the order of its vectors (the recorder writes one per hand).
JOINT_NAMES_RECORD = "joint_names/{hand}"
CHUNK_SIZE = 256 * 1024  # [bytes] upper bound; chunks are normally closed by time first
FLUSH_INTERVAL_S = 0.05


class RecordingError(HandmapError):
    """A recording that cannot be written (directory not writable, disk full) or read."""


class SpilledChunkIndexes:
    """Stands in for the mcap Writer's list of chunk indexes, which it keeps until the summary is written.

    A chunk closes every 50 ms, and each ChunkIndex object with its per-channel offsets costs ~900 B of Python
    objects: +11 MB over a 10-minute session. Serialized (the records they become in the summary, ~150 B each) they
    still grew a 1 kHz session's recorder by 4 MB (2.8 %) in 30 minutes; so they go to an unnamed temporary file
    beside the recording, and the summary writes them back byte for byte.
    """

    def __init__(self, folder: Path) -> None:
        self._file = tempfile.TemporaryFile(dir=folder)  # noqa: SIM115 (closed in close())
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._file.write(builder.end())
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self):
        yield self  # the summary calls write() on each item: one item writes them all

    def write(self, builder: RecordBuilder) -> None:
        self._file.seek(0)
        builder.write(self._file.read())

    def close(self) -> None:
        self._file.close()


# A Message record's start: opcode, record length, then its fields channel id, sequence, log time, publish time.
_MESSAGE_START = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS = _MESSAGE_START.size - 9  # the fields' bytes, before the data


class PackedMessageIndex(MessageIndex):
    """A chunk's MessageIndex, written with one pack of all its entries (mcap packs two numbers at a time)."""

    def write(self, builder: RecordBuilder) -> None:
        flat = [number for entry in self.records for number in entry]
        builder.start_record(Opcode.MESSAGE_INDEX)
        builder.write(struct.pack(f"<HI{len(flat)}Q", self.channel_id, 8 * len(flat), *flat))
        builder.finish_record()


class MessageAppender:
    """mcap's `Writer.add_message`, the same bytes, at a fraction of its cost: no record object per message, one
    pack of the record's start (mcap 1.x packs each field on its own). It works on the Writer's private statistics
    and chunk builder, so it stands in only where they look as expected (`available`, checked once by the
    SessionWriter, which else uses `add_message`).
    The recorder writes every message of a 1 kHz session (~3200 a second): add_message was ~8 of the recorder's
    ~14 µs a message. Byte-identical output is tested (tests/test_recording.py)."""

    def __init__(self, writer: Writer, chunk_size: int):
        self._writer, self._chunk_size = writer, chunk_size
        # mcap's private objects, outside its types: `available` checks what they must have.
        self._stats: Any = getattr(writer, "_Writer__statistics", None)
        self._chunk: Any = getattr(writer, "_Writer__chunk_builder", None)
        self._finish_chunk: Any = getattr(writer, "_Writer__maybe_finalize_chunk", None)
        builder = getattr(self._chunk, "record_writer", None)
        self.available = (
            self._finish_chunk is not None
            and hasattr(self._stats, "channel_message_counts")
            and hasattr(self._chunk, "message_indices")
            and hasattr(builder, "_buffer")
        )

    def append(self, channel: int, log_ns: int, data: bytes, publish_ns: int, seq: int) -> None:
        stats, chunk = self._stats, self._chunk
        if stats.message_count == 0 or log_ns < stats.message_start_time:
            stats.message_start_time = log_ns
        if log_ns > stats.message_end_time:
            stats.message_end_time = log_ns
        stats.channel_message_counts[channel] += 1
        stats.message_count += 1
        if chunk.num_messages == 0 or log_ns < chunk.message_start_time:
            chunk.message_start_time = log_ns
        if log_ns > chunk.message_end_time:
            chunk.message_end_time = log_ns
        index = chunk.message_indices.get(channel)
        if index is None:
            index = chunk.message_indices[channel] = PackedMessageIndex(channel_id=channel, records=[])
        buffer = chunk.record_writer._buffer  # (a new one after every chunk)
        index.records.append((log_ns, buffer.tell()))
        chunk.num_messages += 1
        buffer.write(_MESSAGE_START.pack(Opcode.MESSAGE, _MESSAGE_FIELDS + len(data), channel, seq, log_ns, publish_ns))
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._finish_chunk()


class SessionWriter:
    def __init__(self, path: Path, flush_interval_s: float = FLUSH_INTERVAL_S, chunk_size: int = CHUNK_SIZE):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise RecordingError(f"cannot write the recording {self.path}: {exc.strerror}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._chunk_indexes: SpilledChunkIndexes | None = None
        if isinstance(getattr(self._writer, "_Writer__chunk_indices", None), list):  # mcap 1.x's private list
            private: Any = self._writer  # (outside mcap's types)
            self._chunk_indexes = private._Writer__chunk_indices = SpilledChunkIndexes(self.path.parent)
        self._writer.start(profile=PROFILE, library="handmap")
        appender = MessageAppender(self._writer, chunk_size)
        self._append = appender.append if appender.available else self._writer.add_message
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self.messages = 0
        self.bytes = 0
        self.closed = False

    def channel(self, key: str, kind: type[Message]) -> int:
        channel = self._channels.get(key)
        if channel is None:
            name = kind.DESCRIPTOR.full_name
            schema = self._schemas.get(name)
            if schema is None:
                schema = self._writer.register_schema(name, "protobuf", file_descriptor_set(kind))
                self._schemas[name] = schema
            channel = self._writer.register_channel(key, "protobuf", schema)
            self._channels[key] = channel
        return channel

    def write(self, key: str, kind: type[Message], payload: bytes, log_ns: int, publish_ns: int, seq: int) -> None:
        """One message: its bytes as received, when it was received (log) and published, its sequence number."""
        try:
            self._append(self.channel(key, kind), log_ns, payload, publish_ns, seq & 0xFFFFFFFF)
            self.messages += 1
            self.bytes += len(payload)
            now = time.monotonic()
            if now - self._last_flush >= self.flush_interval_s:
                self._writer.flush()
                self._last_flush = now
        except OSError as exc:
            raise RecordingError(f"writing {self.path} failed: {exc.strerror}") from None

    def metadata(self, name: str, values: dict[str, str]) -> None:
        self._writer.add_metadata(name, {k: str(v) for k, v in values.items()})

    def attachment(self, name: str, data: bytes, media_type: str, log_ns: int) -> None:
        """A file the recording carries (an MCAP attachment), e.g. a hand's URDF."""
        try:
            self._writer.add_attachment(
                create_time=log_ns, log_time=log_ns, name=name, media_type=media_type, data=data
            )
        except OSError as exc:
            raise RecordingError(f"writing {self.path} failed: {exc.strerror}") from None

    def close(self) -> None:
        """Finish the file: last chunk, indexes, summary, footer. The result is a complete indexed MCAP."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
            self._file.close()
        except OSError as exc:
            raise RecordingError(f"finishing {self.path} failed: {exc.strerror}") from None
        finally:
            if self._chunk_indexes is not None:
                self._chunk_indexes.close()
