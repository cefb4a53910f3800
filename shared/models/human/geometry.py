"""The person's hand measured from keypoints: link lengths of the PH joint structure, calibrated over frames.

The fit moves the PH's joint structure with the *person's* bones, not the PH's: a finger's angles are only
meaningful if the links they turn are as long as the person's. Lengths are measured per frame from the keypoints
and their running median over the first `frames` frames becomes the person's geometry (trackers' bone lengths
jitter by millimetres frame to frame, a median does not). Digit bases are not calibrated: each frame's own MCP
and thumb CMC points are the bases, because the palm is not rigid (it cups and flattens).
"""

from __future__ import annotations

import math
from bisect import insort

import numpy as np

from shared.core.errors import ParameterError
from shared.models.human.layouts import DIGIT_POINTS

_DIGIT_ROWS = DIGIT_POINTS.tolist()


def link_lengths(palm_rows: list[list[float]]) -> list[list[float]]:
    """(5, 3) [m] lengths of each digit's three links from base to tip, measured on (21, 3) points, as nested lists
    of floats (on 21 rows of floats a numpy call would cost more than the arithmetic)."""
    out = []
    for ib, i1, i2, i3 in _DIGIT_ROWS:
        row = []
        for parent, child in ((ib, i1), (i1, i2), (i2, i3)):
            (ax, ay, az), (bx, by, bz) = palm_rows[parent], palm_rows[child]
            x, y, z = bx - ax, by - ay, bz - az
            row.append(math.sqrt(x * x + y * y + z * z))
        out.append(row)
    return out


class LengthCalibration:
    """Running median of per-frame link lengths over the first `frames` accepted frames, then fixed.

    Kept as one sorted list per link (an insertion a frame), so that a calibrating frame costs a few
    microseconds, not a median over every frame so far; the values are `np.median`'s.
    """

    def __init__(self, frames: int = 30):
        if frames < 1:
            raise ParameterError(f"calibration frames {frames}: expected ≥ 1")
        self.frames = frames
        self._count = 0
        self._sorted: list[list[float]] = [[] for _ in range(15)]  # per link: digit by digit, base to tip
        self._lengths: np.ndarray | None = None
        self.floats: list[list[float]] | None = None  # the estimate as (5, 3) nested lists [m]

    @property
    def done(self) -> bool:
        return self._count >= self.frames

    @property
    def lengths(self) -> np.ndarray | None:
        """(5, 3) [m] the current estimate, None before the first frame."""
        return self._lengths

    def update(self, measured: np.ndarray) -> np.ndarray:
        """Add one frame's measured (5, 3) lengths [m] while calibrating; return the estimate to use now."""
        if not self.done:
            self.update_floats(np.asarray(measured, dtype=float).tolist())
        assert self._lengths is not None  # frames ≥ 1: the first update sets it
        return self._lengths

    def update_floats(self, measured: list[list[float]]) -> list[list[float]]:
        """`update` on (5, 3) nested lists of floats [m]; the estimate as nested lists."""
        if not self.done:
            self._count = n = self._count + 1
            half, odd = n // 2, n % 2
            out = []
            for c, digit in enumerate(measured):
                row = []
                for ordered, value in zip(self._sorted[3 * c : 3 * c + 3], digit):
                    insort(ordered, value)
                    row.append(ordered[half] if odd else (ordered[half - 1] + ordered[half]) / 2)
                out.append(row)
            self.floats, self._lengths = out, np.array(out)
        assert self.floats is not None  # frames ≥ 1: the first update sets it
        return self.floats

    def set(self, lengths: np.ndarray) -> None:
        """Use known lengths (5, 3) [m] (e.g. from an earlier session of the same person); stop calibrating."""
        lengths = np.asarray(lengths, dtype=float)
        if lengths.shape != (5, 3) or not (np.isfinite(lengths).all() and (lengths > 0).all()):
            raise ParameterError(f"link lengths: expected (5, 3) positive finite values [m], got {lengths.shape}")
        self._count = self.frames
        self._lengths = lengths.copy()
        self.floats = self._lengths.tolist()
