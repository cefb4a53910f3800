"""Publishers with the QoS of their stream, and a receiver that keeps only the newest sample.

Two kinds of stream, one rule each:
- *latest value* (joint commands): express, dropped rather than queued when the link is congested, and a receiver
  that keeps only the newest sample, so a command never waits behind an older one;
- *reliable* (PH frames, mapping info, state, control): blocking congestion control, so the recorder and the
  metrics see every message; still express, because these sit on the latency path too and are small.
"""

from __future__ import annotations

import threading
import time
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
    received_ns: int  # time.time_ns() when the sample reached this process
    key: str


class Latest:
    """Subscriber callback target that holds only the newest sample; `wait` hands it to one consumer thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._item: Received | None = None
        self.overwritten = 0  # samples replaced before the consumer took them

    def __call__(self, sample: zenoh.Sample) -> None:
        item = Received(sample.payload.to_bytes(), time.time_ns(), str(sample.key_expr))
        with self._lock:
            if self._item is not None:
                self.overwritten += 1
            self._item = item
        self._ready.set()

    def wait(self, timeout: float) -> Received | None:
        """The newest sample not yet taken, waiting up to `timeout` s; None if none came."""
        if not self._ready.wait(timeout):
            return None
        with self._lock:
            item, self._item = self._item, None
            self._ready.clear()
        return item
