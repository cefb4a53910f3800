"""The recorder's logic: every message of a session into one MCAP file, the bytes as sent, with their schemas and
the publisher's stamp and sequence number; and, for tools that read the file without handmap (Foxglove, ROS
bridges), one metadata record per hand naming the joints of its `positions` (`joint_names/<hand>`), and each
hand's folder (hand.toml, URDF, meshes) as attachments `hands/<hand>/<file>`, so that the recording replays,
verifies and shows where the folder is not (`shared/models/hands/bundle.py`).

The recording starts with the session's first control message, primary-hand message or mapper output (the START
of `handmap run`, or the first frame of a source that runs at once, or what a mapper made of it: the observers
receive the command-rate streams in their publishers' batches, and a mapper's first batch can arrive before the
source's, and both before the START, which comes message by message): what the graph publishes while it waits
for them (a simulator's idle states, the services' start-up status) is counted as `lead_in_skipped`, not
written, so that a 10 s run is a 10 s recording."""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import cast

from google.protobuf.message import Message

from shared.core.errors import MessageError
from shared.models.hands.bundle import hand_files
from shared.models.hands.registry import load_config
from shared.nodes.base import Envelope, Rejections
from shared.wire.messages import MAX_PAYLOAD_BYTES, SCHEMA_VERSION, HandJoints, Headed, Header, decode, has_header
from shared.wire.recording.writer import JOINT_NAMES_RECORD, SessionWriter
from shared.wire.transport.keys import Keys, th_stream

HAND_FILE_ATTACHMENT = "hands/{hand}/{file}"  # MCAP attachment name
MAPPER_OUTPUTS = ("command", "mapping")  # a target hand's streams that only a mapped frame makes


