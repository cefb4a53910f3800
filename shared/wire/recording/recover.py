"""`handmap recover BROKEN.mcap FIXED.mcap`: rebuild a complete, indexed file from one whose writer died.

A killed writer leaves no summary or footer, so indexed readers refuse the file; every complete record before the
break is still there. They are streamed, in order, into a new writer: schemas, channels, metadata, attachments and the
messages of every complete chunk. The partial record at the end (the chunk open at the kill) is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from shared.wire.recording.writer import RecordingError


@dataclass
class Recovered:
    messages: int
    channels: int
    complete: bool  # the input already had its footer
    last_log_time_ns: int


def recover(broken: Path, fixed: Path) -> Recovered:
    broken, fixed = Path(broken), Path(fixed)
    if not broken.is_file():
        raise RecordingError(f"{broken}: no such file")
    if broken.resolve() == fixed.resolve():
        raise RecordingError("the recovered file must be a different file than the broken one")
    messages, last = 0, 0
    complete = False
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    pending_channels: dict[int, Channel] = {}
    try:
        source = broken.open("rb")
    except OSError as exc:
        raise RecordingError(f"{broken}: cannot read it ({exc.strerror})") from None
    with source, fixed.open("wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="handmap", library="handmap recover")
        reader = StreamReader(source, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    if record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    pending_channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channel_ids.get(record.channel_id)
                    if channel is None:
                        c = pending_channels.get(record.channel_id)
                        if c is None or (c.schema_id and c.schema_id not in schema_ids):
                            continue
                        channel = writer.register_channel(
                            c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), dict(c.metadata)
                        )
                        channel_ids[record.channel_id] = channel
                    writer.add_message(channel, record.log_time, record.data, record.publish_time, record.sequence)
                    messages += 1
                    last = max(last, record.log_time)
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Attachment):  # the hands' folders
                    writer.add_attachment(
                        record.create_time, record.log_time, record.name, record.media_type, record.data
                    )
                elif type(record).__name__ == "Footer":
                    complete = True
        except Exception:  # a torn record at the break: everything before it is kept
            pass
        writer.finish()
    if messages == 0 and not channel_ids:
        raise RecordingError(f"{broken}: not an MCAP file, or nothing complete in it")
    return Recovered(messages=messages, channels=len(channel_ids), complete=complete, last_log_time_ns=last)
