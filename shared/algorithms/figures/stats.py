"""Latency, rate and loss figures from message timestamps: one definition for benchmarks and the metrics logger.

Rates and jitter come from the publisher's stamps (when a stream was produced), latencies from the differences
of stamps along a message's lineage; arrival order and arrival times play no part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

STAGES = ("source_to_mapper", "mapper_compute", "mapper_overhead", "mapper_to_sim", "end_to_end")


def stage_latencies_ns(receipt) -> dict[str, int]:
    """The command path's stages [ns] of one `CommandReceipt` (a simulator's record of a command it received),
    from the stamps of its lineage: PH frame published → mapper received → mapped → command published →
    simulator received. Stamps of different processes: across hosts, their clocks must agree."""
    lin = receipt.lineage
    return {
        "source_to_mapper": lin.mapper_received_ns - lin.source_stamp_ns,
        "mapper_compute": lin.mapper_compute_ns,
        "mapper_overhead": receipt.command_stamp_ns - lin.mapper_received_ns - lin.mapper_compute_ns,
        "mapper_to_sim": receipt.received_ns - receipt.command_stamp_ns,
        "end_to_end": receipt.received_ns - lin.source_stamp_ns,
    }


def percentiles_us(values_ns: Sequence[float] | np.ndarray) -> dict[str, float]:
    """{"p50", "p99", "max"} in µs of durations given in ns (NaNs if there are none)."""
    a = np.asarray(values_ns, dtype=float) / 1e3
    if a.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def rate_hz(stamps_ns: Sequence[int] | np.ndarray) -> float:
    """Messages per second between the first and the last stamp."""
    s = np.sort(np.asarray(stamps_ns, dtype=np.int64))
    if s.size < 2 or s[-1] == s[0]:
        return 0.0
    return float((s.size - 1) / ((s[-1] - s[0]) / 1e9))


def period_jitter_p99_us(stamps_ns: Sequence[int] | np.ndarray, requested_hz: float | None = None) -> float:
    """p99 of |period − nominal period| [µs]; nominal = 1/requested rate, else the median period."""
    s = np.sort(np.asarray(stamps_ns, dtype=np.int64))
    if s.size < 3:
        return 0.0
    periods = np.diff(s).astype(float)
    nominal = 1e9 / requested_hz if requested_hz else float(np.median(periods))
    return float(np.percentile(np.abs(periods - nominal), 99) / 1e3)


def sequence_gaps(seqs: Sequence[int] | np.ndarray) -> int:
    """Messages missing from a sequence numbered +1 per message (a restart at 1 starts a new run)."""
    s = np.asarray(seqs, dtype=np.int64)
    if s.size < 2:
        return 0
    d = np.diff(s)
    return int(np.sum(d[d > 1] - 1))


class Histogram:
    """Durations [ns] in logarithmic bins of 0.5 % width: percentiles within 0.25 % in constant memory, so that a
    logger running for hours keeps its figures without keeping its samples. Values below 1 ns share the first
    bin; the exact maximum and minimum are kept beside."""

    RATIO = 1.005
    TOP_NS = 1e12  # values above (17 min) share the last bin

    def __init__(self) -> None:
        self._inv = 1.0 / math.log(self.RATIO)
        # A list, not an array: `add` runs for every message, and a numpy element update costs several times a
        # list's (the metrics logger's largest single cost at 1 kHz).
        self._counts = [0] * (int(math.log(self.TOP_NS) * self._inv) + 2)
        self._last = len(self._counts) - 1
        self.count = 0
        self.max = -math.inf
        self.min = math.inf

    def add(self, value_ns: float) -> None:
        self.count += 1
        value_ns = float(value_ns)
        if value_ns > self.max:
            self.max = value_ns
        if value_ns < self.min:
            self.min = value_ns
        if value_ns < 1.0:
            self._counts[0] += 1
        else:
            i = int(math.log(value_ns) * self._inv) + 1
            self._counts[i if i < self._last else self._last] += 1

    @property
    def counts(self) -> np.ndarray:
        """The count of each bin."""
        return np.array(self._counts, dtype=np.int64)

    def centers(self) -> np.ndarray:
        """The value each bin stands for [ns]: 0 for the first, the geometric middle of the others."""
        i = np.arange(len(self._counts), dtype=float)
        return np.where(i == 0, 0.0, self.RATIO ** (i - 0.5))

    def percentile(self, q: float) -> float:
        if self.count == 0:
            return math.nan
        return weighted_percentile(self.centers(), self.counts, q, lo=self.min, hi=self.max)

    def percentiles_us(self) -> dict[str, float]:
        """{"p50", "p99", "max"} [µs], as `percentiles_us` gives for the samples themselves."""
        if self.count == 0:
            return {"p50": math.nan, "p99": math.nan, "max": math.nan}
        return {"p50": self.percentile(50) / 1e3, "p99": self.percentile(99) / 1e3, "max": self.max / 1e3}


def weighted_percentile(values: np.ndarray, weights: np.ndarray, q: float, lo: float, hi: float) -> float:
    """The q-th percentile of `values` counted `weights` times, kept within the observed range [lo, hi]."""
    order = np.argsort(values, kind="stable")
    v, w = values[order], weights[order]
    cumulative = np.cumsum(w)
    rank = q / 100.0 * (cumulative[-1] - 1)
    return float(min(max(v[np.searchsorted(cumulative, rank, side="right")], lo), hi))