class RecorderNode:
    """`on_message(key, payload, received_ns)` for each message in arrival order; `close()` finishes the file."""

    def __init__(
        self,
        keys: Keys,
        out: Path,
        flush_interval_s: float,
        metadata: dict[str, dict[str, str]],
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
        hands: dict[str, str] | None = None,
    ):
        """`out`: the session folder (the file is `out/session.mcap`); `metadata`: MCAP metadata records;
        `hands`: where the hands given by location are (name -> folder), the others found by name."""
        self.hands = hands or {}
        self.keys = keys
        self.log = log or logging.getLogger("handmap.recorder")
        self.rejections = rejections or Rejections(self.log)
        target = out / "session.mcap"
        if target.exists():
            # A recorder restarted into its session (after a crash) must not overwrite what its predecessor wrote.
            n = 1
            while (out / f"session.{n}.mcap").exists():
                n += 1
            target.rename(out / f"session.{n}.mcap")
            self.log.warning("kept the previous %s as session.%d.mcap (handmap recover repairs it)", target, n)
        self.writer = SessionWriter(target, flush_interval_s=flush_interval_s)
        for name, values in metadata.items():
            self.writer.metadata(name, values)
        self._hand_files: list[tuple[str, bytes]] = []  # (attachment name, content) to write
        self.named: set[str] = set()  # hands whose joint names were written (or could not be)
        self._ph_named = False  # whether a PH frame has named the primary hand (its frames decode in full until)
        self._keys_seen: set[str] = set()
        self.started = False
        self.lead_in_skipped = 0
        self._starts = (keys.control, f"{keys.prefix}/ph/")

    subscribes = ("**",)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> tuple[Envelope, ...]:
        """Every input (its payload's bytes, or the message) written, received at `now_ns`; nothing out."""
        for envelope in inputs:
            message = envelope.message  # (lock-step passes the messages themselves)
            payload = message if isinstance(message, bytes) else message.SerializeToString()
            self.on_message(self.keys.key(envelope.stream), payload, now_ns)
        return ()

    def on_message(self, key: str, payload: bytes, received_ns: int) -> None:
        """Write one message; what does not decode is rejected, never written. Raises RecordingError when the file
        cannot be written."""
        kind = self.keys.message_type(key)
        if kind is None:
            return
        if not self.started:
            if not self._starts_recording(key):
                self.lead_in_skipped += 1
                return
            self.started = True
        try:
            headed = has_header(kind)  # type: ignore[arg-type]  # (see `decode`: a class is hashable)
            # Once its hand is named, only a message's header is parsed (and checked): the bytes are written as sent.
            cheap = headed and (kind is not HandJoints or self._ph_named)
            header = header_only(payload, kind) if cheap else None
            if header is not None:
                publish_ns, seq = header.stamp_ns, header.seq
                if key not in self._keys_seen:  # a TH hand's joint names, from its first message's key
                    self._keys_seen.add(key)
                    self._name_joints(key, None)
            elif headed:
                message = decode(payload, kind)
                header = cast(Headed, message).header
                publish_ns, seq = header.stamp_ns, header.seq
                self._name_joints(key, message)
                self._ph_named = self._ph_named or (isinstance(message, HandJoints) and bool(message.hand))
            else:  # foxglove messages carry no handmap header
                kind.FromString(payload)
                publish_ns, seq = received_ns, 0
        except Exception as exc:  # MessageError, or a foxglove payload that does not parse
            error = exc if isinstance(exc, MessageError) else MessageError("undecodable", str(exc))
            self.rejections.reject(error, f"message on {key}")
            return
        self.writer.write(key, kind, payload, received_ns, publish_ns, seq)
        while self._hand_files:  # after the try: a failed write is the file's failure, not the message's
            name, data = self._hand_files.pop()
            media_type = "application/xml" if name.endswith(".urdf") else "application/octet-stream"
            self.writer.attachment(name, data, media_type, received_ns)

    def _starts_recording(self, key: str) -> bool:
        if key.startswith(self._starts):
            return True
        th = th_stream(key)
        return th is not None and th[1] in MAPPER_OUTPUTS

    def _name_joints(self, key: str, message) -> None:
        """The first message of a hand writes its folder's files and its `joint_names/<hand>` record: the PH's
        joint names from its frames (their `joint_names`, else its hand.toml), a TH's (commands and states carry
        none) from its hand.toml."""
        if message is not None and isinstance(message, HandJoints):
            hand, names = message.hand, list(message.joint_names)
        else:
            th = th_stream(key)
            if th is None:
                return
            hand, names = th[0], []
        if not hand or hand in self.named:
            return
        self.named.add(hand)
        try:
            config = load_config(self.hands.get(hand, hand))
            files = hand_files(config)
        except Exception as exc:  # a hand this process cannot find: the file goes on without its records
            self.log.warning("no joint names or hand files recorded for %s: %s", hand, exc)
            return
        self._hand_files += [(HAND_FILE_ATTACHMENT.format(hand=hand, file=name), data) for name, data in files.items()]
        if not names:
            names = list(config.actuated_joints)  # (no kinematics built for a name list)
        self.writer.metadata(
            JOINT_NAMES_RECORD.format(hand=hand),
            {
                "hand": hand,
                "joint_names": json.dumps(names),
                "applies_to": "positions of ph/joints (the primary hand), th/<hand>/command and th/<hand>/state",
            },
        )

    def abandon(self) -> None:
        """The file cannot be finished (a write failed); what was flushed can be recovered."""
        self.writer.closed = True

    def close(self) -> dict[str, object]:
        self.writer.close()
        return {
            "file": str(self.writer.path),
            "messages": self.writer.messages,
            "bytes": self.writer.bytes,
            "lead_in_skipped": self.lead_in_skipped,
        }


_HEADER_TAG = 0x0A  # field 1, length-delimited: every handmap message's header, which protobuf writes first


def header_only(payload: bytes, kind: type[Message]) -> Header | None:
    """The header of a handmap message of type `kind`, parsed and checked (type, schema version) without parsing
    the rest (the recorder writes the bytes as sent; the body's fields are the consumers' to check). None when
    the payload does not start with a header this way, or is not a handmap message: decode it in full, which
    names what is wrong."""
    if not payload or payload[0] != _HEADER_TAG or len(payload) > MAX_PAYLOAD_BYTES:
        return None
    length, shift, i = 0, 0, 1
    while i < len(payload) and i < 6:
        byte = payload[i]
        length |= (byte & 0x7F) << shift
        i += 1
        if not byte & 0x80:
            break
        shift += 7
    else:
        return None
    if i + length > len(payload):
        return None
    try:
        header = Header.FromString(payload[i : i + length])
    except Exception:
        return None
    if header.message_type != kind.DESCRIPTOR.full_name or header.schema_version != SCHEMA_VERSION:
        return None
    return header
