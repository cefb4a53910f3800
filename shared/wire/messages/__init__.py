"""The protobuf messages of the service graph and the one way to stamp, encode and decode them.

The bytes a service publishes are exactly what the recorder writes to MCAP (with `file_descriptor_set` as the
schema), so decoding here, in a viewer and in a replay all see the same message.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Iterable
from typing import Protocol, TypeVar, cast

from google.protobuf import descriptor_pb2
from google.protobuf.message import DecodeError, Message

from shared.core.errors import MessageError
from shared.wire.messages.handmap_pb2 import (
    CommandReceipt,
    Control,
    FingerMapping,
    FingerState,
    HandJoints,
    HandKeypoints,
    HandState,
    Header,
    JointCommand,
    KeypointFit,
    Lineage,
    MappingInfo,
    MessageBatch,
    Quaternion,
    SelfContact,
    ServiceStatus,
    Vector3,
)

SCHEMA_VERSION = 1
# Larger payloads are refused before parsing: the largest real message (a 5-finger state with 10 receipts) is a
# few KiB, so this bounds the work an oversized or hostile payload can cause.
MAX_PAYLOAD_BYTES = 64 * 1024

M = TypeVar("M", bound=Message)


class Headed(Protocol):
    """A handmap message: one with a `header` field (protobuf's `Message` type cannot say which have one)."""

    @property
    def header(self) -> Header: ...


__all__ = [
    "MAX_PAYLOAD_BYTES",
    "SCHEMA_VERSION",
    "CommandReceipt",
    "Control",
    "FingerMapping",
    "FingerState",
    "HandJoints",
    "HandKeypoints",
    "HandState",
    "Headed",
    "Header",
    "JointCommand",
    "KeypointFit",
    "Lineage",
    "MappingInfo",
    "MessageBatch",
    "Quaternion",
    "SelfContact",
    "ServiceStatus",
    "Stamper",
    "Vector3",
    "decode",
    "file_descriptor_set",
    "finite_or_raise",
    "has_header",
]


class Stamper:
    """Fills the header of each message one publisher sends on one key: version, sequence number, time."""

    def __init__(self, publisher: str):
        self.publisher = publisher
        self.seq = 0

    def stamp(self, message: Message, now_ns: int | None = None) -> int:
        """Fill `message.header`; return its stamp [ns]."""
        self.seq += 1
        header = cast(Headed, message).header
        header.message_type = message.DESCRIPTOR.full_name
        header.schema_version = SCHEMA_VERSION
        header.seq = self.seq
        header.stamp_ns = time.time_ns() if now_ns is None else now_ns
        header.publisher = self.publisher
        return header.stamp_ns


@functools.cache
def has_header(kind: type[Message]) -> bool:
    """Whether messages of `kind` carry a handmap header (the foxglove ones a session also sends do not)."""
    return "header" in kind.DESCRIPTOR.fields_by_name


@functools.cache
def _names(kind: type[Message]) -> tuple[str, str]:
    """A message type's name and full name (descriptor look-ups cost as much as the parse of a small message)."""
    return kind.DESCRIPTOR.name, kind.DESCRIPTOR.full_name


def decode(payload: bytes | bytearray | memoryview, kind: type[M]) -> M:
    """Parse and check one message of type `kind`; raise `MessageError` naming what is wrong."""
    # A message class is hashable; mypy takes it for unhashable because `Message` defines `__eq__` (type[M] only).
    name, full_name = _names(kind)  # type: ignore[arg-type]
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise MessageError("oversized", f"{name} payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        message = kind.FromString(payload if type(payload) is bytes else bytes(payload))
    except DecodeError as exc:
        raise MessageError("undecodable", f"{name} payload of {len(payload)} bytes does not parse ({exc})") from None
    if not message.HasField("header"):
        raise MessageError("wrong_type", f"{name} without a header")
    header = cast(Headed, message).header
    if header.message_type != full_name:
        got = header.message_type or "(none)"
        raise MessageError("wrong_type", f"expected {full_name}, got a message of type {got}")
    if header.schema_version != SCHEMA_VERSION:
        raise MessageError(
            "schema_version", f"{name} has schema version {header.schema_version}, this handmap reads {SCHEMA_VERSION}"
        )
    return message


def finite_or_raise(values: Iterable[float], what: str) -> None:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise MessageError("nonfinite", f"{what}[{i}] is {v}")


def file_descriptor_set(kind: type[Message]) -> bytes:
    """The serialized FileDescriptorSet of `kind`'s file and its dependencies: the MCAP schema of its channel."""
    files: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(fd) -> None:
        if fd.name in files:
            return
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        files[fd.name] = proto

    add(kind.DESCRIPTOR.file)
    return descriptor_pb2.FileDescriptorSet(file=list(files.values())).SerializeToString()
