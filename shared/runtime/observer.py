"""The observers' receive path (recorder, metrics logger): subscribers into Zenoh's own FIFO channels (no Python
callback: no GIL taken on Zenoh's threads, no Python work per sample there), and one worker thread that takes what
has arrived, every `BATCH_S`, and hands each message, in arrival order per key, to the observer's node. The
command-rate streams arrive as their publishers' batches (`channels.ObserverCopy`), unpacked here: the node sees
each message on its own key, as sent.

Nothing waits for the node, so however slow the disk, the figures or Rerun get, no publisher waits and the command
path never slows; the channel absorbs a backlog. The largest batch is reported as `backlog_max`. The receive
time handed on is when the worker took the sample, up to `BATCH_S` after its arrival (the stamps the figures use are
the publishers').
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import zenoh

from shared.core.errors import MessageError
from shared.nodes.base import Rejections
from shared.wire.transport.channels import BATCH_PERIOD_NS, unbatch
from shared.wire.transport.keys import unbatched_key

# [s] The worker wakes this often to take what has arrived: 50 Hz, what a viewer shows (30-60 Hz). Waking every
# 5 ms cost more than it showed (side by side at 1 kHz, 20 ms against 5 ms: recorder 13.1/12.0 against 15.3/15.2 %
# of a core, metrics logger 18.1/16.1 against 21.2/20.6 %).
BATCH_S = 0.02
CHANNEL_CAPACITY = 1 << 20  # samples; a full channel would hold up Zenoh's receive (never at these rates)
# [s] At a graph's stop every service gets its SIGTERM at once, and the publishers send their last batches as they
# close: the worker takes what arrives this long after its stop (two batch periods) before it ends.
LAST_BATCHES_S = 2 * BATCH_PERIOD_NS / 1e9
# [s] What is still queued at the stop is handled for at most this long, then counted (`unhandled`) and let go:
# a niced observer on a saturated machine can be seconds behind, and a launcher SIGKILLs what is still running 10 s
# after its SIGTERM (then the recording's index and the summary would be lost, not only the backlog's tail).
STOP_DRAIN_S = 5.0


class QueuedObserver:
    """`handle(key, payload, received_ns)` runs on the worker thread for every message of `key_exprs`, a batch's
    messages each on its stream's key; a batch that does not parse is rejected (logged, counted), none of it
    handed on.

    `start()` declares the subscribers and starts the worker; `stop()` ends the worker after what was queued
    before it (samples that arrive later stay unhandled), leaving the subscribers to the session's close."""

    def __init__(
        self,
        session: zenoh.Session,
        key_exprs: tuple[str, ...],
        handle: Callable[[str, bytes, int], object],
        rejections: Rejections,
        on_failure: Callable[[], object] | None = None,
        stop_drain_s: float = STOP_DRAIN_S,
        handle_batch: Callable[[str, list[bytes], int], object] | None = None,
    ):
        """`on_failure` runs on the worker thread when `handle` raises (e.g. to stop the service); `stop_drain_s`
        [s]: how long the stop goes on handling what is queued; `handle_batch(key, payloads, received_ns)`, if
        given, takes a batch's messages at once (on their stream's key, in order) instead of `handle` each."""
        self._session, self._key_exprs, self._handle, self._on_failure = session, key_exprs, handle, on_failure
        self._handle_batch = handle_batch
        self._rejections = rejections
        self._stop_drain_s = stop_drain_s
        self._thread = threading.Thread(target=self._work, name="observer")
        self.handled = 0  # messages, a batch's each counted
        self.backlog_max = 0  # the most samples (batches or messages) taken at once
        self.unhandled = 0  # samples left unhandled at the stop (`STOP_DRAIN_S`)
        self._cutoff = math.inf  # [s] time.monotonic() after which nothing more is handled (set by `stop`)
        self.failure: BaseException | None = None  # what ended the worker early, if anything
        self._subs: list = []
        self._stopping = threading.Event()

    def start(self, before: Callable[[], object] | None = None) -> None:
        """Subscribe, then start the worker, which first runs `before` (e.g. opening a viewer: what arrives
        meanwhile is queued, so the service can announce itself ready at once)."""
        self._before = before
        for key_expr in self._key_exprs:
            handler: zenoh.handlers.FifoChannel[zenoh.Sample] = zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
            self._subs.append(self._session.declare_subscriber(key_expr, handler))
        self._thread.start()

    def _take(self, key: str, payload: bytes, received_ns: int) -> None:
        """One sample: a message, or a batch of a stream's messages."""
        stream = unbatched_key(key)
        if stream is None:
            self._handle(key, payload, received_ns)
            self.handled += 1
            return
        try:
            messages = unbatch(payload)
        except Exception as exc:  # a malformed batch: none of it is handed on
            self._rejections.reject(MessageError("undecodable", f"a malformed batch: {exc}"), f"batch on {key}")
            return
        if self._handle_batch is not None and messages:
            self._handle_batch(stream, messages, received_ns)
        else:
            for message in messages:
                self._handle(stream, message, received_ns)
        self.handled += len(messages)

    def _drain(self) -> int:
        """Hand on every sample in the channels (past the stop's cutoff, count it as unhandled); how many were
        handed on. Channel by channel, in `key_exprs`' order (`Keys.observed`: the batches first), each to empty:
        the metrics logger joins a simulator state's receipts with the mapped frames they name, so those must come
        first. (Taking turns between the channels let states of a backlog overtake their frames: the Shadow hand's
        index touches went uncounted.)"""
        n = 0
        for sub in self._subs:
            while (sample := sub.try_recv()) is not None:
                if time.monotonic() > self._cutoff:
                    self.unhandled += 1
                    continue
                self._take(str(sample.key_expr), sample.payload.to_bytes(), time.time_ns())
                n += 1
        self.backlog_max = max(self.backlog_max, n)
        return n

    def _work(self) -> None:
        try:
            if self._before is not None:
                self._before()
            while not self._stopping.wait(BATCH_S):
                self._drain()
            self._drain()
            last = time.monotonic() + LAST_BATCHES_S
            while time.monotonic() < last:
                time.sleep(BATCH_S)
                self._drain()
        except BaseException as exc:  # reported by `stop()` to the service, which fails with it
            self.failure = exc
            if self._on_failure is not None:
                self._on_failure()

    def stop(self) -> None:
        """Finish what is queued (for at most `stop_drain_s`), end the worker; raise what ended it early."""
        self._cutoff = time.monotonic() + self._stop_drain_s
        self._stopping.set()
        self._thread.join()
        if self.failure is not None:
            raise self.failure
