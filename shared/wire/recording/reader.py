"""Reading a recorded session: what is in it (channels, counts, metadata, time span) and its messages, decoded."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message
from mcap.reader import make_reader

from shared.wire import messages
from shared.wire.recording.writer import RecordingError

# Schema name → message class, for every type a session records.
TYPES: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        messages.HandJoints,
        messages.JointCommand,
        messages.MappingInfo,
        messages.HandState,
        messages.Control,
        messages.ServiceStatus,
        FrameTransforms,
    )
}


class Recorded(NamedTuple):
    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    schema: str


@dataclass
class SessionInfo:
    path: Path
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> {"schema", "messages"}
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def session(self) -> dict[str, str]:
        return self.metadata.get("session", {})

    def as_dict(self) -> dict:
        return {
            "path": str(self.path),
            "duration_s": round(self.duration_s, 3),
            "messages": sum(c["messages"] for c in self.channels.values()),
            "channels": self.channels,
            "metadata": self.metadata,
        }


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _open(path: Path):
    """The file, open, once its first bytes say it is an MCAP file: `handmap recover` is only for those."""
    try:
        f = Path(path).open("rb")  # noqa: SIM115 (returned open: the caller closes it)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read it ({exc.strerror})") from None
    if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        f.close()
        raise RecordingError(f"{path}: not an MCAP file (a handmap recording is a session.mcap)")
    f.seek(0)
    return f


def session_info(path: Path) -> SessionInfo:
    """From the file's summary section; a file without one (its writer died) needs `handmap recover` first."""
    info = SessionInfo(Path(path))
    with _open(path) as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise RecordingError(f"{path}: no summary section (was the recorder killed?): run handmap recover")
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for cid, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                info.channels[channel.topic] = {
                    "schema": schema.name if schema else "",
                    "messages": int(counts.get(cid, 0)),
                }
            if summary.statistics:
                info.start_ns = summary.statistics.message_start_time
                info.end_ns = summary.statistics.message_end_time
            for record in reader.iter_metadata():
                info.metadata[record.name] = dict(record.metadata)
        except RecordingError:
            raise
        except Exception as exc:  # the mcap reader raises assorted errors on damaged files
            raise RecordingError(f"{path}: not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    return info


def iter_recorded(path: Path, topics: list[str] | None = None) -> Iterator[Recorded]:
    """Messages in log-time order, optionally only those of `topics`."""
    with _open(path) as f:
        try:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                yield Recorded(
                    channel.topic,
                    message.log_time,
                    message.publish_time,
                    message.sequence,
                    message.data,
                    schema.name if schema else "",
                )
        except RecordingError:
            raise
        except Exception as exc:
            raise RecordingError(f"{path}: reading failed ({type(exc).__name__}: {exc}); try handmap recover") from None


def decode_recorded(record: Recorded) -> Message:
    kind = TYPES.get(record.schema)
    if kind is None:
        raise RecordingError(f"{record.topic}: unknown schema {record.schema!r}")
    return kind.FromString(record.data)


def run_metadata(info: SessionInfo) -> dict:
    """The `handmap run` settings stored with the session (hands, mode, scenario, rate, parameters)."""
    raw = info.metadata.get("run", {}).get("json")
    return json.loads(raw) if raw else {}
