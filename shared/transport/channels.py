"""Publishers with the QoS of their stream, and a receiver that keeps only the newest sample.

Two kinds of stream, one rule each:
- *latest value* (joint commands, the simulator's link transforms): express, dropped rather than queued when the
  link is congested, and a receiver that keeps only the newest sample (`Newest`, or a callback that stores the
  latest), so a command never waits behind an older one and no viewer can hold the physics loop in a put;
- *reliable* (PH frames, mapping info, state, control): blocking congestion control, so the recorder and the
  metrics see every message; still express, because these sit on the latency path too and are small.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import NamedTuple

import zenoh
from google.protobuf.message import Message

from shared.messages import Stamper


class Outlet:
    """One key, one publisher, one sequence: `put` stamps the header and sends the bytes."""

    def __init__(self, session: zenoh.Session, key: str, publisher: str, *, latest_value: bool):
        self.key = key
        self.stamper = Stamper(publisher)
        if latest_value:
            self._pub = session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        else:
            self._pub = session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
                reliability=zenoh.Reliability.RELIABLE,
            )

    def put(self, message: Message, now_ns: int | None = None) -> bytes:
        """Stamp and publish; return the bytes sent (what a recorder of this key will store)."""
        self.stamper.stamp(message, now_ns)
        payload = message.SerializeToString()
        self._pub.put(payload)
        return payload

    def put_raw(self, payload: bytes) -> None:
        """Publish bytes of a message without a handmap header (e.g. foxglove.FrameTransforms)."""
        self._pub.put(payload)

    def undeclare(self) -> None:
        self._pub.undeclare()


class Received(NamedTuple):
    payload: bytes
    received_ns: int  # time.time_ns() when this process took the sample


class Newest:
    """A subscriber that keeps only the newest sample, in Zenoh's own ring buffer (no Python callback, no GIL on
    the receive path), for one consumer thread that blocks in `__iter__` until the session closes.

    Undeclaring a subscriber while a thread blocks in it fails, so the consumer ends when the session is closed.
    """

    def __init__(self, session: zenoh.Session, key: str):
        self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(1))

    def __iter__(self) -> Iterator[Received]:
        while True:
            try:
                sample = self._sub.recv()
            except zenoh.ZError:  # the session closed
                return
            yield Received(sample.payload.to_bytes(), time.time_ns())
