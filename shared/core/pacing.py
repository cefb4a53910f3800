"""Fixed-rate loops on an absolute schedule: tick k is due at start + k·period, so the average rate is exact
however late single ticks wake (sleep overshoot does not accumulate)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence


class Schedule:
    """Tick k of a fixed-rate loop is due at `start_ns` + k·period, on whatever clock the loop runs: no clock is
    read here, so a node that owns a schedule runs the same on a fake clock as on a real one."""

    def __init__(self, rate_hz: float, start_ns: int = 0):
        if not rate_hz > 0:
            raise ValueError(f"rate {rate_hz} Hz must be positive")
        self.period_ns = round(1e9 / rate_hz)
        self.start_ns = start_ns
        self.tick = 0

    def restart(self, start_ns: int) -> None:
        self.start_ns, self.tick = start_ns, 0

    def shift(self, delta_ns: int) -> None:
        """Move every coming tick by `delta_ns` (the rate stays; one period is that much longer or shorter)."""
        self.start_ns += delta_ns

    def phase_ns(self, t_ns: int) -> int:
        """Where the time `t_ns` falls in this schedule's period: 0 at a tick."""
        return (t_ns - self.start_ns) % self.period_ns

    @property
    def due_ns(self) -> int:
        """When the current tick is (was) due."""
        return self.start_ns + self.tick * self.period_ns

    @property
    def elapsed_s(self) -> float:
        return self.tick * self.period_ns / 1e9


class StampRate:
    """At most `rate_hz` of a stream's messages, chosen by their stamps [ns]: on an absolute schedule (one due
    every period, so 1000 Hz input gives exactly 250 Hz at 250 Hz), restarting at a message a period late or more
    (a pause, a replay's loop) or early (a clock stepped back). A pure function of the stamps seen: the same stamps
    choose the same messages."""

    def __init__(self, rate_hz: float):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate {rate_hz} Hz must be positive and finite")
        self.period_ns = round(1e9 / rate_hz)
        self._due_ns: int | None = None

    def due(self, stamp_ns: int) -> bool:
        """Whether the message stamped `stamp_ns` is taken (and if so, the schedule moves on)."""
        due, period = self._due_ns, self.period_ns
        if due is None or not due - period <= stamp_ns < due + period:
            self._due_ns = stamp_ns + period
            return True
        if stamp_ns < due:
            return False
        self._due_ns = due + period
        return True


SLEEP_WAIT_NS = 5_000_000  # a tick due within this sleeps instead of waiting on the stop event


class Ticker(Schedule):
    """A `Schedule` on a real clock (monotonic by default) that sleeps until each tick is due."""

    def __init__(self, rate_hz: float, clock: Callable[[], int] = time.monotonic_ns):
        super().__init__(rate_hz, clock())
        self.clock = clock
        self.late = 0  # ticks that woke more than one period after their deadline

    def restart(self, start_ns: int | None = None) -> None:
        super().restart(self.clock() if start_ns is None else start_ns)

    def wait(self, stop: threading.Event) -> bool:
        """Sleep until the next tick is due; False once `stop` is set."""
        self.tick += 1
        remaining = self.due_ns - self.clock()
        if remaining > 0:
            # Both wake within ~50–100 µs of the deadline (the pacing jitter); a sleep costs ~14 µs of CPU a wake,
            # Event.wait ~25 (2000 wakes each, alternated): short waits sleep, and see a stop at the next tick.
            if remaining <= SLEEP_WAIT_NS:
                time.sleep(remaining / 1e9)
            elif stop.wait(remaining / 1e9):
                return False
        elif -remaining > self.period_ns:
            self.late += 1
        return not stop.is_set()


SMOOTHING = 0.05  # weight of the newest adjustment's arrivals in the reported arrival lead


class PhaseLock:
    """Moves a fixed-rate loop's ticks to just after the moments its input usually arrives.

    A loop fed at its own rate (or a divisor of it) by another process keeps whatever phase to its input the
    start-up set by chance. Where the input tends to arrive while a tick's work holds the process (a simulator's
    physics step holds Python's lock for ~110 µs), each input waits for that work; where the tick's work falls on
    the upstream's busy moment, the two compete for the CPUs. On this project's 2-core VM the phase alone moved
    the pipeline's end-to-end p50 between 445 and 603 µs. Ticking `lead_ns` after the arrivals' mean phase
    applies each input at the first tick after it, and keeps the tick's work out of the way of both.

    The rate stays exact: each adjustment moves the ticks by half the error, at most `max_step_ns`, and only
    while the arrivals are concentrated in phase (the circular mean of at least `min_arrivals` of them has a
    length ≥ `min_concentration`); input at a rate that does not divide the loop's spreads over the period, and
    then nothing moves.
    """

    def __init__(self, lead_ns: int, max_step_ns: int, min_concentration: float = 0.5, min_arrivals: int = 8):
        self.lead_ns, self.max_step_ns, self.min_concentration = lead_ns, max_step_ns, min_concentration
        self.min_arrivals = min_arrivals  # judged together: a few arrivals at alternating phases look concentrated
        self.arrival_lead_ns: float | None = None  # how long before a tick the input arrives (moving average)
        self._phases: list[int] = []

    def correction_ns(self, ticker: Schedule, arrivals_ns: Sequence[int]) -> int:
        """The shift of `ticker` that brings its ticks towards `lead_ns` after these arrivals (monotonic ns) and
        the ones not yet judged; 0 until there are `min_arrivals` of them."""
        self._phases.extend(ticker.phase_ns(t) for t in arrivals_ns)
        if len(self._phases) < self.min_arrivals:
            return 0
        phases, self._phases = self._phases, []
        period = ticker.period_ns
        c = s = 0.0
        for phase in phases:
            angle = 2 * math.pi * phase / period
            c, s = c + math.cos(angle), s + math.sin(angle)
        if math.hypot(c, s) < self.min_concentration * len(phases):
            return 0
        arrival = math.atan2(s, c) * period / (2 * math.pi)  # the mean arrival phase, in (-period/2, period/2]
        previous = -arrival if self.arrival_lead_ns is None else self.arrival_lead_ns
        self.arrival_lead_ns = previous + SMOOTHING * (-arrival - previous)
        error = (arrival + self.lead_ns + period / 2) % period - period / 2  # to the wanted phase, the short way
        return round(max(-self.max_step_ns, min(self.max_step_ns, error / 2)))
