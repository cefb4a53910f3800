"""The observers' receive path (recorder, metrics logger): a subscriber into Zenoh's own FIFO channel (no Python
callback: no GIL taken on Zenoh's threads, no Python work per sample there), and one worker thread that takes what
has arrived in batches, every `BATCH_S`, and hands each message, in arrival order, to the observer's node.

Nothing waits for the node, so however slow the disk, the figures or Rerun get, no publisher waits and the command
path never slows; the channel absorbs a backlog. The largest batch is reported as `backlog_max`. The receive
time handed on is when the worker took the sample, up to `BATCH_S` after its arrival (the stamps the figures use are
the publishers'). `HANDMAP_OBSERVER_RECEIVE=callback` restores a Python callback that queues each sample.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from collections.abc import Callable

import zenoh

_STOP = object()
BATCH_S = 0.005  # [s] the worker wakes this often to take what has arrived (a viewer needs 30–60 Hz)
CHANNEL_CAPACITY = 1 << 20  # samples; a full channel would hold up Zenoh's receive (never at these rates)


class QueuedObserver:
    """`handle(key, payload, received_ns)` runs on the worker thread for every sample of `key_expr`.

    `start()` declares the subscriber and starts the worker; `stop()` ends the worker after what was queued
    before it (samples that arrive later stay unhandled), leaving the subscriber to the session's close."""

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        handle: Callable[[str, bytes, int], object],
        on_failure: Callable[[], object] | None = None,
    ):
        """`on_failure` runs on the worker thread when `handle` raises (e.g. to stop the service)."""
        self._session, self._key_expr, self._handle, self._on_failure = session, key_expr, handle, on_failure
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._work, name="observer")
        self.handled = 0
        self.backlog_max = 0
        self.failure: BaseException | None = None  # what ended the worker early, if anything
        self.channel = os.environ.get("HANDMAP_OBSERVER_RECEIVE", "channel") != "callback"
        self._sub = None
        self._stopping = threading.Event()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def start(self, before: Callable[[], object] | None = None) -> None:
        """Subscribe, then start the worker, which first runs `before` (e.g. opening a viewer: what arrives
        meanwhile is queued, so the service can announce itself ready at once)."""
        self._before = before
        if self.channel:
            self._sub = self._session.declare_subscriber(self._key_expr, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY))
        else:
            self._session.declare_subscriber(self._key_expr, self._on_sample)
        self._thread.start()

    def _drain(self) -> int:
        """Hand on every sample in the channel; how many there were."""
        n = 0
        while (sample := self._sub.try_recv()) is not None:
            self._handle(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns())
            n += 1
        self.handled += n
        self.backlog_max = max(self.backlog_max, n)
        return n

    def _work(self) -> None:
        try:
            if self._before is not None:
                self._before()
            if self.channel:
                while not self._stopping.wait(BATCH_S):
                    self._drain()
                self._drain()
                return
            while (item := self._queue.get()) is not _STOP:
                self._handle(*item)
                self.handled += 1
                self.backlog_max = max(self.backlog_max, self._queue.qsize())
        except BaseException as exc:  # reported by `stop()` to the service, which fails with it
            self.failure = exc
            if self._on_failure is not None:
                self._on_failure()

    def stop(self) -> None:
        """Finish what is queued, end the worker; raise what ended it early."""
        self._stopping.set()
        self._queue.put(_STOP)
        self._thread.join()
        if self.failure is not None:
            raise self.failure
