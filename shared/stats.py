"""Latency, rate and loss figures from message timestamps: one definition for benchmarks and the metrics logger.

Rates and jitter come from the publisher's stamps (when a stream was produced), latencies from the differences
of stamps along a message's lineage; arrival order and arrival times play no part.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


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
