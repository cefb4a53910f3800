"""The observers' receive path (recorder, metrics logger): a callback subscriber that only queues, and one worker
thread that hands each message, in arrival order, to the observer's node.

The callback never waits for the node, so however slow the disk, the figures or Rerun get, no publisher waits
and the command path never slows; the queue absorbs a backlog (reported as `backlog_max`).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

import zenoh

_STOP = object()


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

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def start(self, before: Callable[[], object] | None = None) -> None:
        """Subscribe, then start the worker, which first runs `before` (e.g. opening a viewer: what arrives
        meanwhile is queued, so the service can announce itself ready at once)."""
        self._before = before
        self._session.declare_subscriber(self._key_expr, self._on_sample)
        self._thread.start()

    def _work(self) -> None:
        try:
            if self._before is not None:
                self._before()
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
        self._queue.put(_STOP)
        self._thread.join()
        if self.failure is not None:
            raise self.failure
