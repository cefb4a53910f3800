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


SIGNAL_POLL_S = 0.1  # [s] how soon a waiting main thread sees a signal that another thread received


def wait_for_signal(stop: threading.Event, timeout_s: float | None = None) -> bool:
    """Wait until `stop` is set (True) or `timeout_s` passes (False), in short waits, never one untimed wait.

    The kernel delivers SIGTERM/SIGINT to any thread of the process; when one of Zenoh's or Rerun's threads takes
    it, Python runs the handler (which sets `stop`) only once the main thread wakes. An untimed wait slept through
    it: 1 stop in 3 of a 1 kHz graph ended with an observer SIGKILLed.
    """
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while not stop.wait(SIGNAL_POLL_S):
        if deadline is not None and time.monotonic() >= deadline:
            return False
    return True
