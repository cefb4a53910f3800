"""Writing a session's streams into one MCAP file, as they were sent.

Each key is a channel (topic = the key expression, message encoding "protobuf") whose schema is the
FileDescriptorSet of its message type, so Foxglove, Rerun and `mcap`'s protobuf decoder read it without handmap.
Chunks are zstd-compressed and closed every `flush_interval_s` (and at `chunk_size`), then flushed to the OS:
a writer killed at any moment leaves every closed chunk on disk for `recover`, losing at most the open one.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import BinaryIO

from google.protobuf.message import Message
from mcap.data_stream import RecordBuilder
from mcap.records import ChunkIndex
from mcap.writer import CompressionType, Writer

from shared.errors import HandmapError
from shared.messages import file_descriptor_set

PROFILE = "handmap"
CHUNK_SIZE = 256 * 1024  # [bytes] upper bound; chunks are normally closed by time first
FLUSH_INTERVAL_S = 0.05


class RecordingError(HandmapError):
    """A recording that cannot be written (directory not writable, disk full) or read."""


class PackedChunkIndexes:
    """Stands in for the mcap Writer's list of chunk indexes, which it keeps until the summary is written.

    A chunk closes every 50 ms, and each ChunkIndex object with its per-channel offsets costs ~900 B of Python
    objects: +11 MB over a 10-minute session. Kept here as the serialized records they become in the summary
    (~150 B each), appended to one buffer; the summary writes them back byte for byte.
    """

    def __init__(self) -> None:
        self._records = bytearray()
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._records += builder.end()
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self):
        yield self  # the summary calls write() on each item: one item writes them all

    def write(self, builder: RecordBuilder) -> None:
        builder.write(bytes(self._records))


class SessionWriter:
    def __init__(self, path: Path, flush_interval_s: float = FLUSH_INTERVAL_S, chunk_size: int = CHUNK_SIZE):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as exc:
            raise RecordingError(f"cannot write the recording {self.path}: {exc.strerror}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        if isinstance(getattr(self._writer, "_Writer__chunk_indices", None), list):  # mcap 1.x's private list
            self._writer._Writer__chunk_indices = PackedChunkIndexes()
        self._writer.start(profile=PROFILE, library="handmap")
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
            self._writer.add_message(self.channel(key, kind), log_ns, payload, publish_ns, seq & 0xFFFFFFFF)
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
