"""Scalar time series, buffered per entity and sent as columns.

A Rerun call costs 30–150 µs whatever it carries, and Rerun keeps a few hundred bytes to kilobytes per chunk until
the file closes, so rows are buffered per entity and sent every flush as one chunk per entity; an entity carries
all the series of one kind (a hand's gains, a command's stage latencies) as one row of several scalars.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import rerun as rr

from shared.apps.viewer import columns
from shared.core.errors import ParameterError

# Distinct colours for the series of one view (Tableau 10): fingers, stages, percentiles.
PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)


class Style(NamedTuple):
    """How a multi-series entity's lines are named and coloured in the legend."""

    names: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...] | None = None

    def archetype(self) -> rr.SeriesLines:
        return rr.SeriesLines(names=list(self.names), colors=None if self.colors is None else list(self.colors))


def palette(n: int, start: int = 0) -> tuple[tuple[int, int, int], ...]:
    return tuple(PALETTE[(start + i) % len(PALETTE)] for i in range(n))


class Batch(NamedTuple):
    path: str
    stamps: list[int]  # [ns]
    values: list[float]  # rows × width, flat
    width: int


class ScalarBuffer:
    """Rows of scalars per entity, not thread-safe (the viewer holds its lock around it)."""

    def __init__(self) -> None:
        # Per entity: (times, values, width): `width` scalars a row (one series each), flat in `values`.
        self._series: dict[str, tuple[list[int], list[float], int]] = {}
        self._styled: set[str] = set()
        self.pending = 0  # scalars buffered

    def add(self, path: str, t_ns: int, values: Sequence[float] | np.ndarray) -> None:
        buf = self._series.get(path)
        if buf is None:
            buf = self._series[path] = ([], [], len(values))
        elif len(values) != buf[2]:
            raise ParameterError(f"{path}: {len(values)} values, this series has {buf[2]}")
        buf[0].append(int(t_ns))
        buf[1].extend(float(v) for v in values)
        self.pending += len(values)

    def needs_style(self, path: str) -> bool:
        """True the first time it is asked about `path` (whose style is then to be logged, once)."""
        if path in self._styled:
            return False
        self._styled.add(path)
        return True

    def take(self) -> list[Batch]:
        batches = [Batch(path, ts, vs, width) for path, (ts, vs, width) in self._series.items() if ts]
        self._series = {}
        self.pending = 0
        return batches


def send(rec: rr.RecordingStream, batch: Batch, start_ns: int) -> None:
    """One entity's buffered rows, on both timelines (`start_ns` [ns]: the session's first message)."""
    offsets = np.arange(len(batch.stamps) + 1, dtype=np.int32) * batch.width
    values = columns.SCALARS.column(pa.array(batch.values, type=pa.float64()), offsets)
    rec.send_columns(batch.path, indexes=columns.times(batch.stamps).indexes(start_ns), columns=[values])


class Percentiles:
    """Percentiles of a value over consecutive windows of message time: a rare spike moves p99 of its window, not
    the axis of every other; a window's row is stamped with its last message's time."""

    QUANTILES = (50.0, 90.0, 99.0, 100.0)
    NAMES = ("p50", "p90", "p99", "max")

    def __init__(self, window_ns: int):
        self.window_ns = window_ns
        self._start: int | None = None
        self._values: list[float] = []

    def add(self, t_ns: int, value: float) -> tuple[int, np.ndarray] | None:
        """The window's (t_ns, percentiles) when `t_ns` closes it, else None."""
        if self._start is None or t_ns < self._start:  # the first value, or a clock that went back (a replay)
            self._start, self._values = t_ns, []
        self._values.append(value)
        if t_ns - self._start < self.window_ns:
            return None
        out = np.percentile(np.asarray(self._values), self.QUANTILES)
        self._start, self._values = t_ns, []
        return t_ns, out
