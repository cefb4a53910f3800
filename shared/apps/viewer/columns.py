"""Arrow columns for `RecordingStream.send_columns`, built straight from numpy.

`rr.Transform3D.columns`, `rr.Points3D.columns`, `rr.Scalars.columns` and `rr.TimeColumn` cost 10–40 µs each per
call; the arrays built here cost 2–5 µs. They reach Rerun through its public `ComponentBatchLike` and
`TimeColumnLike` protocols, with the descriptors and Arrow types taken from Rerun's own builders so that they match
exactly.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr

from shared.apps.viewer import paths


class Times:
    """Message timestamps [ns] as a column of the `time` timeline (Rerun's `TimeColumnLike` protocol).

    `rr.TimeColumn(timestamp=...)` wants seconds or datetime64: integers in ns are taken for seconds, multiplied by
    1e9 and overflow with only a RuntimeWarning (and `rr.set_time(timestamp=int_ns)` raises).
    """

    __slots__ = ("ns",)

    def __init__(self, ns: np.ndarray):
        self.ns = ns  # (n,) int64 [ns]

    def timeline_name(self) -> str:
        return paths.TIMELINE

    def as_arrow_array(self) -> pa.Array:
        return pa.array(self.ns, type=pa.timestamp("ns"))

    def indexes(self, start_ns: int) -> list[Times | SessionTimes]:
        """Both timelines of these stamps: wall clock, and the duration since the session's start `start_ns` [ns]."""
        return [self, SessionTimes(self.ns - start_ns)]


class SessionTimes:
    """Durations since the session's first message [ns] as a column of the `session` timeline: Rerun shows a
    duration timeline in seconds ("3.250s"), where a timestamp one shows one clock label for a whole plot."""

    __slots__ = ("ns",)

    def __init__(self, ns: np.ndarray):
        self.ns = ns  # (n,) int64 [ns]

    def timeline_name(self) -> str:
        return paths.SESSION_TIMELINE

    def as_arrow_array(self) -> pa.Array:
        return pa.array(self.ns, type=pa.duration("ns"))


def set_time(rec: rr.RecordingStream, t_ns: int, start_ns: int) -> None:
    """Both timelines at message stamp `t_ns` [ns], for the `rec.log` calls that follow."""
    rec.set_time(paths.TIMELINE, timestamp=np.datetime64(int(t_ns), "ns"))
    rec.set_time(paths.SESSION_TIMELINE, duration=np.timedelta64(int(t_ns) - int(start_ns), "ns"))


def times(stamps_ns) -> Times:
    """A `Times` column of message stamps [ns] (a sequence or an array)."""
    return Times(np.asarray(stamps_ns, dtype=np.int64))


class _Batch:
    """A ready Arrow array as a component batch (Rerun's `ComponentBatchLike` protocol)."""

    __slots__ = ("array",)

    def __init__(self, array: pa.Array):
        self.array = array

    def as_arrow_array(self) -> pa.Array:
        return self.array


class Component:
    """A component's descriptor and Arrow type, taken from one column Rerun's builder made."""

    __slots__ = ("descriptor", "type")

    def __init__(self, columns: rr.ComponentColumnList):
        (column,) = columns
        self.descriptor = column.component_descriptor()
        self.type = column.component_batch.as_arrow_array().type

    def column(self, array: pa.Array, offsets: np.ndarray) -> rr.ComponentColumn:
        """`array` cut into rows at `offsets` ((rows + 1,) int32: row i is array[offsets[i]:offsets[i + 1]])."""
        return rr.ComponentColumn(self.descriptor, _Batch(array), offsets=offsets)

    def vectors(self, values: np.ndarray, offsets: np.ndarray) -> rr.ComponentColumn:
        """(n, k) floats as fixed-size lists of float32 (Rerun's Vec3D / quaternion layout)."""
        flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).ravel(), type=pa.float32())
        return self.column(pa.FixedSizeListArray.from_arrays(flat, type=self.type), offsets)

    def floats(self, values, offsets: np.ndarray) -> rr.ComponentColumn:
        return self.column(pa.array(values, type=self.type), offsets)

    def texts(self, values: list[str], offsets: np.ndarray) -> rr.ComponentColumn:
        return self.column(pa.array(values, type=self.type), offsets)


QUATERNION = Component(rr.Transform3D.columns(quaternion=np.zeros((1, 4))))
POSITIONS = Component(rr.Points3D.columns(positions=np.zeros((1, 3))))
RADII = Component(rr.Points3D.columns(radii=np.zeros(1)))
LABELS = Component(rr.Points3D.columns(labels=["x"]))
COLORS = Component(rr.Points3D.columns(colors=np.zeros((1, 3), dtype=np.uint8)))


def packed_rgba(rgb: np.ndarray) -> np.ndarray:
    """(n, 3) 0–255 colours as Rerun's packed 0xRRGGBBAA (opaque), the `COLORS` component's values."""
    c = np.asarray(rgb, dtype=np.uint32).reshape(-1, 3)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | np.uint32(255)


SCALARS = Component(rr.Scalars.columns(scalars=np.zeros(1)))


def unit_offsets(n: int) -> np.ndarray:
    """Offsets of `n` rows of one value each."""
    return np.arange(n + 1, dtype=np.int32)


def offsets_of(counts) -> np.ndarray:
    """Offsets of rows of `counts[i]` values each."""
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int32)
