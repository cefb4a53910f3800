"""Publishers with the QoS of their stream, and a receiver that keeps only the newest samples.

Two kinds of stream, one rule each:
- *latest value* (joint commands, the simulator's link transforms): express, dropped rather than queued when the
  link is congested, and a receiver that keeps only the newest sample (a callback that stores the latest), so a
  command never waits behind an older one and no viewer can hold the physics loop in a put;
- *reliable* (PH frames, mapping info, state, control): blocking congestion control, so the recorder and the
  metrics see every message; still express, because these sit on the latency path too and are small. The mapper
  takes PH frames through `Newest`, a ring of the newest few, so that it never works through a stale queue.

The command-rate streams (`keys.BATCHED_STREAMS`) also go to the observers as a copy in batches
(`ObserverCopy`, reliable): the recorder and the metrics logger receive a batch every `BATCH_PERIOD_NS` instead of
each message, so their cost, and the publishers' (one send a message instead of one per subscriber), does not
grow with the command rate. The messages' own key has then only the command path's subscribers.
"""

from __future__ import annotations

import threading
import time
import weakref
from collections.abc import Iterator

import zenoh
from google.protobuf.message import Message

from shared.wire.messages import MessageBatch, Stamper
from shared.wire.transport.keys import batch_key

BATCH_PERIOD_NS = 10_000_000  # [ns] an observer's copy leaves at most this late (a viewer shows 30–60 Hz)
BATCH_MAX_BYTES = 32 * 1024  # a batch leaves early at this size (the receivers refuse payloads over 64 KiB)


def _reliable_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        priority=zenoh.Priority.INTERACTIVE_HIGH,
        express=True,
        reliability=zenoh.Reliability.RELIABLE,
    )


class ObserverCopy:
    """The observers' copy of one stream: the bytes of each message put, sent together as a `MessageBatch` once
    the oldest is `BATCH_PERIOD_NS` old (checked at each put, and by `_Flusher` for a stream gone quiet) or the
    batch is `BATCH_MAX_BYTES` large; the rest at `flush()`. Thread-safe: the flusher runs on a thread of its
    own, and a batch leaves whole and in order."""

    def __init__(self, session: zenoh.Session, key: str):
        self.key = key
        self._pub = _reliable_publisher(session, key)
        self._lock = threading.Lock()
        self._payloads: list[bytes] = []
        self._bytes = 0
        self._first_ns = 0
        _flusher.register(self)

    def add(self, payload: bytes) -> None:
        now_ns = time.monotonic_ns()  # the batches' own clock: whatever clock stamps the messages
        with self._lock:
            if not self._payloads:
                self._first_ns = now_ns
            self._payloads.append(payload)
            self._bytes += len(payload)
            if self._bytes >= BATCH_MAX_BYTES or now_ns - self._first_ns >= BATCH_PERIOD_NS:
                self._send()

    def flush(self, older_than_ns: int | None = None) -> None:
        """Send what is waiting (only if its oldest message is older than `older_than_ns`, when given)."""
        with self._lock:
            if self._payloads and (older_than_ns is None or self._first_ns < older_than_ns):
                self._send()

    def _send(self) -> None:
        payloads, self._payloads, self._bytes = self._payloads, [], 0
        self._pub.put(MessageBatch(payloads=payloads).SerializeToString())

    def undeclare(self) -> None:
        self.flush()
        _flusher.unregister(self)
        self._pub.undeclare()


class _Flusher:
    """One daemon thread a process: sends the batches of streams that have gone quiet (a paused source, a mapper
    without input), so that what was published reaches the observers within two batch periods."""

    def __init__(self) -> None:
        self._copies: weakref.WeakSet[ObserverCopy] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def register(self, copy: ObserverCopy) -> None:
        with self._lock:
            self._copies.add(copy)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="observer-batches", daemon=True)
                self._thread.start()

    def unregister(self, copy: ObserverCopy) -> None:
        with self._lock:
            self._copies.discard(copy)

    def flush_all(self) -> None:
        """Send every waiting batch now (a service does before closing its session)."""
        with self._lock:
            copies = list(self._copies)
        for copy in copies:
            copy.flush()

    def _run(self) -> None:
        while True:
            time.sleep(BATCH_PERIOD_NS / 1e9)
            with self._lock:
                copies = list(self._copies)
            due = time.monotonic_ns() - BATCH_PERIOD_NS
            for copy in copies:
                try:
                    copy.flush(older_than_ns=due)
                except zenoh.ZError:  # its session closed: nothing more to send there
                    self.unregister(copy)


_flusher = _Flusher()
flush_observer_copies = _flusher.flush_all


def unbatch(payload: bytes) -> list[bytes]:
    """The messages of a `MessageBatch`, in the order they were put; raises DecodeError on a malformed one."""
    return list(MessageBatch.FromString(payload).payloads)


class Outlet:
    """One key, one publisher, one sequence: `put` stamps the header and sends the bytes (and, for a batched
    stream, adds them to the observers' copy)."""

    def __init__(self, session: zenoh.Session, key: str, publisher: str, *, latest_value: bool):
        self.key = key
        self.stamper = Stamper(publisher)
        observers_key = batch_key(key)
        self.observer_copy = ObserverCopy(session, observers_key) if observers_key else None
        if latest_value:
            self._pub = session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        else:
            self._pub = _reliable_publisher(session, key)

    def put(self, message: Message, now_ns: int | None = None) -> bytes:
        """Stamp and publish; return the bytes sent (what a recorder of this key will store)."""
        self.stamper.stamp(message, now_ns)
        payload = message.SerializeToString()
        self._pub.put(payload)
        if self.observer_copy is not None:
            self.observer_copy.add(payload)
        return payload

    def put_raw(self, payload: bytes) -> None:
        """Publish bytes of a message without a handmap header (e.g. foxglove.FrameTransforms)."""
        self._pub.put(payload)
        if self.observer_copy is not None:
            self.observer_copy.add(payload)

    def undeclare(self) -> None:
        self._pub.undeclare()
        if self.observer_copy is not None:
            self.observer_copy.undeclare()


class Newest:
    """A subscriber that keeps only the newest `depth` samples, in Zenoh's own ring buffer (no Python callback, no
    GIL on the receive path), for one consumer thread that blocks in `batches` until the session closes. A sample
    that arrives when `depth` are waiting pushes out the oldest.

    Undeclaring a subscriber while a thread blocks in it fails, so the consumer ends when the session is closed.
    """

    def __init__(self, session: zenoh.Session, key: str, depth: int = 1):
        self._sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(depth))

    def newest(self) -> bytes | None:
        """The newest payload waiting, without blocking (None if none); the older ones are dropped."""
        payload = None
        while (sample := self._sub.try_recv()) is not None:
            payload = sample.payload.to_bytes()
        return payload

    def undeclare(self) -> None:
        """(Only while no thread blocks in `batches`.)"""
        self._sub.undeclare()

    def batches(self) -> Iterator[list[bytes]]:
        """The payloads waiting, oldest first: blocks for one, then takes every other one there is."""
        while True:
            try:
                batch = [self._sub.recv().payload.to_bytes()]
                while (sample := self._sub.try_recv()) is not None:
                    batch.append(sample.payload.to_bytes())
            except zenoh.ZError:  # the session closed
                return
            yield batch
