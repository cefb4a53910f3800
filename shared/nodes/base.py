"""What every node shares: the one protocol, `step(inputs, now_ns) -> outputs`, and counting what it rejects.

A node takes messages on the session's streams and returns messages on streams; it knows no transport, no thread
and no wall clock. Its service (`services/<name>/`) delivers what arrives on Zenoh and publishes what it returns;
the lock-step runner (`shared.nodes.lockstep`) wires any set of nodes by their streams on a simulated clock.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple, Protocol

from shared.core.errors import MessageError


class Envelope(NamedTuple):
    """One message on one of the session's streams, as a node takes it in or gives it out."""

    stream: str  # below handmap/<session>/: "ph/joints", "th/<hand>/command", "control" (shared.wire.transport.keys)
    message: Any  # a decoded message; or a payload's bytes where a node passes them as they are (the observers)


class Node(Protocol):
    """`step(inputs, now_ns)`: what arrived since the last step, in arrival order, and the node's clock [ns]
    (wall-clock time in a service, simulated in lock-step); it yields what to publish, each as soon as it is made
    (so a service sends the mapper's command before the mapping info is built): consume it whole.

    `subscribes`: the stream patterns (`*` a chunk, `**` the rest) the node takes."""

    @property
    def subscribes(self) -> tuple[str, ...]: ...

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterable[Envelope]: ...


class Rejections:
    """Counts rejected inputs by reason and logs them without flooding: the first few, then one line in 100.

    Thread-safe: a service may reject from several receive callbacks at once."""

    FIRST_LOGGED = 5

    def __init__(self, logger: logging.Logger | None = None):
        self.counts: Counter[str] = Counter()
        self._log = logger or logging.getLogger("handmap.rejections")
        self._lock = threading.Lock()

    def reject(self, error: MessageError, where: str) -> None:
        with self._lock:
            self.counts[error.reason] += 1
            n = self.counts[error.reason]
        if n <= self.FIRST_LOGGED or n % 100 == 0:
            self._log.warning("rejected %s (%s #%d): %s", where, error.reason, n, error)

    @property
    def total(self) -> int:
        return sum(self.counts.values())
