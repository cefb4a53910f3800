"""What every node shares: counting the inputs it rejects."""

from __future__ import annotations

import logging
import threading
from collections import Counter

from shared.core.errors import MessageError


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
