"""`sensor_msgs/msg/JointState` as ROS 2's CDR bytes, written by hand for one fixed list of joint names.

What rmw_zenoh puts on Zenoh as a message's payload is the CDR that Fast CDR writes (classic CDR, little endian):
a 4-byte encapsulation header (`00 01 00 00`: CDR_LE), then the fields in order, each primitive aligned to its
own size counted from the end of that header, a string as a uint32 length (its NUL included), its bytes and a
NUL, a sequence as a uint32 count and its elements. The elements of an empty sequence are not aligned (Fast CDR
aligns only before the first element written).

A JointState here is `header.stamp` (int32 sec, uint32 nanosec), an empty `frame_id`, the names, the positions
[rad] and empty velocities and efforts: everything but the stamp and the positions is the same in every message
of one hand, so it is laid out once and each message is one `struct.pack` (about 1 µs for 16 joints, where
rosbags' serializer takes tens of µs: the mapper runs at up to 1 kHz). rclpy's and rosbags' deserializers read
these bytes back (tests/test_ros2_cdr.py).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from shared.core.errors import ParameterError

CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header: CDR, little endian, no options
_UINT32 = struct.Struct("<I")


class _Layout:
    """Bytes of a CDR body being laid out, aligned from its start (the byte after the encapsulation header)."""

    def __init__(self, offset: int):
        self.data = bytearray()
        self.offset = offset  # [bytes] the body's length before `data`

    def align(self, size: int) -> None:
        self.data += bytes(-(self.offset + len(self.data)) % size)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.data += _UINT32.pack(value)

    def string(self, text: str) -> None:
        raw = text.encode()
        if b"\x00" in raw:
            raise ParameterError(f"CDR string {text!r}: contains a NUL character")
        self.uint32(len(raw) + 1)
        self.data += raw + b"\x00"


class JointStateCdr:
    """Writes JointStates of `names` (in this order): `encode(stamp_ns, positions)` → the CDR bytes, encapsulation
    header included, with `positions` [rad] one per name and `header.stamp` = `stamp_ns` [ns since the epoch]."""

    def __init__(self, names: Sequence[str], frame_id: str = ""):
        self.names = tuple(names)
        n = len(self.names)
        middle = _Layout(8)  # after header.stamp (sec, nanosec)
        middle.string(frame_id)
        middle.uint32(n)
        for name in self.names:
            middle.string(name)
        middle.uint32(n)  # position
        if n:
            middle.align(8)
        tail = _Layout(8 + len(middle.data) + 8 * n)
        tail.uint32(0)  # velocity
        tail.uint32(0)  # effort
        self._middle, self._tail = bytes(middle.data), bytes(tail.data)
        self._struct = struct.Struct(f"<4siI{len(self._middle)}s{n}d{len(self._tail)}s")
        self.size = self._struct.size  # [bytes] of every message

    def encode(self, stamp_ns: int, positions: Sequence[float]) -> bytes:
        if len(positions) != len(self.names):
            raise ParameterError(f"JointState of {len(self.names)} joints: got {len(positions)} positions")
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        return self._struct.pack(CDR_LE, sec, nanosec, self._middle, *positions, self._tail)
