"""Fixed-rate loops on an absolute schedule: tick k is due at start + k·period, so the average rate is exact
however late single ticks wake (sleep overshoot does not accumulate)."""

from __future__ import annotations

import threading
import time


class Ticker:
    def __init__(self, rate_hz: float):
        if not rate_hz > 0:
            raise ValueError(f"rate {rate_hz} Hz must be positive")
        self.period_ns = round(1e9 / rate_hz)
        self.start_ns = time.monotonic_ns()
        self.tick = 0
        self.late = 0  # ticks that woke more than one period after their deadline

    def restart(self) -> None:
        self.start_ns, self.tick = time.monotonic_ns(), 0

    def wait(self, stop: threading.Event) -> bool:
        """Sleep until the next tick is due; False once `stop` is set."""
        self.tick += 1
        due = self.start_ns + self.tick * self.period_ns
        remaining = due - time.monotonic_ns()
        if remaining > 0:
            # Event.wait returns early on stop; its timeout granularity (~50–100 µs) is the pacing jitter.
            if stop.wait(remaining / 1e9):
                return False
        elif -remaining > self.period_ns:
            self.late += 1
        return not stop.is_set()

    @property
    def elapsed_s(self) -> float:
        return self.tick * self.period_ns / 1e9
